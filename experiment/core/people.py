"""Simulated participants (SPEC §10): seeded, pure behaviour models that produce the
tracker and joystick samples a person would, for tests, demos, tuning and dry runs.

A person perceives the vehicle (position, speed), decides with the gap-acceptance
model of eq. (1)–(2) and their own traits, and walks with a bounded acceleration;
the tracker adds a few millimetres of noise; a held trigger jitters (std 0.01–0.04,
within ±0.1) and drifts slowly (by up to 0.06 over 3–8 s). All randomness is drawn up front
from the seed, so ``person_step`` is a pure function of its arguments.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from .cohort import TRAITS, UNIFORM, Cohort, own_stream
from .loop import Inputs, TickRecord, Trial, World, initial_world, step
from .outcome import TrialResult, trial_result
from .pedestrian import ttc_mpc
from .samples import JoystickSample, TrackerSample
from .scene import Calibration, Geometry
from .script import SCRIPTS, Script
from .traffic import RoadUser, in_crosswalk

MAX_SAMPLES = 90 * 200  # noise drawn up front: 200 s at 90 Hz
TRIGGER_NOISE_MAX = 0.1  # the trigger's jitter stays within ±0.1 of the held value


@dataclass(frozen=True)
class Traits:
    """One simulated person."""

    walk_speed: float  # [m/s]
    gap: float  # [s] accepted TTC_MPC (the c of eq. 1 at which they go)
    wait_y: float  # [m] y_ped where they wait at the kerb
    start_distance: float  # [m] vehicle distance at which they walk to the kerb
    reaction: float  # [s] from a decision to the first step
    delay: float  # when a change of mind comes: [s] at the kerb, [m] vehicle distance or [s] TTC (Script)
    step_back: float  # [m] how far a change of mind to 'after' steps back
    yield_speed: float  # [m/s] a car this slow that visibly brakes to a stop is yielding
    press: float  # joystick value while pressing
    noise: float  # [m] tracker noise (std)
    lateral: float  # [m] where along the crosswalk they walk
    # an analogue trigger held down jitters and drifts (the finger's pressure); drawn per trial
    trigger_noise: float = 0.003  # std of the trigger's jitter (clipped to ±TRIGGER_NOISE_MAX)
    trigger_drift: float = 0.0  # amplitude of a slow drift of the held value
    drift_period: float = 5.0  # [s]
    drift_phase: float = 0.0  # [rad]


def draw_traits(rng: np.random.Generator, g: Geometry, cohort: Cohort = UNIFORM) -> Traits:
    """One person's traits, as ``cohort`` spreads them between people."""
    return Traits(**cohort.draw(rng, g.kerb))


# Traits that make up who a person is; the others (where and when they start, how long they
# wait) belong to the situation of one trial. Within a person these vary only a little
# from trial to trial (the cohort's ``within``: SD per trait); between people, as the cohort says.
WITHIN_PERSON_SD = UNIFORM.within


def draw_participant(seed: int | list[int], g: Geometry | None = None, cohort: Cohort = UNIFORM) -> Traits:
    """The traits of one simulated participant of ``cohort`` (``seed``: [study seed, index]),
    who keeps them (up to its ``within`` SDs) through every trial of a session; with the
    cohort's demographics, their walking speed and gap as their age and sex move them."""
    tr = draw_traits(np.random.default_rng(seed), g or Geometry(), cohort)
    who = draw_demographics(seed, cohort)
    if who is None or cohort.demographics is None:
        return tr
    moved = {t: getattr(tr, t) + d for t, d in cohort.demographics.shift(who).items()}
    return replace(tr, **{t: min(max(v, TRAITS[t][0]), TRAITS[t][1]) for t, v in moved.items()})


DEMOGRAPHICS_STREAM = 25  # age's own random stream beside the participant's (as the rater's)


def draw_demographics(seed: int | list[int], cohort: Cohort = UNIFORM) -> dict[str, Any] | None:
    """Age and sex of participant ``seed`` ([study seed, index]: the index keeps the cohort's
    quota of women) of ``cohort``; None for a cohort without demographics."""
    if cohort.demographics is None:
        return None
    index = seed[-1] if isinstance(seed, list) else 0
    return cohort.demographics.draw(np.random.default_rng(own_stream(seed, DEMOGRAPHICS_STREAM)), index)


