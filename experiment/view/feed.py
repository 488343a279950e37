"""What a view hears on the bus: the latest vehicle state, the tracked participant, the
session's state and questionnaire, and (for the monitor only) the session's progress, the
loop's health and an unblinded color. Drained once per frame; invalid messages are counted and dropped."""

from __future__ import annotations

from collections import Counter

from ..lab.runtime import InputSlot
from ..wire import bus
from ..wire.messages import (
    JoystickMessage,
    PadMessage,
    VehicleMessage,
    WireError,
    decode_joystick,
    decode_json,
    decode_pad,
    decode_tracker,
    decode_vehicle,
)

PARTICIPANT = ("vehicle", "tracker", "joystick", "pad", "state", "questionnaire")  # never the unblinded key
DECODE = {"vehicle": decode_vehicle, "joystick": decode_joystick, "pad": decode_pad}
MONITOR = ("vehicle", "state", "progress", "health", "unblinded")


class Feed:
    """Subscriptions of one view, drained by ``poll`` from the view's own thread."""

    def __init__(self, s, rig: str, wants: tuple[str, ...], tracker_device: str | None = None):
        k = bus.Keys(rig)
        keys = {
            "vehicle": k.vehicle,
            "tracker": k.tracker(tracker_device or "*"),
            "joystick": k.joystick(),
            "pad": k.pad(),
            "state": k.session_state,
            "questionnaire": k.session_questionnaire,
            "progress": k.session_progress,
            "health": k.health("loop"),
            "unblinded": k.session_unblinded,
        }
        self._subs = {w: s.declare_subscriber(keys[w], bus.fifo(1024)) for w in wants}
        self.tracker = InputSlot("tracker", decode_tracker, tracker_device)
        self.vehicle: VehicleMessage | None = None
        self.vehicle_rx = 0.0  # [s] monotonic arrival of the latest vehicle message
        self.joystick: JoystickMessage | None = None  # the trigger, and the stick, for answering at the wall
        self.pad: PadMessage | None = None
        self.state: dict = {}
        self.questionnaire: dict = {}
        self.progress: dict = {}
        self.health: dict = {}
        self.unblinded: dict = {}
        self.rejected: Counter[str] = Counter()

    def poll(self, now: float) -> set[str]:
        """Take in what arrived; the names of what changed."""
        changed = set()
        for what, sub in self._subs.items():
            while (sample := sub.try_recv()) is not None:
                payload = sample.payload.to_bytes()
                try:
                    if what == "tracker":
                        if self.tracker.offer(str(sample.key_expr).rsplit("/", 1)[-1], payload, now):
                            changed.add(what)
                        continue
                    if what in DECODE:
                        setattr(self, what, DECODE[what](payload))
                        self.vehicle_rx = now if what == "vehicle" else self.vehicle_rx
                    else:
                        setattr(self, what, decode_json(payload))
                    changed.add(what)
                except WireError as e:
                    self.rejected[f"{what}:{e.reason}"] += 1
        return changed

    def close(self) -> None:
        for sub in self._subs.values():
            sub.undeclare()
