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
from .algorithms.base import Decision, LoopStatus, Observation, can_stop_before, stop_at
from .ehmi import Ehmi, ehmi_state
from .metrics import ttc as ttc_metric
from .outcome import Flag, StepEnd
from .params import ConfigError, build, checked, param
from .pedestrian import EstimatorParams, PedestrianEstimate, initial_estimate, update_estimate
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
from .vehicle import VehicleParams, VehicleState, step_vehicle

Stale = Literal["", "tracker", "joystick", "tracker+joystick"]  # the watchdog's verdict: the inputs silent too long
Conflict = Literal["", "brake", "clear"]  # the conflict rule in force
# looked up, not formatted, every tick: the same strings, typed
WATCHDOG_FLAG: dict[Stale, Flag] = {
    "tracker": "watchdog:tracker", "joystick": "watchdog:joystick", "tracker+joystick": "watchdog:tracker+joystick"
}  # fmt: skip
WATCHDOG_STATUS: dict[Stale | Literal["hold"], LoopStatus] = {
    "tracker": "watchdog:tracker", "joystick": "watchdog:joystick", "tracker+joystick": "watchdog:tracker+joystick",
    "hold": "watchdog:hold",
}  # fmt: skip
CONFLICT_STATUS: dict[Conflict, LoopStatus] = {"brake": "conflict_brake", "clear": "conflict_clear"}
# the algorithms' stops for a pedestrian (IAMPDM's with suffixes), after which the yield guard acts
YIELDS = ("rule_yield", "nia_stop", "mpc_yield", "rule_crossing_zone", "nia_crossing_zone", "yield_held")
HELD = 0.5  # the button counts as held from this intention


class TrackerSample(NamedTuple):
    """A tracker position in room coordinates, stamped by its source [s, m, m]."""

    t: float
    x: float
    y: float


class JoystickSample(NamedTuple):
    """The crossing intention in [0, 1], stamped by its source [s]."""

    t: float
    value: float


class Inputs(NamedTuple):
    """The latest valid sample of each input at a tick (None: none yet).

    ``stale`` names the inputs the runtime's watchdog found silent for too long
    ("", "tracker", "joystick" or "tracker+joystick"): the step then drives the
    minimal-risk manoeuvre instead of the algorithm. It is an input, not a clock
    reading, so that a replay reproduces it."""

    tracker: TrackerSample | None
    joystick: JoystickSample | None
    stale: Stale = ""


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

    @cached_property  # read every tick
    def decision_ticks(self) -> int:
        """Ticks between decisions: the algorithm's own rate, at least every tick."""
        return max(1, round(self.algorithm.period * self.rate))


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
) -> tuple[Trial, dict[str, str]]:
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
    algorithm = algorithm_of(name, parameters(name, req.get("parameters"), "start.parameters"), geometry)
    trial = Trial(algorithm, geometry, calibration, **options)
    return trial, {"trial_id": trial_id, "color": color, "scenario": scenario}


def scene_message(trial: Trial | None, info: Mapping[str, str] | None = None) -> dict[str, Any]:
    """``trial/scene``: the running trial's street as a view draws it — its geometry,
    calibration and eHMI, color and scenario; between trials ``running`` false and no scene.
    Never the algorithm, nor the trial's id (it names the participant)."""
    if trial is None:
        return {"running": False, "color": "", "scenario": "", "scene": None}
    scene = scene_json(trial.geometry, trial.calibration, trial.ehmi)
    info = info or {}
    return {"running": True, "color": info.get("color", ""), "scenario": info.get("scenario", ""), "scene": scene}


START_KEYS = {"v", "command", "trial_id", "algorithm", "parameters", "scenario", "color", "geometry", "calibration"}
START_KEYS |= {"trial", "require_inputs"}


def initial_world(trial: Trial) -> World:
    g = trial.geometry
    return World(
        tick=0,
        vehicle=VehicleState(g.veh_start, g.v_start, 0.0),
        pedestrian=None,
        intention=0.0,
        memory=trial.algorithm.initial_memory(),
        decision=Decision(0.0, "start"),
    )