@dataclass(frozen=True)
class Person:
    """A simulated participant in one trial: their script, traits and pre-drawn noise."""

    behaviour: str  # the scenario's name
    script: Script
    traits: Traits
    noise_x: np.ndarray
    noise_y: np.ndarray
    noise_joy: np.ndarray
    geometry: Geometry
    calibration: Calibration
    traffic: tuple[RoadUser, ...] = ()  # the other road users they see (closed_loop_ticks: the trial's)
    mirrored: bool = False  # a companion from the opposite kerb: walks the same model, mirrored in the room


def make_person(
    behaviour: str,
    seed: int,
    geometry: Geometry | None = None,
    calibration: Calibration | None = None,
    participant: Traits | None = None,
    script: Script | None = None,
    cohort: Cohort = UNIFORM,
) -> Person:
    """The simulated person ``seed`` in scenario ``behaviour``, following ``script`` (by
    default the scenario's of ``script.SCRIPTS``); with ``participant``, that participant in
    one trial (``seed`` draws the situation; what the script draws is the scenario's)."""
    if script is None:
        if behaviour not in SCRIPTS:
            raise ValueError(f"unknown behaviour '{behaviour}'; allowed: {', '.join(SCRIPTS)}")
        script = SCRIPTS[behaviour]
    g = geometry or Geometry()
    rng = np.random.default_rng(seed)
    tr = draw_traits(rng, g, cohort)
    drawn = {trait: float(rng.uniform(lo, hi)) for trait, (lo, hi) in script.ranges()}
    tr = replace(tr, **drawn)
    noise = (
        rng.normal(0, tr.noise, MAX_SAMPLES),
        rng.normal(0, tr.noise, MAX_SAMPLES),
        rng.normal(0, 1.0, MAX_SAMPLES),  # scaled by the trigger's noise, drawn below
    )
    if participant is not None:  # drawn last, so that a person without a participant stays as before
        own = {f: getattr(participant, f) + float(rng.normal(0, sd)) for f, sd in cohort.within.items()}
        if "press" in own:
            own["press"] = min(max(own["press"], 0.8), 1.0)
        if "reaction" in own:
            own["reaction"] = max(own["reaction"], 0.1)
        tr = replace(tr, **{f: v for f, v in own.items() if f not in drawn})  # the scenario's script wins
    # drawn last, so that everything drawn before stays as it was
    trigger = {
        "trigger_noise": float(rng.uniform(0.01, 0.04)),
        "trigger_drift": float(rng.uniform(0.0, 0.06)),
        "drift_period": float(rng.uniform(3.0, 8.0)),
        "drift_phase": float(rng.uniform(0.0, 2 * math.pi)),
    }
    tr = replace(tr, **trigger)
    jitter = np.clip(noise[2] * tr.trigger_noise, -TRIGGER_NOISE_MAX, TRIGGER_NOISE_MAX)
    return Person(behaviour, script, tr, noise[0], noise[1], jitter, g, calibration or Calibration())


@dataclass(frozen=True)
class PersonState:
    phase: str  # wait_start, to_kerb, at_kerb, step_back, crossing, done
    y: float  # [m] true y_ped
    speed: float  # [m/s] towards the lane (negative: stepping back)
    pressing: bool
    since: float  # [s] when the phase began
    go_at: float  # [s] when a decision taken will be acted on (inf: none)
    changed_mind: bool


def initial_state(p: Person) -> PersonState:
    return PersonState("wait_start", p.geometry.ped_start, 0.0, False, 0.0, math.inf, False)


ACCEL = 1.5  # [m/s²] how fast a person changes walking speed


def _walk(s: PersonState, target_speed: float, dt: float) -> PersonState:
    dv = max(min(target_speed - s.speed, ACCEL * dt), -ACCEL * dt)
    speed = s.speed + dv
    return replace(s, speed=speed, y=s.y - speed * dt)


def _gap_accepted(p: Person, y: float, x_veh: float, v_veh: float, a_veh: float, margin: float = 1.0) -> bool:
    """Go if the gap of eq. (2), with the person's own speed, is large enough, or if the
    car is visibly braking to a stop before the crosswalk (people read deceleration)."""
    g = p.geometry
    if x_veh < g.vehicle_clear:
        return True
    if x_veh < g.crosswalk_edge:  # the car is on the crosswalk: never step in front of or into it
        return False
    if v_veh < 0.3:
        return True
    braking_to_yield = a_veh < -0.5 and v_veh <= p.traits.yield_speed / margin
    if braking_to_yield and x_veh - v_veh * v_veh / (-2 * a_veh) >= g.crosswalk_edge + 1.0:
        return True  # it will stop well before the crosswalk
    return ttc_mpc(x_veh, v_veh, y, p.traits.walk_speed) >= margin * p.traits.gap


