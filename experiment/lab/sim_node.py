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
    VehicleMessage,
    WireError,
    decode_json,
    decode_vehicle,
    encode_joystick,
    encode_tracker,
)
from .runtime import Runner, realtime_priority, realtime_process


class SimParticipant:
    """The person between deadlines: who they are in this trial, and what they saw last."""

    def __init__(self, scenario: str | None, seed: int, g: Geometry, dt: float):
        self.scenario, self.seed, self.g, self.dt = scenario, seed, g, dt
        self.person = self.state = None
        self.trials = self.n = 0  # trials met so far; steps of the current person
        self.last_tick, self.t_trial = -1, 0.0
        self.veh = (g.veh_start, g.v_start, 0.0)

    def instructed(self, scenario: str) -> None:
        """A trial_started event named the scenario: a new trial, a new person."""
        self.scenario, self.person = scenario, None

    def saw(self, m: VehicleMessage) -> None:
        if m.state in ("running", "minimal_risk") and self.scenario is not None:
            if self.person is None or m.tick < self.last_tick:  # a new trial: a new person
                self.person = make_person(self.scenario, self.seed + self.trials, self.g)
                self.state, self.n = initial_state(self.person), 0
                self.trials += 1
            self.last_tick, self.t_trial, self.veh = m.tick, m.t, (m.x_veh, m.v_veh, m.a_veh)
        else:
            self.person, self.last_tick = None, -1

    def step(self, steps: int) -> tuple[tuple[float, float], float]:
        """Walk ``steps`` sample periods (more than one after skipped deadlines, so the
        person moves in wall time); the room position and intention to publish."""
        if self.person is None:
            return (0.0, self.g.ped_start), 0.0
        for _ in range(steps if self.n else 1):
            self.state, ts, js = person_step(self.person, self.state, self.n, self.t_trial, self.dt, *self.veh)
            self.n += 1
        return (ts.x, ts.y), js.value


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
    realtime: bool = False,
) -> dict:
    """``experiment sim-participant``: a simulated person on the bus at 90 Hz in real time.

    The person reacts to the vehicle state they receive; each new trial of the loop
    gets a fresh person (seed, seed + 1, ...). With ``scenario="follow"`` they behave
    as the scenario each ``trial_started`` event names — the instruction a person
    would be read — so one process serves a whole session. Between trials they stand
    at the start mark. ``stop_tracker_after`` silences the tracker that many seconds
    into a trial (a test of the watchdog). Samples go out on absolute deadlines (a
    missed one is skipped, not burst); with ``realtime`` the process runs with
    SCHED_FIFO when allowed, as the loop node does."""
    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    keys = bus.Keys(rig)
    counts = {"tracker": 0, "joystick": 0, "trials": 0, "missed_deadlines": 0}
    scheduling = realtime_process() if realtime else "normal"  # before Zenoh's threads start
    with bus.session(endpoints, say=say) as s:
        tracker = s.declare_publisher(keys.tracker(device), express=True, priority=bus.Priority.REAL_TIME)
        joystick = s.declare_publisher(keys.joystick(device), express=True, priority=bus.Priority.REAL_TIME)
        vehicle = s.declare_subscriber(keys.vehicle, bus.fifo(256))
        events = s.declare_subscriber(keys.trial_events, bus.fifo(64)) if scenario == "follow" else None
        me = SimParticipant(None if scenario == "follow" else scenario, seed, Geometry(), 1.0 / rate)
        runner = Runner(rate, keep=1)
        scheduling = realtime_priority() if realtime else scheduling
        say(f"sim-participant: {scenario}, seed {seed}, {rate:g} Hz ({scheduling} scheduling)")
        base = time.time_ns() // 1000  # sequence numbers keep increasing across restarts of this node
        t0, last = runner.clock.now(), [-1]

        def tick(k: int, now: float) -> None:
            if duration is not None and now - t0 >= duration:
                runner.stop.set()
                return
            while events is not None and (sample := events.try_recv()) is not None:
                try:
                    e = decode_json(sample.payload.to_bytes())
                except WireError:
                    continue
                if e.get("event") == "trial_started" and e.get("scenario") in BEHAVIOURS:
                    me.instructed(e["scenario"])
            latest = None
            while (sample := vehicle.try_recv()) is not None:
                try:
                    latest = decode_vehicle(sample.payload.to_bytes())
                except WireError:
                    continue
            if latest is not None:
                me.saw(latest)
            room, value = me.step(k - last[0])
            last[0] = k
            if stop_tracker_after is None or me.person is None or me.t_trial < stop_tracker_after:
                tracker.put(encode_tracker(TrackerMessage(base + k, now, room[0], room[1], 1.0, 1.0, 0.0, 0.0, 0.0)))
                counts["tracker"] += 1
            joystick.put(encode_joystick(JoystickMessage(base + k, now, value)))
            counts["joystick"] += 1

        try:
            runner.run(tick)
        except KeyboardInterrupt:
            pass
        counts.update(trials=me.trials, missed_deadlines=runner.timing.missed)
    return counts
