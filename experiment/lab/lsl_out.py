"""The rig's LSL outlet (``experiment lsl-out``), a process of its own so that the loop's tick
never pays for it: the vehicle's and the pedestrian's state at the loop's rate, and a marker
stream — trial start and end with the trial's id and color, the vehicle's visible decisions, the
light strip's state, the watchdog and the conflict rule, questionnaires' start and end — so that
LabRecorder records them beside EEG, gaze or motion capture in one XDF file.

It hears only what a participant's view may hear and the trial events (docs/WIRE.md), none of
which names the algorithm behind a color: the start requests and tick batches never reach it.
Every marker of a trial is stamped on the loop's clock (the event's ``monotonic`` plus its trial
time), which is LSL's on this machine (experiment/lab/lsl.py), so a marker lands on its tick.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

from ..core.ehmi import Ehmi, ehmi_state
from ..wire import bus
from ..wire.messages import VEHICLE_STATES, VehicleMessage, WireError, decode_json, decode_vehicle

STATE_CHANNELS = (  # (label, unit) of the state stream's channels: the vehicle message's, never an algorithm's
    ("tick", ""),
    ("t", "s"),
    ("x_veh", "m"),
    ("v_veh", "m/s"),
    ("a_veh", "m/s^2"),
    ("y_ped", "m"),
    ("v_ped", "m/s"),
    ("x_ped", "m"),
    ("intention", ""),
    ("ehmi", ""),
    ("state", ""),
    ("t_end", "s"),
)
EVENT_FIELDS = {  # the trial events that become markers, and the fields each marker keeps
    "trial_started": ("trial_id", "scenario"),
    "trial_ended": ("trial_id", "end", "flags", "metrics"),
    "conflict": ("trial_id", "action"),
    "watchdog": ("trial_id", "input"),
    "watchdog_recovered": ("trial_id", "input"),
}
MARKER_NAMES = {"trial_started": "trial_start", "trial_ended": "trial_end"}
COLOR_WAIT = 1.0  # [s] a trial's start marker waits this long at most for the trial's color

# liblsl has no setting for where an outlet's data and time servers listen (lab/lsl.py): say so
DATA_PORTS = (
    "LSL: the streams' data (TCP) and time (UDP) servers listen on every interface, ports 16572-16604 "
    "(liblsl cannot bind them to loopback); block those ports at the firewall if other machines must not read them"
)


def subscribed(keys: bus.Keys) -> dict[str, str]:
    """Every key this process hears: what a view hears, and the trial's events. Never the trial
    control (start requests name the algorithm), tick batches, or the monitor's unblinding."""
    return {
        "vehicle": keys.vehicle,
        "events": keys.trial_events,
        "scene": keys.trial_scene,
        "session": keys.session_state,
    }


Marker = tuple[float, dict[str, Any]]  # (LSL time stamp [s], the marker's fields)


class Markers:
    """The marker stream's logic, pure: wire messages in, time-stamped markers out."""

    def __init__(self) -> None:
        self.trial: str | None = None
        self.t0 = math.nan  # [s] the running trial's tick 0 on the loop's clock
        self.color = ""
        self.pending: tuple[float, float, dict[str, Any]] | None = None  # a start waiting for its color
        self.vehicle_state = "idle"
        self.ehmi = -1
        self.decision = Ehmi.OFF
        self.phase: str | None = None
        self.questionnaire: dict[str, Any] = {}

    def event(self, ev: dict[str, Any], now: float) -> list[Marker]:
        name = ev.get("event")
        if name not in EVENT_FIELDS:
            return []
        fields = {k: ev[k] for k in EVENT_FIELDS[name] if k in ev}
        out: list[Marker] = []
        if name == "trial_started":
            self.trial, self.t0 = ev.get("trial_id"), float(ev.get("monotonic", now))  # color: the scene's or the car's
            self.decision, self.ehmi = Ehmi.OFF, -1
            self.pending = (self.t0, now, {"marker": "trial_start", **fields})
            return self._resolve(now)
        t = ev.get("t")
        at = self.t0 + float(t) if isinstance(t, (int, float)) and math.isfinite(self.t0) else now
        if name == "trial_ended":
            out += self._resolve(now, force=True)
            fields["color"] = self.color
            self.trial, self.t0, self.color = None, math.nan, ""
        out.append((at, {"marker": MARKER_NAMES.get(name, name), **fields}))
        return out

    def _resolve(self, now: float, force: bool = False) -> list[Marker]:
        """The pending start once its color is known (or, after COLOR_WAIT or ``force``, without)."""
        if self.pending is None or not (self.color or force or now - self.pending[1] >= COLOR_WAIT):
            return []
        at, _, fields = self.pending
        self.pending = None
        return [(at, {**fields, "color": self.color})]

    def vehicle(self, m: VehicleMessage, now: float) -> list[Marker]:
        """Markers of what the vehicle shows: its state, the light strip, and yielding or going by the
        light's rule (core.ehmi: the same for every algorithm, from the motion alone)."""
        out: list[Marker] = []
        running = m.state in ("running", "minimal_risk")
        if running and m.color:
            self.color = m.color
        out += self._resolve(now)
        tid = {"trial_id": self.trial} if self.trial else {}
        if m.state != self.vehicle_state:
            out.append((m.t_src, {"marker": "vehicle_state", "state": m.state, **tid}))
            self.vehicle_state = m.state
        if not running:
            return out
        code = int(m.ehmi)
        if code != self.ehmi:
            if self.ehmi >= 0 or code != Ehmi.OFF:
                out.append((m.t_src, {"marker": "ehmi", "state": Ehmi(code).name.lower(), **tid}))
            self.ehmi = code
        decision = ehmi_state(self.decision, m.v_veh, m.a_veh, m.x_veh < 0.0)
        if decision != self.decision:
            out.append((m.t_src, {"marker": "decision", "vehicle": decision.name.lower(), **tid}))
            self.decision = decision
        return out

    def scene(self, sc: dict[str, Any], now: float) -> list[Marker]:
        """The running trial's color, from its scene (put at each start)."""
        if sc.get("running") and isinstance(sc.get("color"), str) and sc["color"]:
            self.color = sc["color"]
        return self._resolve(now)

    def session(self, st: dict[str, Any], now: float) -> list[Marker]:
        """Questionnaires' start and end, from the session's phase."""
        phase = st.get("phase")
        out: list[Marker] = []
        if phase == self.phase:
            return out
        if self.phase == "questionnaire":
            out.append((now, {"marker": "questionnaire_end", **self.questionnaire}))
        if phase == "questionnaire":
            self.questionnaire = {k: st[k] for k in ("questionnaire", "block") if k in st}
            out.append((now, {"marker": "questionnaire_start", **self.questionnaire}))
        self.phase = phase if isinstance(phase, str) else None
        return out


