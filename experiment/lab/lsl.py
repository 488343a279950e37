"""The Lab Streaming Layer at the rig's edge: its configuration (discovery on this machine only
unless a flag says otherwise), finding a stream by name or query, its clock, and the LSL bridge —
any motion-capture stream as the participant's position, any LSL stream as the crossing intention,
published on the rig's keys exactly as the Vive and gamepad bridges publish them.

LSL's ``local_clock()`` is ``std::chrono::steady_clock``, which is ``CLOCK_MONOTONIC`` on Linux —
the loop's clock (measured here: ``local_clock() − time.monotonic()`` 1–2 µs, the spread of the two
calls). A sample's LSL time stamp plus its inlet's ``time_correction()`` (the offset from the
sender's clock to this machine's, which liblsl measures by probes, ~−30 µs on one machine) is
therefore a ``t_src`` on the loop's clock, and the loop's staleness checks hold for it.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.cache import cache_dir
from ..core.params import build, param
from ..wire import bus
from ..wire.messages import JoystickMessage, TrackerMessage, encode_joystick, encode_json, encode_tracker
from .bridges import TriggerMapping, intention_from_raw
from .runtime import realtime_priority, realtime_process

SCOPES = ("machine", "lan")
# liblsl's own keys (liblsl src/api_config.cpp): machine scope sends its resolve queries to the
# machine group only (127.0.0.1, multicast TTL 0) and binds the multicast responders to
# loopback; no known peers are asked. liblsl has no setting for the address of its data (TCP)
# and time (UDP) servers: they listen on every interface (docs/WIRE.md, "Lab Streaming Layer").
MACHINE_CONFIG = """\
; written by hil-experiment (experiment/lab/lsl.py): LSL discovery on this machine only
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
ListenAddress = 127.0.0.1
[lab]
KnownPeers = {}
[log]
level = -2
"""
LAN_SCOPE_NOTE = (
    "LSL: --lsl-scope lan: liblsl's own configuration applies (LSLAPICFG, ./lsl_api.cfg, ~/lsl_api/lsl_api.cfg "
    "or /etc/lsl_api/lsl_api.cfg; its default ResolveScope is 'site'): every machine of the network finds this "
    "process's streams and can read them, and it finds theirs"
)
AXES = ("x", "-x", "y", "-y", "z", "-z")


def config_path() -> Path:
    """Where the machine-scope configuration is written (core.cache: $HIL_CACHE, else ~/.cache/hil-experiment)."""
    return cache_dir() / "lsl_api-machine.cfg"


def use_lsl_config(scope: str, say: Callable[[str], object] | None = None) -> str | None:
    """Point liblsl at the rig's configuration before this process first uses it (liblsl reads its
    configuration once, at its first resolve, outlet or inlet); the path, or None for ``lan``. The
    variable is inherited, so the processes this one starts use the same configuration."""
    if scope not in SCOPES:
        raise ValueError(f"--lsl-scope {scope!r} is not allowed; allowed: {', '.join(SCOPES)}")
    if scope == "lan":
        (say or (lambda m: print(m, file=sys.stderr)))(LAN_SCOPE_NOTE)
        if os.environ.get("LSLAPICFG") == str(config_path()):  # inherited from a machine-scope parent
            del os.environ["LSLAPICFG"]
        return os.environ.get("LSLAPICFG")
    path = config_path()
    if not path.is_file() or path.read_text() != MACHINE_CONFIG:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(MACHINE_CONFIG)
        os.replace(tmp, path)
    os.environ["LSLAPICFG"] = str(path)
    return str(path)


def predicate(query: str) -> str:
    """An LSL stream's name, or an XPath 1.0 predicate over its description (``type='MoCap'``,
    ``name='Rigid1' and hostname='mocap-pc'``), as the predicate liblsl resolves."""
    query = query.strip()
    if not query:
        raise ValueError("an LSL stream is named by its name or a query such as type='MoCap'; got nothing")
    if any(c in query for c in "='[]"):
        if query.count("'") % 2:
            raise ValueError(f"LSL query {query!r}: unbalanced quotes; e.g. type='MoCap' or name='Rigid1'")
        return query
    if "'" in query:
        raise ValueError(f"LSL stream name {query!r}: a name cannot hold a quote")
    return f"name='{query}'"


def resolve(query: str, wait: float, say: Callable[[str], object]) -> Any:
    """The one LSL stream that matches ``query``, waiting up to ``wait`` seconds (inf: until it
    appears); two matches are an error that names them (two rigid bodies are never mixed)."""
    import pylsl

    pred, deadline, told = predicate(query), time.monotonic() + wait, 0.0
    while True:
        found = pylsl.resolve_bypred(pred, 0, 1.0)  # minimum 0: wait the whole second, to see every match
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            names = "; ".join(
                f"{i.name()} (type {i.type()}, source {i.source_id() or '-'}, {i.hostname()})" for i in found
            )
            raise ValueError(f"{len(found)} LSL streams match {pred}: {names}; name one (e.g. source_id='...')")
        now = time.monotonic()
        if now >= deadline:
            seen = ", ".join(f"{i.name()} (type {i.type()})" for i in pylsl.resolve_streams(1.0)) or "none"
            raise ConnectionError(f"no LSL stream matches {pred} after {wait:g} s; streams seen: {seen}")
        if now - told >= 10.0:
            say(f"waiting for an LSL stream matching {pred} ...")
            told = now


@dataclass(frozen=True)
class LslTracker:
    """Which channels of a mocap stream hold its position, how its axes map onto the room's
    (x, y on the floor, z up: the frame a protocol's calibration maps onto the scene), and its unit."""

    x_channel: int = param(0, lo=0, hi=1023)  # the stream's channel holding its X
    y_channel: int = param(1, lo=0, hi=1023)
    z_channel: int = param(2, lo=0, hi=1023)
    room_x: str = param("x", choices=AXES)  # the stream's axis (sign included) that is the room's x
    room_y: str = param("y", choices=AXES)
    room_z: str = param("z", choices=AXES)  # up: a Y-up system (OptiTrack Motive) maps x, -z, y
    scale: float = param(1.0, lo=1e-6, hi=1e3)  # [m] per unit of the stream: 0.001 for millimetres


def lsl_trigger(**given: Any) -> TriggerMapping:
    """The intention's mapping from an LSL channel: channel 0 read as 0 (released) .. 1 (pressed)."""
    return build(TriggerMapping, {"index": 0, "released": 0.0, "pressed": 1.0, **given}, "lsl joystick")


def room_position(sample: Sequence[float], m: LslTracker) -> tuple[float, float, float] | None:
    """The room position of a mocap sample, None while the body is lost (a non-finite value, or
    exactly the origin, as motion-capture systems mark an occluded body)."""
    src = {"x": sample[m.x_channel], "y": sample[m.y_channel], "z": sample[m.z_channel]}
    if not all(math.isfinite(v) for v in src.values()) or all(v == 0.0 for v in src.values()):
        return None
    pick = lambda axis: (-1.0 if axis[0] == "-" else 1.0) * src[axis[-1]] * m.scale  # noqa: E731
    return pick(m.room_x), pick(m.room_y), pick(m.room_z)


def check_stream(info: Any, channels: Sequence[int], what: str) -> None:
    """A stream the bridge can read: numeric, with the channels the mapping names."""
    if info.channel_format() == 3:  # cf_string
        raise ValueError(f"LSL stream {info.name()!r} ({what}) carries text; a numeric stream is needed")
    if max(channels) >= info.channel_count():
        raise ValueError(
            f"LSL stream {info.name()!r} ({what}) has {info.channel_count()} channels; "
            f"channel {max(channels)} was asked for (channels count from 0)"
        )


class Inlet:
    """One resolved stream read on a thread of its own: each sample converted (None: skipped) and
    published with its time stamp on this machine's monotonic clock."""

    def __init__(
        self,
        info: Any,
        convert: Callable[[list[float]], Any],
        publish: Callable[[float, Any], None],
        realtime: bool = False,
    ):
        import pylsl

        self.info, self.convert, self.publish, self.realtime = info, convert, publish, realtime
        self.inlet = pylsl.StreamInlet(info, max_buflen=2, recover=True)
        self.offset = self.inlet.time_correction(timeout=5.0)  # [s] the sender's clock -> this machine's
        self.counts = {"received": 0, "published": 0, "skipped": 0}
        self.last_t_src = math.nan
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"lsl-{info.name()[:10]}", daemon=True)

    def _run(self) -> None:
        if self.realtime:  # the loop's priority: a sample is passed on the moment it arrives (normal if not allowed)
            realtime_priority()
        next_correction = time.monotonic() + 1.0
        while not self.stop.is_set():
            sample, ts = self.inlet.pull_sample(timeout=0.1)
            if sample is None:
                continue
            self.counts["received"] += 1
            value = self.convert(sample)
            if value is None:
                self.counts["skipped"] += 1
                continue
            self.last_t_src = ts + self.offset
            self.publish(self.last_t_src, value)
            self.counts["published"] += 1
            if time.monotonic() >= next_correction:  # liblsl re-measures every few seconds; take its latest
                next_correction = time.monotonic() + 1.0
                try:
                    self.offset = self.inlet.time_correction(timeout=0.0)
                except Exception:  # no fresh estimate yet: the last one stays
                    pass

    def health(self) -> dict[str, Any]:
        i = self.info
        age = (time.monotonic() - self.last_t_src) * 1e3 if math.isfinite(self.last_t_src) else None
        return {
            "stream": i.name(),
            "type": i.type(),
            "source_id": i.source_id(),
            "hostname": i.hostname(),
            "nominal_rate": i.nominal_srate(),
            **self.counts,
            "clock_offset_ms": self.offset * 1e3,
            "last_sample_age_ms": age,
        }


