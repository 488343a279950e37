"""The 90 Hz decision loop as a pure step: (world, latest inputs) → (world, command, record).

No clock, no bus, no files: the runtime feeds it the latest valid samples and
its own tick count, and replay feeds it the recorded ones, so both produce the
same records bit for bit.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal, NamedTuple

from .algorithms import NAMES, Algorithm, make, parameters
from .algorithms.base import Decision, Observation
from .ehmi import Ehmi, ehmi_state
from .group import (
    Companion,
    all_passed,
    check_companions,
    estimate_of,
    followed,
    held_intention,
    observations,
    pedestrians_of,
    road_path,
)
from .guards import CONFLICT_STATUS, YIELDS, Conflict, Stale, conflict_rule, held_yield, minimal_risk_braking
from .metrics import ttc as ttc_metric
from .outcome import Flag, StepEnd
from .params import ConfigError, build, checked, param
from .pedestrian import EstimatorParams, PedestrianEstimate
from .samples import JoystickSample, TrackerSample
from .scene import (
    COLORS,
    CROSSING,
    Calibration,
    Geometry,
    pedestrian_passed,
    scene_json,
    vehicle_passed,
    zone,
)
from .script import SCENARIO_NAME
from .traffic import RoadUser, across, in_conflict, road_users_of
from .vehicle import VehicleParams, VehicleState, step_vehicle

# looked up, not formatted, every tick: the same strings, typed
WATCHDOG_FLAG: dict[Stale, Flag] = {
    "tracker": "watchdog:tracker", "joystick": "watchdog:joystick", "tracker+joystick": "watchdog:tracker+joystick"
}  # fmt: skip


class Inputs(NamedTuple):
    """The latest valid sample of each input at a tick (None: none yet).

    ``stale`` names the inputs the runtime's watchdog found silent for too long
    ("", "tracker", "joystick" or "tracker+joystick"): the step then drives the
    minimal-risk manoeuvre instead of the algorithm. It is an input, not a clock
    reading, so that a replay reproduces it."""

    tracker: TrackerSample | None
    joystick: JoystickSample | None
    stale: Stale = ""
    others: tuple[tuple[TrackerSample | None, JoystickSample | None], ...] = ()  # each companion's, in order


RECOVERY = ("resume", "hold", "abort")
# The values built every tick are made with tuple.__new__, all fields in order: a named tuple's own
# constructor is a Python function, 0.1–0.2 µs a tuple more.
_new = tuple.__new__
_EHMI_OFF = int(Ehmi.OFF)  # a plain int: the enum's lookup and int() cost a tick 0.2 µs
TRIAL_ID = re.compile(r"^[A-Za-z0-9_.:-]{0,64}\Z")


@dataclass(frozen=True)
class Trial:
    """Everything fixed for one trial."""

    algorithm: Algorithm
    geometry: Geometry = field(default_factory=Geometry)
    calibration: Calibration = field(default_factory=Calibration)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    # what a start request may set (its "trial" object), each within physical sense (the protocol's bounds)
    rate: float = param(90.0, lo=10.0, hi=1000.0, unit="Hz")
    end_delay: float = param(2.0, lo=0.0, hi=60.0, unit="s")  # after T_end
    x_end: float = param(-30.0, lo=-1000.0, hi=0.0, unit="m")  # the vehicle is far past
    timeout: float = param(90.0, lo=1.0, hi=3600.0, unit="s")
    mrm_decel: float = param(-2.5, lo=-8.0, hi=-0.5, unit="m/s²")  # minimal-risk manoeuvre: braking is negative
    mrm_jerk: float = param(1.5, lo=0.1, hi=50.0, unit="m/s³")  # ... and its jerk limit positive
    on_recovery: str = param("resume", choices=RECOVERY)  # after a stale input: resume, hold (keep braking), abort
    ehmi: bool = param(False)  # the vehicle shows its light strip (a study factor)
    conflict_decel: float = param(-4.0, lo=-8.0, hi=-0.5, unit="m/s²")  # the conflict rule's braking (SPEC §4's a_min)
    conflict_margin: float = param(0.5, lo=0.0, hi=5.0, unit="m")  # the front stops this far before the path
    yield_guard: bool = param(True)  # a yield to a pedestrian who holds the button ends only once stopped
    release_speed: float = param(0.5, lo=0.0, hi=5.0, unit="m/s")  # ... that is, below this speed
    # an algorithm that decides every few ticks (IAMPDM) decides from the state at its decision tick
    # and its decision takes effect this many ticks later: the solve runs beside the loop (the loop
    # node's solver thread), never inside a tick. 0: within the tick, as the paper's Algorithm 1.
    decision_delay: int = param(0, lo=0, hi=8, unit="ticks")
    # how a delayed decision is made: decide_later(decide, memory, obs) -> an object whose result()
    # is decide(memory, obs); by default at once (headless); the loop node passes its thread's submit
    decide_later: Callable[..., Any] = field(default=lambda f, *a: Made(f(*a)), compare=False, repr=False)
    traffic: tuple[RoadUser, ...] = ()  # the other road users (a start request's "traffic")
    companions: tuple[str, ...] = ()  # the further pedestrians' kerbs (group.SIDES), in order (core/group.py)

    def __post_init__(self) -> None:
        if self.companions:
            check_companions(self)
        if self.decision_delay and self.algorithm is not None and 1 < self.decision_ticks <= self.decision_delay:
            raise ConfigError(
                f"trial.decision_delay: {self.decision_delay} ticks, but {self.algorithm.name} decides every "
                f"{self.decision_ticks} ticks; allowed: 0 to {self.decision_ticks - 1}"
            )

    @cached_property  # read every tick
    def decision_ticks(self) -> int:
        """Ticks between decisions: the algorithm's own rate, at least every tick."""
        return max(1, round(self.algorithm.period * self.rate))

    @cached_property  # read every tick
    def delay(self) -> int:
        """Ticks from a decision's state to its effect: ``decision_delay``, for an algorithm
        that decides every few ticks; one that decides every tick (the rules: microseconds) decides in it."""
        return self.decision_delay if self.decision_ticks > 1 else 0