def step(world: World, inputs: Inputs, trial: Trial) -> tuple[World, float, TickRecord]:
    """Advance the trial by one tick of 1/rate."""
    g, rate = trial.geometry, trial.rate
    t = world.tick / rate
    ped = _estimate(world.pedestrian, inputs.tracker, t, trial)
    intention = world.intention
    if inputs.joystick is not None:
        intention = inputs.joystick.value
        intention = 0.0 if intention < 0.0 else 1.0 if intention > 1.0 else intention  # min(max(·, 0), 1), faster
    veh = world.vehicle
    y, v_ped = (ped.y, ped.v) if ped is not None else (g.ped_start, 0.0)
    z = zone(y, g)
    ped_passed, veh_passed = pedestrian_passed(y, g), vehicle_passed(veh.x, g)
    decided = world.tick % trial.decision_ticks == 0
    memory, decision = world.memory, world.decision
    flags, minimal_risk, conflict = world.flags, world.minimal_risk, ""
    if inputs.stale:
        flag = WATCHDOG_FLAG[inputs.stale]
        flags = flags if flag in flags else (*flags, flag)
        minimal_risk = True
    elif minimal_risk and trial.on_recovery == "resume":
        minimal_risk = False
    if minimal_risk:
        decision = _minimal_risk(world.decision.accel, veh.v, trial, inputs.stale or "hold")
        decided = False
    elif decided:
        still = ped.still_since if ped is not None and ped.standing_still(t, trial.estimator) else None
        ttc = ttc_metric(veh.x, veh.v, y)
        # in the order of Observation's fields (see _new)
        obs = _new(Observation, (t, veh.x, veh.v, veh.a, y, v_ped, z, intention, still, ttc, ped_passed, veh_passed))
        memory, decision = trial.algorithm.decide(memory, obs)
    guarded = world.yielding and trial.yield_guard and not minimal_risk
    applied = _held_yield(decision, veh, intention, ped_passed, trial) if guarded else decision
    yielding = applied.status.startswith(YIELDS)
    if not minimal_risk and z == CROSSING and not veh_passed:
        conflict = _conflict(world.conflict, veh, ped.x if ped is not None else 0.0, trial)
        if conflict:
            a = trial.conflict_decel if conflict == "brake" else max(decision.accel, 0.0)
            applied = decision._replace(accel=a, status=CONFLICT_STATUS[conflict])
            flags = flags if "conflict" in flags else (*flags, "conflict")
    command = applied.accel
    ehmi = int(ehmi_state(world.ehmi, veh.v, command, veh.x < -g.crosswalk_edge)) if trial.ehmi else _EHMI_OFF
    veh_next = step_vehicle(veh, command, 1.0 / rate, trial.vehicle)
    t_end = world.t_end
    if math.isnan(t_end) and (veh_passed or ped_passed):
        t_end = t
    end = _end(inputs.stale, t_end, (world.tick + 1) / rate, veh_next, trial)
    record = _new(  # a TickRecord, in its field order
        TickRecord,
        (
            world.tick,
            t,
            veh.x,
            veh.v,
            veh.a,
            command,
            y,
            v_ped,
            ped.x if ped is not None else 0.0,
            int(z),
            intention,
            applied.intention_star,
            applied.status,
            applied.solve_ms if decided else 0.0,
            applied.iterations if decided else 0,
            applied.fallback,
            decided,
            ped.t if ped is not None else math.nan,
            inputs.joystick.t if inputs.joystick is not None else math.nan,
            inputs.tracker.x if inputs.tracker is not None else math.nan,
            inputs.tracker.y if inputs.tracker is not None else math.nan,
            inputs.joystick.value if inputs.joystick is not None else math.nan,
            inputs.stale,
            ehmi,
        ),
    )
    after = (world.tick + 1, veh_next, ped, intention, memory, decision, t_end, end, flags, minimal_risk, ehmi)
    world = _new(World, (*after, conflict, yielding))  # in World's field order
    return world, command, record


