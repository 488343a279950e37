"""What a view hears on the bus: the latest vehicle state, every pedestrian of a trial of
several, the tracked participant, the running trial's scene (from the loop node: a view that
joins mid-trial asks for it), the session's state and questionnaire, and (for the monitor
only) the session's progress, the loop's health and an unblinded color. Drained once per
frame; invalid messages are counted and dropped."""

from __future__ import annotations

import time
from collections import Counter, deque

from ..wire import bus
from ..wire.inputs import InputSlot
from ..wire.messages import (
    JoystickMessage,
    PadMessage,
    PedestriansMessage,
    VehicleMessage,
    WireError,
    decode_joystick,
    decode_json,
    decode_pad,
    decode_pedestrians,
    decode_tracker,
    decode_vehicle,
)

PARTICIPANT = ("vehicle", "pedestrians", "scene", "tracker", "joystick", "pad", "state", "questionnaire")
DECODE = {"vehicle": decode_vehicle, "pedestrians": decode_pedestrians, "joystick": decode_joystick, "pad": decode_pad}
MONITOR = (
    "vehicle",
    "pedestrians",
    "scene",
    "state",
    "progress",
    "health",
    "unblinded",
)  # PARTICIPANT: never unblinded
ASK_EVERY = 1.0  # [s] a view without the running trial's scene asks the loop node for it


class Feed:
    """Subscriptions of one view, drained by ``poll`` from the view's own thread."""

    def __init__(self, s, rig: str, wants: tuple[str, ...], tracker_device: str | None = None):
        k = bus.Keys(rig)
        keys = {
            "vehicle": k.vehicle,
            "pedestrians": k.pedestrians,
            "scene": k.trial_scene,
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
        self._s, self._scene_key, self._asked = s, keys["scene"], -ASK_EVERY
        self._answers: deque = deque(maxlen=16)  # replies to the scene query, from Zenoh's thread
        self.tracker = InputSlot("tracker", decode_tracker, tracker_device)
        self.vehicle: VehicleMessage | None = None
        self.vehicle_rx = 0.0  # [s] monotonic arrival of the latest vehicle message
        self.pedestrians: PedestriansMessage | None = None  # a trial of several pedestrians only
        self.joystick: JoystickMessage | None = None  # the trigger, and the stick, for answering at the wall
        self.pad: PadMessage | None = None
        self.answering: list[JoystickMessage | PadMessage] = []  # this poll's trigger and stick samples, in order
        self.scene: dict = {}  # the loop's trial/scene message (empty: none heard)
        self.state: dict = {}
        self.questionnaire: dict = {}
        self.progress: dict = {}
        self.health: dict = {}
        self.unblinded: dict = {}
        self.rejected: Counter[str] = Counter()

    def poll(self, now: float) -> set[str]:
        """Take in what arrived; the names of what changed."""
        changed = set()
        self.answering = []
        if "scene" in self._subs:
            self._ask_scene()
            while self._answers:
                try:
                    self.scene = decode_json(self._answers.popleft())
                    changed.add("scene")
                except WireError as e:
                    self.rejected[f"scene:{e.reason}"] += 1
        for what, sub in self._subs.items():
            while (sample := sub.try_recv()) is not None:
                payload = sample.payload.to_bytes()
                try:
                    if what == "tracker":
                        if self.tracker.offer(str(sample.key_expr).rsplit("/", 1)[-1], payload, now):
                            changed.add(what)
                        continue
                    if what in ("joystick", "pad"):
                        m = decode_joystick(payload) if what == "joystick" else decode_pad(payload)
                        setattr(self, what, m)
                        self.answering.append(m)
                    elif what in DECODE:
                        setattr(self, what, DECODE[what](payload))
                        self.vehicle_rx = now if what == "vehicle" else self.vehicle_rx
                    else:
                        setattr(self, what, decode_json(payload))
                    changed.add(what)
                except WireError as e:
                    self.rejected[f"{what}:{e.reason}"] += 1
        if self.pedestrians is not None and self._no_group():
            self.pedestrians = None
            changed.add("pedestrians")
        return changed

    def _no_group(self) -> bool:
        """The trial of several is over (the vehicle idle, the scene not running) or the
        running trial is of one pedestrian (its scene names none)."""
        vm, sc = self.vehicle, self.scene
        return (vm is not None and vm.state == "idle") or (
            bool(sc) and not (sc.get("running") and sc.get("pedestrians"))
        )

    def follow_tracker(self, device: str | None) -> None:
        """Follow the tracker ``device`` from now on (None: the first one heard), as the
        running trial names it for the page's pedestrian."""
        if device != (self.tracker.device if self.tracker.named else None):
            self.tracker = InputSlot("tracker", decode_tracker, device)

    def _ask_scene(self) -> None:
        """Ask the loop node for the running trial's scene while a trial runs that this view
        has no scene of (it joined mid-trial); never waits: the reply comes on Zenoh's thread."""
        running = self.vehicle is not None and self.vehicle.state != "idle"
        t = time.monotonic()
        if self.scene.get("running") or not running or t - self._asked < ASK_EVERY:
            return
        self._asked = t

        def reply(r) -> None:
            if r.ok is not None:
                self._answers.append(r.ok.payload.to_bytes())

        self._s.get(self._scene_key, handler=reply, timeout=2.0)

    def close(self) -> None:
        for sub in self._subs.values():
            sub.undeclare()