class Made(NamedTuple):
    """A decision made at once, as a future of one would hold it."""

    value: Any

    def result(self) -> Any:
        return self.value


class World(NamedTuple):
    """The loop's whole state between ticks (a named tuple: a new one every tick)."""

    tick: int
    vehicle: VehicleState
    pedestrian: PedestrianEstimate | None
    intention: float
    memory: Any  # the algorithm's memory
    decision: Decision  # the decision in force (held between the algorithm's decisions)
    t_end: float = math.nan  # [s] first time an agent left the collision zone
    end: StepEnd | Literal[""] = ""  # why the trial ended, "" while it runs
    flags: tuple[Flag, ...] = ()  # what marks the trial's data, e.g. "watchdog:tracker"
    minimal_risk: bool = False  # the watchdog's braking is in force
    ehmi: int = 0  # the light strip's state (an ehmi.Ehmi)
    conflict: Conflict = ""  # the conflict rule in force
    yielding: bool = False  # a stop for the pedestrian is in force (the algorithm's, or the yield guard's)
    pending: Any = None  # a decision being made (Trial.decision_delay): its result() is (memory, decision)
    others: tuple[Companion, ...] = ()  # the further pedestrians (Trial.companions), in order


class TickRecord(NamedTuple):
    """One row of the tick log: the state the decision saw, and the decision."""

    tick: int
    t: float
    x_veh: float
    v_veh: float
    a_veh: float
    a_cmd: float
    y_ped: float
    v_ped: float
    x_ped: float
    zone: int  # a scene.Zone
    intention: float
    intention_star: float
    status: str  # the decision's (a base.Status: the algorithm's, or a LoopStatus)
    solve_ms: float
    iterations: int
    fallback: bool
    decided: bool  # the algorithm ran this tick
    tracker_t: float  # source time of the tracker sample in use
    joystick_t: float
    tracker_x: float  # [m] raw room position of that sample (inputs as consumed, for replay)
    tracker_y: float
    joystick: float  # raw joystick value as consumed
    stale: Stale  # the watchdog's verdict at this tick
    ehmi: int  # the light strip the vehicle showed (an ehmi.Ehmi; 0 when the protocol has none)