def state_sample(m: VehicleMessage) -> list[float]:
    """The state stream's sample of a vehicle message, in STATE_CHANNELS' order (NaN where none)."""
    return [
        float(m.tick), m.t, m.x_veh, m.v_veh, m.a_veh, m.y_ped, m.v_ped, m.x_ped, m.intention, m.ehmi,
        float(VEHICLE_STATES.index(m.state)), m.t_end,
    ]  # fmt: skip


def outlets(rig: str, rate: float) -> tuple[Any, Any]:
    """The state and marker outlets of rig ``rig`` (names and source ids ``hil-<rig>-state``/``-markers``)."""
    import pylsl

    info = pylsl.StreamInfo(f"hil-{rig}-state", "HIL-State", len(STATE_CHANNELS), rate, "double64", f"hil-{rig}-state")
    chans = info.desc().append_child("channels")
    for label, unit in STATE_CHANNELS:
        ch = chans.append_child("channel")
        ch.append_child_value("label", label)
        ch.append_child_value("unit", unit)
    info.desc().append_child_value("rig", rig)
    markers = pylsl.StreamInfo(f"hil-{rig}-markers", "Markers", 1, 0.0, "string", f"hil-{rig}-markers")
    markers.desc().append_child_value("rig", rig)
    return pylsl.StreamOutlet(info), pylsl.StreamOutlet(markers)


def run_lsl_out(
    rig: str, endpoints: bus.Endpoints, rate: float = 90.0, duration: float | None = None
) -> dict[str, int]:
    """Serve the rig's state and markers on LSL until interrupted (or for ``duration`` seconds)."""
    say: Callable[[str], object] = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    keys = bus.Keys(rig)
    counts = {"state": 0, "markers": 0, "rejected": 0}
    with bus.session(endpoints, wait=math.inf, say=say) as s:
        subs = {name: s.declare_subscriber(key, bus.fifo(4096)) for name, key in subscribed(keys).items()}
        state_out, marker_out = outlets(rig, rate)
        logic = Markers()
        ready = bus.announce(s, keys, "lsl-out")
        say(f"LSL: streams hil-{rig}-state and hil-{rig}-markers")
        say(DATA_PORTS)
        t_end = math.inf if duration is None else time.monotonic() + duration

        def push(markers: list[Marker]) -> None:
            for at, fields in markers:
                marker_out.push_sample([json.dumps(fields, allow_nan=False)], at)
                counts["markers"] += 1

        try:
            while time.monotonic() < t_end:
                heard = False
                for name, sub in subs.items():
                    while (sample := sub.try_recv()) is not None:
                        heard = True
                        now = time.monotonic()
                        try:
                            payload = sample.payload.to_bytes()
                            if name == "vehicle":
                                m = decode_vehicle(payload)
                                state_out.push_sample(state_sample(m), m.t_src)
                                counts["state"] += 1
                                push(logic.vehicle(m, now))
                            elif name == "events":
                                push(logic.event(decode_json(payload), now))
                            elif name == "scene":
                                push(logic.scene(decode_json(payload), now))
                            elif name == "session":
                                push(logic.session(decode_json(payload), now))
                        except (WireError, ValueError, TypeError, KeyError):
                            counts["rejected"] += 1
                push(logic._resolve(time.monotonic()))
                if not heard:
                    time.sleep(0.001)
        except KeyboardInterrupt:
            pass
        finally:
            ready.undeclare()
    return counts