def run_lsl_bridge(
    tracker: str,
    joystick: str | None,
    mapping: LslTracker,
    trigger: TriggerMapping,
    rig: str,
    endpoints: bus.Endpoints,
    device: str = "lsl",
    realtime: bool = False,
    wait: float = math.inf,
    duration: float | None = None,
) -> dict[str, Any]:
    """The mocap stream ``tracker`` on ``tracker/<device>`` (and the stream ``joystick`` on
    ``joystick/<device>``), every sample as it arrives; health on ``health/bridge-<device>`` once a
    second; ready (``ready/bridge-<device>``) once the streams are open."""
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    found = [("tracker", resolve(tracker, wait, say))]
    if joystick is not None:
        found.append(("joystick", resolve(joystick, wait, say)))
    check_stream(found[0][1], (mapping.x_channel, mapping.y_channel, mapping.z_channel), "tracker")
    if joystick is not None:
        check_stream(found[1][1], (trigger.index,), "joystick")
    if realtime:
        realtime_process()
    keys = bus.Keys(rig)
    with bus.session(endpoints, wait=math.inf, say=say) as s:
        base = time.time_ns() // 1000  # sequence numbers increase across restarts, as the other bridges'
        pos = s.declare_publisher(keys.tracker(device), express=True, priority=bus.Priority.REAL_TIME)
        seq = {"tracker": base, "joystick": base}

        def put_tracker(t: float, p: tuple[float, float, float]) -> None:
            seq["tracker"] += 1
            pos.put(encode_tracker(TrackerMessage(seq["tracker"], t, *p, 1.0, 0.0, 0.0, 0.0)))

        inlets = [Inlet(found[0][1], lambda smp: room_position(smp, mapping), put_tracker, realtime)]
        if joystick is not None:
            js = s.declare_publisher(keys.joystick(device), express=True, priority=bus.Priority.REAL_TIME)

            def put_joystick(t: float, raw: float) -> None:
                seq["joystick"] += 1
                js.put(encode_joystick(JoystickMessage(seq["joystick"], t, intention_from_raw(raw, trigger))))

            inlets.append(Inlet(found[1][1], lambda smp: float(smp[trigger.index]), put_joystick, realtime))
        return _serve(s, keys, device, dict(zip([k for k, _ in found], inlets)), duration)


