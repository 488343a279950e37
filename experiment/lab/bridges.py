"""Device bridges: a gamepad (SDL via pygame) as the intention, a Vive tracker (OpenVR)
as the position, each published at 90 Hz on the rig's keys. A bridge waits for the
rig's hub and outlives it: Zenoh clients reconnect when the loop node restarts.

The hardware is read through one injected function (``read``), so the bridges are
tested without devices; ``pygame_reader`` and ``openvr_reader`` are the real ones
(optional extras: ``pip install -e '.[gamepad]'`` / ``'.[vive]'``).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TypeVar

from ..core.params import param
from ..wire import bus
from ..wire.messages import JoystickMessage, PadMessage, TrackerMessage, encode_joystick, encode_pad, encode_tracker
from .clock import Clock, MonotonicClock, Runner
from .runtime import realtime_priority, realtime_process

Reading = TypeVar("Reading")  # what a device's reader gives: a trigger's raw value, a tracker's pose


@dataclass(frozen=True)
class TriggerMapping:
    """How a raw axis or button becomes the crossing intention in [0, 1]."""

    source: str = param("axis", choices=("axis", "button"))
    index: int = param(5, lo=0, hi=64)  # axis 5 is the right trigger of most SDL gamepads
    released: float = param(-1.0, lo=-1.0, hi=1.0)  # raw value when not pressed (calibrate!)
    pressed: float = param(1.0, lo=-1.0, hi=1.0)  # raw value when fully pressed
    dead_zone: float = param(0.05, lo=0.0, hi=0.5)  # below this (after scaling) counts as 0


def intention_from_raw(raw: float, m: TriggerMapping) -> float:
    """Scale a raw reading to [0, 1] between the calibrated ends, with a dead zone so
    that a resting trigger's noise reads as no intention at all."""
    if not math.isfinite(raw):
        return 0.0
    if m.source == "button":
        return 1.0 if raw >= 0.5 else 0.0
    span = m.pressed - m.released
    v = (raw - m.released) / span if span else 0.0
    v = min(max(v, 0.0), 1.0)
    return 0.0 if v < m.dead_zone else (v - m.dead_zone) / (1.0 - m.dead_zone)


def pygame_reader(joystick: int, m: TriggerMapping) -> tuple[Callable[[], float], Callable[[], tuple[float, float]]]:
    """Readers of SDL joystick ``joystick``: the raw value of the trigger's axis or button,
    and where its d-pad or left stick points."""
    import os

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import pygame

    pygame.init()
    pygame.joystick.init()
    if pygame.joystick.get_count() <= joystick:
        raise ConnectionError(f"no SDL joystick {joystick} (found {pygame.joystick.get_count()})")
    js = pygame.joystick.Joystick(joystick)
    js.init()

    def read() -> float:
        pygame.event.pump()
        return float(js.get_axis(m.index) if m.source == "axis" else js.get_button(m.index))

    def stick() -> tuple[float, float]:
        """The d-pad if pressed, else the left stick: (right, up), for answering at the wall."""
        hat = js.get_hat(0) if js.get_numhats() else (0, 0)
        if hat != (0, 0):
            return float(hat[0]), float(hat[1])
        if js.get_numaxes() < 2:
            return 0.0, 0.0
        clip = lambda v: min(max(float(v), -1.0), 1.0)  # noqa: E731
        return clip(js.get_axis(0)), clip(-js.get_axis(1))  # SDL's y points down

    return read, stick


_VR_TO_ROOM = ((1, 0, 0), (0, 0, -1), (0, 1, 0))  # OpenVR (x right, y up, z back) -> room (x, y floor, z up)