def trial_from_request(
    req: dict[str, Any], algorithm_of: Callable[..., Algorithm] = make
) -> tuple[Trial, dict[str, Any]]:
    """The trial a start request describes (docs/WIRE.md), every field validated; errors
    name the field and what is allowed.

    The loop node and the headless session both build their trials here; ``make`` builds
    the algorithm with ``algorithm_of`` (the loop node's refuses what it has not prepared)."""
    unknown = sorted(set(req) - START_KEYS)
    if unknown:
        raise ConfigError(f"start.{unknown[0]}: unknown key; allowed: {', '.join(sorted(START_KEYS))}")
    name = req.get("algorithm")
    if name not in NAMES:
        raise ConfigError(f"start.algorithm: {name!r} is not allowed; allowed: {', '.join(NAMES)}")
    color = req.get("color", "")
    if color not in ("", *COLORS):
        raise ConfigError(f"start.color: {color!r} is not allowed; allowed: red, green, blue")
    scenario = req.get("scenario", "")
    if not isinstance(scenario, str) or not (scenario == "" or SCENARIO_NAME.match(scenario)):
        raise ConfigError(
            f"start.scenario: {scenario!r} is not allowed; expected a name of 1-32 letters, digits, _ or - (or none)"
        )
    trial_id = req.get("trial_id", "")
    if not isinstance(trial_id, str) or not TRIAL_ID.match(trial_id):
        raise ConfigError(f"start.trial_id: {trial_id!r} is not allowed; expected up to 64 letters, digits, _ . : -")
    if not isinstance(req.get("require_inputs", True), bool):
        raise ConfigError(f"start.require_inputs: {req['require_inputs']!r} is not allowed; expected true or false")
    geometry = build(Geometry, req.get("geometry"), "start.geometry")
    calibration = build(Calibration, req.get("calibration"), "start.calibration")
    options = checked(Trial, req.get("trial"), "start.trial", params_only=True)
    group = pedestrians_of(req.get("pedestrians"))
    prm = parameters(name, req.get("parameters"), "start.parameters")
    algorithm = (
        algorithm_of(name, prm, geometry, pedestrians=len(group)) if group else algorithm_of(name, prm, geometry)
    )
    trial = Trial(
        algorithm,
        geometry,
        calibration,
        **options,
        traffic=road_users_of(req.get("traffic"), "start.traffic", geometry),
        companions=tuple(p["kerb"] for p in group[1:]),
    )
    info = {"trial_id": trial_id, "color": color, "scenario": scenario}
    return trial, {**info, "pedestrians": list(group)} if group else info


def scene_message(trial: Trial | None, info: Mapping[str, str] | None = None) -> dict[str, Any]:
    """``trial/scene``: the running trial's street as a view draws it — its geometry,
    calibration and eHMI, color and scenario; between trials ``running`` false and no scene.
    Never the algorithm, nor the trial's id (it names the participant)."""
    if trial is None:
        return {"running": False, "color": "", "scenario": "", "scene": None}
    scene = scene_json(trial.geometry, trial.calibration, trial.ehmi, trial.traffic)
    info = info or {}
    out = {"running": True, "color": info.get("color", ""), "scenario": info.get("scenario", ""), "scene": scene}
    return {**out, "pedestrians": info["pedestrians"]} if info.get("pedestrians") else out


START_KEYS = {"v", "command", "trial_id", "algorithm", "parameters", "scenario", "color", "geometry", "calibration"}
START_KEYS |= {"trial", "require_inputs", "traffic", "pedestrians"}


def initial_world(trial: Trial) -> World:
    g = trial.geometry
    return World(
        tick=0,
        vehicle=VehicleState(g.veh_start, g.v_start, 0.0),
        pedestrian=None,
        intention=0.0,
        memory=trial.algorithm.initial_memory(),
        decision=Decision(0.0, "start"),
        others=(Companion(None, 0.0),) * len(trial.companions),
    )


