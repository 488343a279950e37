"""A simulated participant as a node on the bus: tracker and joystick at 90 Hz in real
time, reacting to the vehicle it receives, as a person with devices would — and, when the
session shows a questionnaire on the participant's page, answering it through the very
keys the page uses (docs/WIRE.md, "Session")."""

from __future__ import annotations

import dataclasses
import math
import queue
import sys
import threading
import time
from types import SimpleNamespace

from ..core.answers import questionnaire_answer
from ..core.params import ConfigError, build
from ..core.people import Person, PersonState, initial_state, make_person, person_step
from ..core.scene import Calibration, Geometry
from ..core.script import SCENARIO_NAME, SCRIPTS, Script
from ..core.traffic import RoadUser, road_users_of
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
from .clock import Runner
from .runtime import realtime_priority, realtime_process


class SimParticipant:
    """The person between deadlines: who they are in this trial, and what they saw last."""

    def __init__(
        self,
        scenario: str | None,
        seed: int,
        g: Geometry,
        dt: float,
        kerb: str = "near",
        offset: float = 0.0,
        companion: int = 0,
    ):
        self.scenario, self.seed, self.g, self.dt = scenario, seed, g, dt
        self.kerb, self.offset = kerb, offset  # a companion of a group trial: their kerb and place along it
        self.companion = companion  # following the session: its companion number (1-3), whose script it plays
        self.first_y = g.ped_start  # [m] the first pedestrian's y_ped, as the vehicle message says
        self.calibration = Calibration()
        self.script: Script | None = None  # the session's for the current trial (its state's script)
        self.block = 0  # the block the session says it is in
        self.checking_since: float | None = None  # the session checks the trigger's range
        self.experienced: list[dict] = []  # trials as the person saw them: color, block, T_end
        self._seen: dict | None = None
        self.person: Person | None = None
        self.state: PersonState | None = None
        self.trials = self.n = 0  # trials met so far; steps of the current person
        self.last_tick, self.t_trial = -1, 0.0
        self.veh = (g.veh_start, g.v_start, 0.0)
        self.traffic: tuple[RoadUser, ...] = ()

    def heard(self, state: dict, now: float) -> None:
        """The session's state: the protocol's street and calibration, the block, and whether
        the experimenter asks to press the trigger fully and release it."""
        scene = state.get("scene") or {}
        try:
            self.g = build(Geometry, scene.get("geometry"), "scene.geometry")
            self.calibration = build(Calibration, scene.get("calibration"), "scene.calibration")
            self.traffic = road_users_of(scene.get("traffic"), "scene.traffic", self.g)  # the cars they watch
            self.script = None if state.get("script") is None else build(Script, state["script"], "script")
            if self.companion:  # the session's companion of this number, if the trial has one
                mine = (state.get("companions") or [])[self.companion - 1 :][:1]
                self.script = build(Script, mine[0]["script"], "script") if mine else None
                if mine:
                    self.kerb, self.offset = str(mine[0]["kerb"]), float(mine[0]["offset"])
        except (ConfigError, ValueError, KeyError, TypeError):
            pass
        self.block = int((state.get("trial") or {}).get("block") or self.block)
        if state.get("phase") == "joystick_check":
            self.checking_since = now if self.checking_since is None else self.checking_since
        else:
            self.checking_since = None

    def listen(self, session, questions, events, answerer: Answerer | None, now: float) -> None:
        """What the session and the loop said since the last sample: the session's state, the
        page's questionnaire (for ``answerer``), and a new trial's scenario (``events``: following)."""
        for m in _drain(session):
            self.heard(m, now)
        if answerer is not None:
            for m in _drain(questions):
                answerer.offer(m, now)
            answerer.tick(now)
        for e in _drain(events) if events is not None else ():
            if e.get("event") == "trial_started" and SCENARIO_NAME.match(str(e.get("scenario", ""))):
                self.instructed(e["scenario"])

    def instructed(self, scenario: str) -> None:
        """A trial_started event named the scenario: a new trial, a new person."""
        self.scenario, self.person = scenario, None

    def saw(self, m: VehicleMessage) -> None:
        if m.state in ("running", "minimal_risk") and self.scenario is not None:
            if self.person is None or m.tick < self.last_tick:  # a new trial: a new person
                script = self.script or (None if self.companion else SCRIPTS.get(self.scenario))
                if script is None:  # a scenario of a protocol this node has no script for: stays at the start
                    return
                person = make_person(self.scenario, self.seed + self.trials, self.g, self.calibration, script=script)
                traits = dataclasses.replace(person.traits, lateral=person.traits.lateral + self.offset)
                mirrored = self.kerb == "opposite"
                self.person = dataclasses.replace(person, traffic=self.traffic, traits=traits, mirrored=mirrored)
                self.state, self.n = initial_state(self.person), 0
                self.trials += 1
            self.last_tick, self.t_trial, self.veh = m.tick, m.t, (m.x_veh, m.v_veh, m.a_veh)
            self.first_y = m.y_ped  # the first pedestrian, whom a companion of intent follow follows
            self._seen = {"status": "complete", "block": self.block, "color": m.color, "T_end": m.t_end}
        else:
            self.person, self.last_tick = None, -1
            if self._seen is not None:  # the trial is over: remembered for the questionnaires
                te = self._seen["T_end"]
                self.experienced.append({**self._seen, "T_end": te if math.isfinite(te) else None})
                self._seen = None

    def step(self, steps: int, now: float = 0.0) -> tuple[tuple[float, float], float]:
        """Walk ``steps`` sample periods (more than one after skipped deadlines, so the
        person moves in wall time); the room position and intention to publish."""
        if self.person is None:
            check = self.checking_since
            pressed = check is not None and 0.2 <= now - check < 1.0  # press fully, then release, as asked
            y = -self.g.ped_start if self.kerb == "opposite" else self.g.ped_start
            return self.calibration.to_room(self.offset, y), 1.0 if pressed else 0.0
        assert self.state is not None  # drawn with the person (saw)
        # a companion sees the first pedestrian step onto the road (the vehicle message's y_ped)
        on_road = self.companion and self.first_y <= self.g.kerb
        leader = PersonState("crossing", self.first_y, 0.0, False, 0.0, math.inf, False) if on_road else None
        for _ in range(steps if self.n else 1):
            self.state, ts, js = person_step(self.person, self.state, self.n, self.t_trial, self.dt, *self.veh, leader)
            self.n += 1
        return (ts.x, ts.y), js.value


