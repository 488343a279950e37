"""The loop's inputs: the latest valid sample of each device, and the watchdog over them.

A slot is fed every payload that arrives on its key; it decodes and validates each one,
counts rejects by reason (never raising into the loop) and follows one device at a time.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

from ..core.guards import Stale
from ..core.loop import Inputs
from ..core.samples import JoystickSample, TrackerSample
from .messages import WireError, decode_joystick, decode_tracker

RESTART_GAP = 1.0  # [s] a device silent this long may restart its sequence numbers
RESYNC = 3  # samples in a row, increasing but below the accepted sequence: a restarted sender


class InputSlot:
    """The latest *valid* sample of one input, fed from a drained channel.

    Each payload is decoded and validated; rejects are counted by reason, never
    raised. Without a named device the slot follows the first device it hears and
    counts the others as ignored, so two trackers are never mixed; only when the
    followed device has been silent for over a second does it follow another.

    Sequence numbers must increase. A sender that restarts (or a single spoofed sample
    with a huge number) leaves the real stream below the accepted one: after
    ``RESYNC`` increasing samples of it the slot follows it again, so one stray
    packet costs at most ``RESYNC - 1`` samples, never a second of them."""

    def __init__(self, kind: str, decode: Callable[[bytes], Any], device: str | None = None):
        self.kind, self.decode, self.device = kind, decode, device
        self.named = device is not None
        self.latest: Any = None
        self.last_rx = -math.inf  # [s] receive time of the latest valid sample
        self.last_seq = -1
        self.accepted = 0
        self.rejected: Counter[str] = Counter()
        self.ignored: Counter[str] = Counter()
        self.switches = 0
        self.resyncs = 0
        self._behind = (-1, 0)  # a stream below the accepted sequence: its last seq, its run length

    def offer(self, device: str, payload: bytes, rx: float) -> bool:
        if self.device is not None and device != self.device:
            if self.named or rx - self.last_rx <= RESTART_GAP:
                self.ignored[device] += 1
                return False
            self.device, self.last_seq = None, -1  # the followed device is gone: follow this one
            self.switches += 1
        try:
            m = self.decode(payload)
        except WireError as e:
            self.rejected[e.reason] += 1
            return False
        if self.device is None:
            self.device = device
        if m.seq <= self.last_seq and rx - self.last_rx < RESTART_GAP:
            last, run = self._behind
            self._behind = (m.seq, run + 1 if m.seq > last else 1)
            if self._behind[1] < RESYNC:
                self.rejected["duplicate" if m.seq == self.last_seq else "order"] += 1
                return False
            self.resyncs += 1
        self._behind = (-1, 0)
        self.latest, self.last_rx, self.last_seq = m, rx, m.seq
        self.accepted += 1
        return True

    def silent_for(self, now: float) -> float:
        return now - self.last_rx

    def counts(self) -> dict[str, Any]:
        return {
            "accepted": self.accepted,
            "rejected": sum(self.rejected.values()),
            "by_reason": dict(self.rejected),
            "ignored": dict(self.ignored),
            "device": self.device,
            "switches": self.switches,
            "resyncs": self.resyncs,
        }


@dataclass(frozen=True)
class Watchdog:
    tracker_timeout: float = 0.1  # [s]
    joystick_timeout: float = 0.5  # [s]

    def stale(self, tracker: InputSlot, joystick: InputSlot, now: float) -> Stale:
        out = []
        if tracker.silent_for(now) > self.tracker_timeout:
            out.append("tracker")
        if joystick.silent_for(now) > self.joystick_timeout:
            out.append("joystick")
        return cast(Stale, "+".join(out))


def inputs_of(tracker: InputSlot, joystick: InputSlot, stale: Stale) -> Inputs:
    """The loop's view of the slots: room position and intention with source times."""
    tm, jm = tracker.latest, joystick.latest
    return Inputs(
        TrackerSample(tm.t_src, tm.x, tm.y) if tm is not None else None,
        JoystickSample(jm.t_src, jm.value) if jm is not None else None,
        stale,
    )


def new_slots(tracker_device: str | None = None, joystick_device: str | None = None) -> tuple[InputSlot, InputSlot]:
    return InputSlot("tracker", decode_tracker, tracker_device), InputSlot("joystick", decode_joystick, joystick_device)


MAX_DEVICES = 16  # devices whose latest payload the loop keeps between trials, to prime a group trial's slots


class GroupInputs:
    """The slots of a trial of several pedestrians (a start request's ``pedestrians``): a named
    tracker and joystick slot per pedestrian, in the trial's order, primed with each device's
    latest payload heard before the start, so that the first tick sees every pedestrian."""

    def __init__(self, pedestrians: list[dict[str, str]], latest: dict[tuple[str, str], tuple[bytes, float]]):
        self.slots = [new_slots(p["tracker"], p["joystick"]) for p in pedestrians]
        self._by_key = {}
        for tracker, joystick in self.slots:
            self._by_key[("tracker", tracker.device)] = tracker
            self._by_key[("joystick", joystick.device)] = joystick
        for (kind, device), (payload, rx) in latest.items():
            if (slot := self._by_key.get((kind, device))) is not None:
                slot.offer(device, payload, rx)

    def offer(self, kind: str, device: str, payload: bytes, rx: float) -> None:
        if (slot := self._by_key.get((kind, device))) is not None:
            slot.offer(device, payload, rx)

    def each(self, watchdog: Watchdog, now: float) -> list[Stale]:
        """The watchdog's verdict on each pedestrian's inputs, in the trial's order."""
        return [watchdog.stale(tracker, joystick, now) for tracker, joystick in self.slots]

    def silent(self, watchdog: Watchdog, now: float) -> list[int]:
        """The numbers (1 = the first) of the pedestrians with a stale input."""
        return [i + 1 for i, v in enumerate(self.each(watchdog, now)) if v]

    def whose(self, watchdog: Watchdog, now: float) -> str:
        """Whose inputs are stale, for a refusal's text: " of pedestrian 2 (tracker)"."""
        each = self.each(watchdog, now)
        return " of pedestrian " + ", ".join(f"{i + 1} ({v})" for i, v in enumerate(each) if v)

    def stale(self, watchdog: Watchdog, now: float) -> Stale:
        """The watchdog's verdict over every pedestrian: an input kind is stale if any one's is."""
        kinds = {k for verdict in self.each(watchdog, now) for k in verdict.split("+") if k}
        return cast(Stale, "+".join(k for k in ("tracker", "joystick") if k in kinds))

    def inputs(self, stale: Stale) -> Inputs:
        (tracker, joystick), *others = self.slots
        first = inputs_of(tracker, joystick, stale)
        return first._replace(others=tuple(inputs_of(t, j, "")[:2] for t, j in others))

    def counts(self) -> list[dict[str, Any]]:
        return [{"tracker": t.counts(), "joystick": j.counts()} for t, j in self.slots]