def _serve(s: bus.Bus, keys: bus.Keys, device: str, inlets: dict[str, Inlet], duration: float | None) -> dict:
    """Run the inlets, announce the bridge, publish its health once a second until interrupted."""
    health_pub = s.declare_publisher(keys.health(f"bridge-{device}"))
    for inlet in inlets.values():
        inlet.thread.start()
    ready = bus.announce(s, keys, f"bridge-{device}")
    t0 = time.monotonic()
    try:
        while duration is None or time.monotonic() - t0 < duration:
            health = {"node": f"bridge-{device}", "inputs": {k: i.health() for k, i in inlets.items()}}
            health_pub.put(encode_json(health))
            time.sleep(1.0 if duration is None else min(1.0, max(0.0, duration - (time.monotonic() - t0))))
    except KeyboardInterrupt:
        pass
    finally:
        ready.undeclare()
        for inlet in inlets.values():
            inlet.stop.set()
        for inlet in inlets.values():
            inlet.thread.join(1.0)
    return {k: i.counts for k, i in inlets.items()}


def tracker_mapping(data: dict[str, Any] | None, flags: dict[str, Any], where: str) -> LslTracker:
    """The rig file's tracker mapping (key path ``where``) with the flags given on top."""
    return build(LslTracker, {**(data or {}), **{k: v for k, v in flags.items() if v is not None}}, where)