def person_step(
    p: Person,
    s: PersonState,
    k: int,
    t: float,
    dt: float,
    x_veh: float,
    v_veh: float,
    a_veh: float,
    leader: PersonState | None = None,
) -> tuple[PersonState, TrackerSample, JoystickSample]:
    """Advance the person by one sample period; ``k`` indexes the pre-drawn noise; ``leader``:
    the first pedestrian of a group, whom a follower's script follows."""
    g, tr = p.geometry, p.traits
    passed = x_veh < g.vehicle_clear
    if s.phase == "wait_start":
        if x_veh <= tr.start_distance:
            s = replace(s, phase="to_kerb", since=t)
    elif s.phase == "to_kerb":
        stop_in = s.y - tr.wait_y
        brake_speed = math.sqrt(max(2 * ACCEL * stop_in, 0.0))
        s = _walk(s, min(tr.walk_speed * 0.8, brake_speed), dt)
        if s.y <= tr.wait_y + 0.01 or (s.speed <= 0.02 and stop_in < 0.05):
            s = replace(
                s,
                phase="at_kerb",
                since=t,
                speed=0.0,
                pressing=p.script.presses(p.script.intent),
            )
    elif s.phase == "at_kerb":
        s = _walk(s, 0.0, dt)
        s = _at_kerb(p, s, t, x_veh, v_veh, a_veh, passed, leader)
    elif s.phase == "step_back":
        target = tr.wait_y + tr.step_back
        s = _walk(s, -0.5 if s.y < target else 0.0, dt)
        if s.y >= target and abs(s.speed) < 0.05:
            s = replace(s, phase="at_kerb", since=t, speed=0.0)
    elif s.phase == "crossing":
        s = _walk(s, tr.walk_speed, dt)
        if s.y < -g.kerb:
            s = replace(s, pressing=False)
        if s.y <= g.far_kerb - g.near_zone_width:  # across every lane
            s = replace(s, phase="done", since=t)
    elif s.phase == "done":
        s = _walk(s, 0.0, dt)
    i = k % MAX_SAMPLES
    sx, sy = tr.lateral + float(p.noise_x[i]), s.y + float(p.noise_y[i])
    sy = -sy if p.mirrored else sy
    rx, ry = p.calibration.to_room(sx, sy)
    joy = min(max(_held(tr, t) + float(p.noise_joy[i]), 0.0), 1.0) if s.pressing else 0.0
    return s, TrackerSample(t, rx, ry), JoystickSample(t, joy)


def _held(tr: Traits, t: float) -> float:
    """The trigger value a pressing person holds at ``t``: their press, drifting slowly (a
    relaxed finger drifts down only, as a trigger pressed home cannot go further)."""
    return tr.press - tr.trigger_drift * 0.5 * (1.0 - math.cos(2 * math.pi * t / tr.drift_period + tr.drift_phase))


def _at_kerb(
    p: Person,
    s: PersonState,
    t: float,
    x_veh: float,
    v_veh: float,
    a_veh: float,
    passed: bool,
    leader: PersonState | None = None,
) -> PersonState:
    tr, sc = p.traits, p.script
    if s.go_at <= t:  # a last look before stepping onto the road
        if (passed or _gap_accepted(p, s.y, x_veh, v_veh, a_veh, 0.7)) and _lanes_clear(p, s.y, t):
            return replace(s, phase="crossing", since=t, go_at=math.inf)
        return replace(s, go_at=math.inf)
    if s.go_at < math.inf:
        return s
    intent = sc.change_to if s.changed_mind else sc.intent
    if intent == "stay":
        return s
    if intent == "follow":  # goes when the one they follow steps onto the road
        return replace(s, go_at=t + tr.reaction) if leader is not None and leader.phase == "crossing" else s
    pending = sc.change_to != "none" and not s.changed_mind  # a person who will change their mind waits for it
    if pending and _change_due(sc.change_when, tr.delay, t - s.since, x_veh, v_veh):
        s = replace(s, changed_mind=True, pressing=sc.presses(sc.change_to))
        return replace(s, phase="step_back", since=t) if sc.change_to == "after" else s
    if passed or (intent == "before" and not pending and _gap_accepted(p, s.y, x_veh, v_veh, a_veh)):
        return replace(s, go_at=t + tr.reaction)
    return s