def _end(stale: Stale, t_end: float, t_next: float, veh_next: VehicleState, trial: Trial) -> StepEnd | Literal[""]:
    """Whether the trial ends with this tick, and why ("" it goes on)."""
    if stale and trial.on_recovery == "abort":
        return "aborted:watchdog"
    if not math.isnan(t_end) and t_next >= t_end + trial.end_delay - 1e-9:
        return "complete"
    if veh_next.x < trial.x_end:
        return "vehicle_far"
    if t_next >= trial.timeout - 1e-9:
        return "timeout"
    return ""


def _conflict(previous: Conflict, veh: VehicleState, x_ped: float, trial: Trial) -> Conflict:
    """The conflict rule every algorithm shares: with a pedestrian on the road and a vehicle
    that can no longer stop before the crosswalk (its own stop rules no longer apply),
    brake at ``conflict_decel`` if the front can still stop ``conflict_margin`` before the
    pedestrian's path, else let the vehicle clear it (never brake inside it). The choice
    holds until the pedestrian leaves the road: braking, the predicted stop only improves.

    The pedestrian's path is their tracked position along the road, within the crosswalk;
    the stopping distance includes the actuator's lag and jerk limit and one tick."""
    if previous:
        return previous
    g, vp, decel = trial.geometry, trial.vehicle, -trial.conflict_decel
    if can_stop_before(veh.x, veh.v, g.crosswalk_edge, decel):
        return ""  # the algorithm's own rules stop before the crosswalk
    path = min(max(x_ped, -g.crosswalk_edge), g.crosswalk_edge)
    delay = vp.accel_lag + 0.5 * decel / vp.jerk_max + 1.0 / trial.rate  # [s] until the full braking acts
    return "brake" if can_stop_before(veh.x - veh.v * delay, veh.v, path + trial.conflict_margin, decel) else "clear"


def _held_yield(decision: Decision, veh: VehicleState, intention: float, ped_passed: bool, trial: Trial) -> Decision:
    """The yield guard every algorithm shares: after a yield, the decision, unless it ends the
    yield while the button is held and the car, still moving, could stop comfortably (at
    ``mrm_decel``) before the crosswalk; then the car stops first, at the line if it can, else
    at the crosswalk. Eq. (10)'s discount
    ends a yield that the pedestrian does not take up; it must not send on a car that a
    waiting pedestrian may step in front of. A car that can no longer stop is let go: braking
    would only leave it in the crosswalk longer, and a late press it never slowed for is the
    algorithm's to answer."""
    g = trial.geometry
    if decision.status.startswith(YIELDS) or intention < HELD or veh.v <= trial.release_speed or ped_passed:
        return decision
    decel = -trial.mrm_decel  # a comfortable stop, the loop's own, as the minimal-risk manoeuvre's
    line = g.stop_line if can_stop_before(veh.x, veh.v, g.stop_line, decel) else g.crosswalk_edge
    if not can_stop_before(veh.x, veh.v, line, decel):
        return decision
    a = stop_at(veh.x, veh.v, line, trial.mrm_decel)
    return decision if decision.accel <= a else decision._replace(accel=a, status="yield_held")


def _minimal_risk(previous: float, v_veh: float, trial: Trial, why: Stale | Literal["hold"]) -> Decision:
    """Jerk-limited braking to ``mrm_decel`` and holding at rest (Autoware's emergency stop)."""
    if v_veh <= 0.0:
        return Decision(0.0, WATCHDOG_STATUS[why], fallback=True)
    a = max(min(previous, 0.0) - trial.mrm_jerk / trial.rate, trial.mrm_decel)
    return Decision(a, WATCHDOG_STATUS[why], fallback=True)


def _estimate(
    e: PedestrianEstimate | None, s: TrackerSample | None, now: float, trial: Trial
) -> PedestrianEstimate | None:
    if s is None:
        return e
    x, y = trial.calibration.to_scene(s.x, s.y)
    if e is None:
        return initial_estimate(y, x, s.t, trial.estimator)
    return update_estimate(e, y, x, s.t, now, trial.estimator)