def quaternion(r) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a 3×3 rotation matrix."""
    tr = r[0][0] + r[1][1] + r[2][2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return (0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s)
    if r[0][0] > r[1][1] and r[0][0] > r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[0][0] - r[1][1] - r[2][2])
        return ((r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s)
    if r[1][1] > r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[1][1] - r[0][0] - r[2][2])
        return ((r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s)
    s = 2.0 * math.sqrt(1.0 + r[2][2] - r[0][0] - r[1][1])
    return ((r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s)


def calibrate(
    read: Callable[[], float], seconds: float, clock: Clock | None = None
) -> tuple[float, float, float, float]:
    """Watch a trigger pressed and released for ``seconds``: (min, max, released, pressed),
    taking the first reading as the released end."""
    clock = clock or MonotonicClock()
    t0 = clock.now()
    seen: list[float] = []
    while clock.now() - t0 < seconds:
        seen.append(read())
        clock.sleep_until(clock.now() + 0.01)
    return min(seen), max(seen), seen[0], max(seen, key=lambda v: abs(v - seen[0]))


def pose_from_matrix(m) -> tuple[float, ...]:
    """OpenVR's 3×4 device-to-room matrix as the room pose the wire carries: position
    (x, y on the floor, z up) and orientation (w, x, y, z), both in room axes."""
    t = _VR_TO_ROOM
    pos = tuple(sum(t[i][a] * m[a][3] for a in range(3)) for i in range(3))
    rot = [[sum(t[i][a] * m[a][b] * t[j][b] for a in range(3) for b in range(3)) for j in range(3)] for i in range(3)]
    return (*pos, *quaternion(rot))


def openvr_reader(serial: str | None = None) -> Callable[[], tuple[float, ...] | None]:
    """The pose of the first (or the named) Vive tracker, None while it is not tracked."""
    import openvr

    vr = openvr.init(openvr.VRApplication_Other)

    def find() -> int | None:
        for i in range(openvr.k_unMaxTrackedDeviceCount):
            if vr.getTrackedDeviceClass(i) != openvr.TrackedDeviceClass_GenericTracker:
                continue
            if serial is None or vr.getStringTrackedDeviceProperty(i, openvr.Prop_SerialNumber_String) == serial:
                return i
        return None

    index = find()
    if index is None:
        raise ConnectionError(f"no Vive tracker{' ' + serial if serial else ''} found by OpenVR")

    def read():
        poses = vr.getDeviceToAbsoluteTrackingPose(openvr.TrackingUniverseStanding, 0, openvr.k_unMaxTrackedDeviceCount)
        p = poses[index]
        if not (p.bPoseIsValid and p.bDeviceIsConnected):
            return None
        return pose_from_matrix(p.mDeviceToAbsoluteTracking)

    return read


def pump(
    read: Callable[[], Reading | None],
    publish: Callable[[int, float, Reading], None],
    rate: float = 90.0,
    clock: Clock | None = None,
    ticks: int | None = None,
    duration: float | None = None,
) -> dict[str, int | str]:
    """Read the device at absolute deadlines and publish each reading (None: skipped,
    so that the loop's watchdog sees a lost device instead of a frozen one). A deadline
    the process missed is skipped and counted, never made up by a burst of readings."""
    runner = Runner(rate, clock, keep=1)
    base = time.time_ns() // 1000 if isinstance(runner.clock, MonotonicClock) else 0  # increasing across restarts
    counts = {"published": 0, "skipped": 0, "errors": 0, "missed_deadlines": 0}
    last_error: dict[str, str] = {}  # the latest failure's words, reported after the counts
    t0 = runner.clock.now()

    def tick(k: int, now: float) -> None:
        if duration is not None and now - t0 >= duration:
            runner.stop.set()
            return
        try:
            value = read()
        except (OSError, RuntimeError, ValueError) as e:  # a flaky device must not end the bridge
            counts["errors"] += 1
            last_error["last_error"] = str(e)
            return
        if value is None:
            counts["skipped"] += 1
            return
        publish(base + k + 1, runner.clock.now(), value)
        counts["published"] += 1

    try:
        runner.run(tick, ticks)
    except KeyboardInterrupt:
        pass
    counts["missed_deadlines"] = runner.timing.missed
    return {**counts, **last_error}


@contextmanager
def _bridge_session(endpoints: bus.Endpoints, realtime: bool, rig: str, device: str):
    """A session that waits for the hub (and outlives it), announcing the bridge ready
    (``ready/bridge-<device>``: its device is open); with ``realtime``, every thread of
    the bridge runs with SCHED_FIFO when allowed, as the loop node's do."""
    if realtime:
        realtime_process()
    with bus.session(endpoints, wait=math.inf, say=lambda m: print(m, file=sys.stderr)) as s:
        if realtime:
            realtime_priority()
        ready = bus.announce(s, bus.Keys(rig), f"bridge-{device}")
        try:
            yield s
        finally:
            ready.undeclare()


def run_gamepad_bridge(
    read: Callable[[], float],
    mapping: TriggerMapping,
    rig: str,
    endpoints: bus.Endpoints,
    device: str = "gamepad",
    realtime: bool = False,
    stick: Callable[[], tuple[float, float]] | None = None,
    **kw,
) -> dict[str, int | str]:
    """The trigger as the crossing intention on ``joystick/<device>``; with ``stick`` (a
    reader of (right, up)), the stick or d-pad on ``pad/<device>`` too, for the questionnaires."""
    with _bridge_session(endpoints, realtime, rig, device) as s:
        keys = bus.Keys(rig)
        pub = s.declare_publisher(keys.joystick(device), express=True, priority=bus.Priority.REAL_TIME)
        pad = s.declare_publisher(keys.pad(device)) if stick is not None else None

        def publish(seq: int, t: float, raw: float) -> None:
            pub.put(encode_joystick(JoystickMessage(seq, t, intention_from_raw(raw, mapping))))
            if pad is not None and stick is not None:  # both or neither
                pad.put(encode_pad(PadMessage(seq, t, *stick())))

        return pump(read, publish, **kw)


def run_vive_bridge(
    read: Callable[[], tuple[float, ...] | None],
    rig: str,
    endpoints: bus.Endpoints,
    device: str = "vive",
    realtime: bool = False,
    **kw,
) -> dict[str, int | str]:
    with _bridge_session(endpoints, realtime, rig, device) as s:
        pub = s.declare_publisher(bus.Keys(rig).tracker(device), express=True, priority=bus.Priority.REAL_TIME)
        return pump(read, lambda seq, t, pose: pub.put(encode_tracker(TrackerMessage(seq, t, *pose))), **kw)