def _lanes_clear(p: Person, y: float, t: float, margin: float = 1.0, step: float = 0.1) -> bool:
    """Whether every other road user leaves the person room to cross its lane, walking from
    ``y`` now: none of them in the crosswalk from ``margin`` s before the person reaches its
    lane until ``margin`` s after they leave it (people watch every car they must cross)."""
    g, speed = p.geometry, max(p.traits.walk_speed, 0.1)
    for u in p.traffic:
        centre = u.lane_y(g)
        enter, leave = (y - (centre + 0.5 * g.lane_width)) / speed, (y - (centre - 0.5 * g.lane_width)) / speed
        tau = t + max(enter, 0.0) - margin
        while tau <= t + leave + margin:
            if in_crosswalk(u, u.at(tau)[0], g):
                return False
            tau += step
    return True


def _change_due(when: str, at: float, waited: float, x_veh: float, v_veh: float) -> bool:
    """Whether a change of mind due ``at`` (s at the kerb, m of distance, s of TTC) has come."""
    if when == "time":
        return waited >= at
    if when == "distance":
        return x_veh <= at
    return x_veh <= 0.0 or (v_veh > 0.1 and x_veh / v_veh <= at)


class LoopTick(NamedTuple):
    """One tick of a closed loop: the world the step started from, the world after it, its record,
    and the inputs it stepped."""

    before: World
    world: World
    record: TickRecord
    inputs: Inputs | None = None


Sense = Callable[[float, TrackerSample, JoystickSample], Inputs]  # (t, what the devices gave) -> the loop's inputs
Step = Callable[[World, Inputs, Trial], tuple[World, float, TickRecord]]  # the loop's step, or one that wraps it


def closed_loop_ticks(
    trial: Trial,
    person: Person,
    sense: Sense | None = None,
    advance: Step = step,
    companions: tuple[Person, ...] = (),
) -> Iterator[LoopTick]:
    """One trial in closed loop with a simulated person, tick by tick, until it ends: every
    closed loop of the project (the session's simulated trials, the demo, the tuning, the
    solvers' warm-up, the golden recordings, the benchmark) is this one.

    The person sees the vehicle as it was at the start of each tick, as they would
    see the last published vehicle state over the bus. ``sense`` turns the person's samples
    into the loop's inputs (by default both, never stale): a recording silences a device so.
    ``advance`` is called for each tick instead of :func:`~experiment.core.loop.step`, with its
    arguments, and must return what it returns: ``bench loop`` times the step so.
    ``companions``: the further pedestrians of a group (the trial's companions, in order), each
    seeing the vehicle as the first one does; a follower follows the first one."""
    world, s, dt = initial_world(trial), initial_state(person), 1.0 / trial.rate
    person = replace(person, traffic=trial.traffic) if trial.traffic != person.traffic else person
    if len(companions) != len(trial.companions):
        raise ValueError(f"{len(companions)} simulated companions for a trial of {len(trial.companions)}")
    states = [initial_state(c) for c in companions]
    while not world.end:
        t = world.tick * dt
        veh = world.vehicle
        s, tracker, joystick = person_step(person, s, world.tick, t, dt, veh.x, veh.v, veh.a)
        inputs = Inputs(tracker, joystick) if sense is None else sense(t, tracker, joystick)
        if companions:
            samples = []
            for i, c in enumerate(companions):
                states[i], tracked, pressed = person_step(c, states[i], world.tick, t, dt, veh.x, veh.v, veh.a, s)
                samples.append((tracked, pressed))
            inputs = inputs._replace(others=tuple(samples))
        after, _, record = advance(world, inputs, trial)
        yield LoopTick(world, after, record, inputs)
        world = after


def run_trial(trial: Trial, person: Person) -> list[TickRecord]:
    """One trial in closed loop with a simulated person, as fast as the machine allows."""
    return closed_loop(trial, person)[0]


def closed_loop(trial: Trial, person: Person) -> tuple[list[TickRecord], World]:
    """One trial in closed loop: its tick records and the loop's final world (why it ended, flags)."""
    records, last = [], None
    for last in closed_loop_ticks(trial, person):
        records.append(last.record)
    assert last is not None  # a trial has at least one tick
    return records, last.world


def simulate(trial: Trial, person: Person) -> tuple[list[TickRecord], TrialResult]:
    """One trial in closed loop with a simulated person: its tick records and its outcome."""
    records, world = closed_loop(trial, person)
    assert world.end  # the closed loop runs until the trial ends
    return records, trial_result(world.end, world.flags, records, trial.geometry)