def step(world: World, inputs: Inputs, trial: Trial) -> tuple[World, float, TickRecord]:
    """Advance the trial by one tick of 1/rate."""
    g, rate = trial.geometry, trial.rate
    t = world.tick / rate
    ped = estimate_of(world.pedestrian, inputs.tracker, t, trial)
    j = inputs.joystick  # the intention, min(max(·, 0), 1) written out: faster
    intention = world.intention if j is None else 0.0 if j.value < 0.0 else 1.0 if j.value > 1.0 else j.value
    veh = world.vehicle
    y, v_ped = (ped.y, ped.v) if ped is not None else (g.ped_start, 0.0)
    z = zone(y, g)
    ped_passed, veh_passed = pedestrian_passed(y, g), vehicle_passed(veh.x, g)
    others = world.others
    if others:
        others = followed(others, inputs.others, t, trial)
    all_across = all_passed(ped_passed, others, g) if others else ped_passed
    phase, delay = world.tick % trial.decision_ticks, trial.delay
    decided, memory, decision, pending = phase == 0, world.memory, world.decision, world.pending
    due = delay and phase == delay and pending is not None  # a delayed decision takes effect now
    if due:
        (memory, made), pending = pending.result(), None
    flags, minimal_risk = _watchdog(world, inputs.stale, trial)
    conflict: Conflict = ""
    if minimal_risk:
        decision = minimal_risk_braking(world.decision.accel, veh.v, trial, inputs.stale or "hold")
        decided = False
    elif due:
        decision, decided = made, True
    elif decided:
        still = ped.still_since if ped is not None and ped.standing_still(t, trial.estimator) else None
        ttc = ttc_metric(veh.x, veh.v, y)
        group = observations(others, t, veh.x, veh.v, veh.a, veh_passed, trial) if others else ()
        # in the order of Observation's fields (see _new)
        obs = _new(Observation, (t, veh.x, veh.v, veh.a, y, v_ped, z, intention, still, ttc, ped_passed, veh_passed,
                                 group))  # fmt: skip
        if delay:
            pending, decided = trial.decide_later(trial.algorithm.decide, memory, obs), False
        else:
            memory, decision = trial.algorithm.decide(memory, obs)
    guarded = world.yielding and trial.yield_guard and not minimal_risk
    if guarded:
        held = held_intention(intention, ped_passed, others, g) if others else intention
        applied = held_yield(decision, veh, held, all_across, trial)
    else:
        applied = decision
    yielding = applied.status.startswith(YIELDS)
    x_ped = ped.x if ped is not None else 0.0
    path = (x_ped if z == CROSSING else None) if not others else road_path(z == CROSSING, x_ped, others, g)
    if not minimal_risk and path is not None and not veh_passed:
        conflict = conflict_rule(world.conflict, veh, path, trial)
        if conflict:
            a = trial.conflict_decel if conflict == "brake" else max(decision.accel, 0.0)
            applied = decision._replace(accel=a, status=CONFLICT_STATUS[conflict])
            flags = flags if "conflict" in flags else (*flags, "conflict")
    if trial.traffic and in_conflict(trial.traffic, t, y, g) and "traffic_conflict" not in flags:
        flags = (*flags, "traffic_conflict")
    command = applied.accel
    ehmi = int(ehmi_state(world.ehmi, veh.v, command, veh.x < -g.crosswalk_edge)) if trial.ehmi else _EHMI_OFF
    veh_next = step_vehicle(veh, command, 1.0 / rate, trial.vehicle)
    t_end = t if math.isnan(world.t_end) and (veh_passed or all_across) else world.t_end
    end = _end(inputs.stale, t_end, (world.tick + 1) / rate, veh_next, trial, t, y)
    record = _new(TickRecord, (  # in its field order
        world.tick, t, veh.x, veh.v, veh.a, command, y, v_ped, ped.x if ped is not None else 0.0, int(z),
        intention, applied.intention_star, applied.status, applied.solve_ms if decided else 0.0,
        applied.iterations if decided else 0, applied.fallback, decided, ped.t if ped is not None else math.nan,
        inputs.joystick.t if inputs.joystick is not None else math.nan,
        inputs.tracker.x if inputs.tracker is not None else math.nan,
        inputs.tracker.y if inputs.tracker is not None else math.nan,
        inputs.joystick.value if inputs.joystick is not None else math.nan, inputs.stale, ehmi,
    ))  # fmt: skip
    after = (world.tick + 1, veh_next, ped, intention, memory, decision, t_end, end, flags, minimal_risk, ehmi)
    world = _new(World, (*after, conflict, yielding, pending, others))  # in World's field order
    return world, command, record


def _end(
    stale: Stale, t_end: float, t_next: float, veh_next: VehicleState, trial: Trial, t: float, y: float
) -> StepEnd | Literal[""]:
    """Whether the trial ends with this tick, and why ("" it goes on); with other road users, it
    ends before its timeout only once the pedestrian (at ``t``, ``y``) is across or they have passed."""
    if stale and trial.on_recovery == "abort":
        return "aborted:watchdog"
    due = not math.isnan(t_end) and t_next >= t_end + trial.end_delay - 1e-9
    end: StepEnd | Literal[""] = "complete" if due else "vehicle_far" if veh_next.x < trial.x_end else ""
    if end and (not trial.traffic or across(trial.traffic, t, y, trial.geometry)):  # read only when due
        return end
    if t_next >= trial.timeout - 1e-9:
        return "timeout"
    return ""


def _watchdog(world: World, stale: Stale, trial: Trial) -> tuple[tuple[Flag, ...], bool]:
    """The trial's flags, and whether the minimal-risk manoeuvre is in force, after this tick's verdict."""
    if stale:
        flag = WATCHDOG_FLAG[stale]
        return (world.flags if flag in world.flags else (*world.flags, flag)), True
    return world.flags, world.minimal_risk and trial.on_recovery != "resume"
