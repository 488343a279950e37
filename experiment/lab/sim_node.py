"""A simulated participant as a node on the bus: tracker and joystick at 90 Hz in real
time, reacting to the vehicle it receives, as a person with devices would."""

from __future__ import annotations

import sys
import time

from ..core.people import BEHAVIOURS, initial_state, make_person, person_step
from ..core.scene import Geometry
from ..wire import bus
from ..wire.messages import (
    JoystickMessage,
    TrackerMessage,
    WireError,
    decode_json,
    decode_vehicle,
    encode_joystick,
    encode_tracker,
)
from .runtime import MonotonicClock


def run_sim_participant(
    scenario: str,
    seed: int,
    rig: str,
    endpoints: bus.Endpoints,
    device: str = "sim",
    rate: float = 90.0,
    duration: float | None = None,
    say=None,
    stop_tracker_after: float | None = None,
) -> dict:
    """``experiment sim-participant``: a simulated person on the bus at 90 Hz in real time.

    The person reacts to the vehicle state they receive; each new trial of the loop
    gets a fresh person (seed, seed + 1, ...). With ``scenario="follow"`` they behave
    as the scenario each ``trial_started`` event names — the instruction a person
    would be read — so one process serves a whole session. Between trials they stand
    at the start mark. ``stop_tracker_after`` silences the tracker that many seconds
    into a trial (a test of the watchdog)."""
    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    keys, g = bus.Keys(rig), Geometry()
    counts = {"tracker": 0, "joystick": 0, "trials": 0}
    dt, clock = 1.0 / rate, MonotonicClock()
    with bus.session(endpoints, say=say) as s:
        tracker = s.declare_publisher(keys.tracker(device), express=True)
        joystick = s.declare_publisher(keys.joystick(device), express=True)
        vehicle = s.declare_subscriber(keys.vehicle, bus.fifo(256))
        events = s.declare_subscriber(keys.trial_events, bus.fifo(64)) if scenario == "follow" else None
        current = None if scenario == "follow" else scenario
        person = pstate = None
        last_tick, k, n, t_trial, veh = -1, 0, 0, 0.0, (g.veh_start, g.v_start, 0.0)
        base = time.time_ns() // 1000  # sequence numbers keep increasing across restarts of this node
        t0 = clock.now()
        try:
            while duration is None or clock.now() - t0 < duration:
                clock.sleep_until(t0 + k * dt)
                k += 1
                while events is not None and (sample := events.try_recv()) is not None:
                    try:
                        e = decode_json(sample.payload.to_bytes())
                    except WireError:
                        continue
                    if e.get("event") == "trial_started" and e.get("scenario") in BEHAVIOURS:
                        current, person = e["scenario"], None  # a new trial: a new person
                latest = None
                while (sample := vehicle.try_recv()) is not None:
                    try:
                        latest = decode_vehicle(sample.payload.to_bytes())
                    except WireError:
                        continue
                if latest is not None:
                    if latest.state in ("running", "minimal_risk") and current is not None:
                        if person is None or latest.tick < last_tick:  # a new trial: a new person
                            person = make_person(current, seed + counts["trials"], g)
                            pstate, n = initial_state(person), 0
                            counts["trials"] += 1
                        last_tick, t_trial = latest.tick, latest.t
                        veh = (latest.x_veh, latest.v_veh, latest.a_veh)
                    else:
                        person, last_tick = None, -1
                if person is not None:
                    pstate, ts, js = person_step(person, pstate, n, t_trial, dt, *veh)
                    n += 1
                    room, value = (ts.x, ts.y), js.value
                else:
                    room, value = (0.0, g.ped_start), 0.0
                now = clock.now()
                silenced = stop_tracker_after is not None and person is not None and t_trial >= stop_tracker_after
                if not silenced:
                    tracker.put(
                        encode_tracker(TrackerMessage(base + k, now, room[0], room[1], 1.0, 1.0, 0.0, 0.0, 0.0))
                    )
                    counts["tracker"] += 1
                joystick.put(encode_joystick(JoystickMessage(base + k, now, value)))
                counts["joystick"] += 1
        except KeyboardInterrupt:
            pass
    return counts
