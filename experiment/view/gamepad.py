"""Answering a questionnaire item with the gamepad at the wall: the stick or d-pad moves a
cursor over the item's values, and the trigger held for ``HOLD`` seconds chooses the value
under it. Pure: time and inputs in; the cursor, the hold's progress and a chosen value out.

The trigger is also the crossing intention, so a trigger still held when an item appears
(or when the cursor moves) must be released first: a participant who was pressing it in
the last trial never answers by accident."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from ..wire.messages import JoystickMessage, PadMessage

MOVE_AT = 0.5  # deflection of the stick that counts as a move
REPEAT_AFTER, REPEAT_EVERY = 0.45, 0.15  # [s] a stick held aside moves again after, then every
PRESSED, RELEASED = 0.6, 0.3  # the trigger's hysteresis
HOLD = 1.0  # [s] the trigger held to choose


@dataclass
class PadChooser:
    options: tuple
    cursor: int
    _direction: int = 0
    _next_move: float = 0.0
    _pressed_at: float | None = None
    _wait_release: bool = True
    _chosen: bool = field(default=False)

    @classmethod
    def for_item(cls, item: dict) -> PadChooser | None:
        """A scale starts in its middle, a choice at its first option; a text item takes none."""
        if item.get("type") == "scale":
            lo, hi = int(item.get("min", 0)), int(item.get("max", 15))
            return cls(tuple(range(lo, hi + 1)), (hi - lo) // 2)
        if item.get("type") == "choice" and item.get("options"):
            return cls(tuple(item["options"]), 0)
        return None

    def step(self, now: float, right: float, up: float, trigger: float):
        """Take the inputs of one moment; the chosen value, once, when the hold completes."""
        d = 1 if right > MOVE_AT or up < -MOVE_AT else -1 if right < -MOVE_AT or up > MOVE_AT else 0
        moved = False
        if d != self._direction:
            self._direction, self._next_move, moved = d, now + REPEAT_AFTER, d != 0
        elif d and now >= self._next_move:
            self._next_move, moved = now + REPEAT_EVERY, True
        if moved:
            self.cursor = min(max(self.cursor + d, 0), len(self.options) - 1)
            if self._pressed_at is not None:  # moving while holding: let go and press again
                self._pressed_at, self._wait_release = None, True
        if trigger <= RELEASED:
            self._pressed_at, self._wait_release = None, False
        elif trigger >= PRESSED and self._pressed_at is None and not self._wait_release:
            self._pressed_at = now
        if self._pressed_at is not None and now - self._pressed_at >= HOLD and not self._chosen:
            self._chosen = True
            return self.options[self.cursor]
        return None

    def hold(self, now: float) -> float:
        """How far the hold has come, 0 to 1."""
        if self._chosen:
            return 1.0
        return 0.0 if self._pressed_at is None else min((now - self._pressed_at) / HOLD, 1.0)


Moment = tuple[float, float, float, float]  # [s] on the view's clock; stick right, stick up, trigger


def moments(samples: Sequence[JoystickMessage | PadMessage], last: Moment, now: float) -> list[Moment]:
    """The inputs at every trigger and stick sample since ``last`` (the previous frame's last
    moment), in the order sent, so that a nudge shorter than a late frame still counts; with no
    sample, the inputs held now. The samples keep the sender's spacing, placed on the view's clock
    so that the newest is ``now``; time never runs back."""
    t, right, up, trigger = last
    if not samples:
        return [(max(t, now), right, up, trigger)]
    ordered = sorted(samples, key=lambda m: m.t_src)
    offset = now - ordered[-1].t_src
    out = []
    for m in ordered:
        if isinstance(m, PadMessage):
            right, up = m.right, m.up
        else:
            trigger = m.value
        t = max(t, m.t_src + offset)
        out.append((t, right, up, trigger))
    return out