class Answerer:
    """Answers the page's questionnaire items like a person would: after a moment's thought,
    from the trials they experienced (colors whose trials ended sooner rate higher). Requests
    go out on a thread of their own, so the 90 Hz streams never wait for a reply."""

    def __init__(self, s, keys: bus.Keys, seed: int, delay: float, say):
        self.s, self.keys, self.seed, self.delay, self.say = s, keys, seed, delay, say
        self.experienced: list[dict] = []  # the person's trials (SimParticipant.experienced)
        self.answered = 0
        self._due: tuple[float, dict] | None = None
        self._done: set[tuple] = set()
        self._out: queue.Queue = queue.Queue()
        threading.Thread(target=self._send, name="answers", daemon=True).start()

    def offer(self, q: dict, now: float) -> None:
        item = q.get("item")
        if not isinstance(item, dict):
            self._due = None
            return
        key = (q.get("questionnaire"), q.get("block"), item.get("key"))
        if key in self._done or (self._due is not None and self._due[1]["key"] == key):
            return
        self._due = (now + self.delay, {"key": key, "q": q})

    def tick(self, now: float) -> None:
        if self._due is None or now < self._due[0]:
            return
        job = self._due[1]
        self._due = None
        self._done.add(job["key"])
        self._out.put(job["q"])

    def _send(self) -> None:
        while True:
            q = self._out.get()
            it = q["item"]
            item = SimpleNamespace(
                id=it["id"],
                type=it["type"],
                min=it.get("min", 0),
                max=it.get("max", 15),
                options=tuple(it.get("options", ())),
            )
            value = questionnaire_answer(item, it.get("color", ""), int(q.get("block", 0)), self.experienced, self.seed)
            msg = {
                "nonce": q.get("nonce"),
                "questionnaire": q["questionnaire"],
                "block": q["block"],
                "item": it["id"],
                "color": it.get("color", ""),
            }
            try:
                reply = bus.request(
                    self.s, self.keys.session_answer, {**msg, "value": value}, timeout=5.0, who="the session"
                )
            except (ConnectionError, WireError) as e:
                self.say(f"sim-participant: answer not delivered ({e}); asking again")
                self._done.discard((q["questionnaire"], q["block"], it["key"]))
                continue
            if reply.get("ok"):
                self.answered += 1
            else:
                self.say(f"sim-participant: answer refused: {reply.get('error')}")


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
    answer_delay: float = 1.0,
    kerb: str = "near",
    offset: float = 0.0,
    companion: int = 0,
) -> dict:
    """``experiment sim-participant``: a simulated person on the bus at 90 Hz in real time.

    The person reacts to the vehicle state they receive; each new trial of the loop
    gets a fresh person (seed, seed + 1, ...). With ``scenario="follow"`` they behave
    as the scenario each ``trial_started`` event names — the instruction a person
    would be read — so one process serves a whole session. Between trials they stand
    at the start mark; they press and release the trigger fully when the session checks
    its range, and answer the questionnaires the session shows on the participant's page.
    ``stop_tracker_after`` silences the tracker that many seconds into a trial (a test of
    the watchdog). ``kerb`` and ``offset``: a companion in a trial of several pedestrians, from
    that kerb, ``offset`` m along it from the first one's place; following the session,
    ``companion`` K plays the trial's K-th companion (kerb, place and script as the session's
    state gives them). Samples go out on absolute deadlines (a
    missed one is skipped, not burst); with ``realtime`` the process runs with
    SCHED_FIFO when allowed, as the loop node does."""
    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    keys = bus.Keys(rig)
    counts = {"tracker": 0, "joystick": 0, "trials": 0, "missed_deadlines": 0, "answers": 0}
    scheduling = realtime_process() if realtime else "normal"  # before Zenoh's threads start
    with bus.session(endpoints, say=say) as s:
        tracker = s.declare_publisher(keys.tracker(device), express=True, priority=bus.Priority.REAL_TIME)
        joystick = s.declare_publisher(keys.joystick(device), express=True, priority=bus.Priority.REAL_TIME)
        vehicle = s.declare_subscriber(keys.vehicle, bus.fifo(256))
        events = s.declare_subscriber(keys.trial_events, bus.fifo(64)) if scenario == "follow" else None
        session = s.declare_subscriber(keys.session_state, bus.fifo(64))
        questions = s.declare_subscriber(keys.session_questionnaire, bus.fifo(64))
        me = SimParticipant(
            None if scenario == "follow" else scenario, seed, Geometry(), 1.0 / rate, kerb, offset, companion
        )
        answerer = Answerer(s, keys, seed, answer_delay, say)
        answerer.experienced = me.experienced
        runner = Runner(rate, keep=1)
        scheduling = f"{realtime_priority()}, helpers {scheduling}" if realtime else scheduling
        say(f"sim-participant: {scenario}, seed {seed}, {rate:g} Hz (scheduling: {scheduling})")
        base = time.time_ns() // 1000  # sequence numbers keep increasing across restarts of this node
        t0, last = runner.clock.now(), [-1]

        def tick(k: int, now: float) -> None:
            if duration is not None and now - t0 >= duration:
                runner.stop.set()
                return
            me.listen(session, questions, events, None if companion else answerer, now)  # a companion is not asked
            if (latest := _latest_vehicle(vehicle)) is not None:
                me.saw(latest)
            room, value = me.step(k - last[0], now)
            last[0] = k
            if stop_tracker_after is None or me.person is None or me.t_trial < stop_tracker_after:
                tracker.put(encode_tracker(TrackerMessage(base + k, now, room[0], room[1], 1.0, 1.0, 0.0, 0.0, 0.0)))
                counts["tracker"] += 1
            joystick.put(encode_joystick(JoystickMessage(base + k, now, value)))
            counts["joystick"] += 1

        ready = bus.announce(s, keys, f"sim-{device}")  # its streams start with the runner, at once
        try:
            runner.run(tick)
        except KeyboardInterrupt:
            pass
        finally:
            ready.undeclare()
        counts.update(trials=me.trials, missed_deadlines=runner.timing.missed, answers=answerer.answered)
    return counts


def _latest_vehicle(sub) -> VehicleMessage | None:
    """The newest vehicle state received since the last tick (older ones are past)."""
    latest = None
    while (sample := sub.try_recv()) is not None:
        try:
            latest = decode_vehicle(sample.payload.to_bytes())
        except WireError:
            continue
    return latest


def _drain(sub) -> list[dict]:
    out = []
    while (sample := sub.try_recv()) is not None:
        try:
            out.append(decode_json(sample.payload.to_bytes()))
        except WireError:
            continue
    return out
