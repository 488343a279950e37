"""The loop's own safety layers over every algorithm's decision (SPEC §4, WIRE.md): the
conflict rule, the yield guard and the watchdog's minimal-risk manoeuvre. Pure functions of
the tick's state and the trial's parameters, called by :func:`experiment.core.loop.step`."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from .algorithms.base import Decision, LoopStatus, can_stop_before, stop_at
from .vehicle import VehicleState

if TYPE_CHECKING:
    from .loop import Trial

Stale = Literal["", "tracker", "joystick", "tracker+joystick"]  # the watchdog's verdict: the inputs silent too long
Conflict = Literal["", "brake", "clear"]  # the conflict rule in force
WATCHDOG_STATUS: dict[Stale | Literal["hold"], LoopStatus] = {
    "tracker": "watchdog:tracker", "joystick": "watchdog:joystick", "tracker+joystick": "watchdog:tracker+joystick",
    "hold": "watchdog:hold",
}  # fmt: skip
CONFLICT_STATUS: dict[Conflict, LoopStatus] = {"brake": "conflict_brake", "clear": "conflict_clear"}
# the algorithms' stops for a pedestrian (IAMPDM's with suffixes), after which the yield guard acts
YIELDS = ("rule_yield", "nia_stop", "mpc_yield", "rule_crossing_zone", "nia_crossing_zone", "yield_held")
HELD = 0.5  # the button counts as held from this intention


def conflict_rule(previous: Conflict, veh: VehicleState, x_ped: float, trial: Trial) -> Conflict:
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


def held_yield(decision: Decision, veh: VehicleState, intention: float, ped_passed: bool, trial: Trial) -> Decision:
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


def minimal_risk_braking(previous: float, v_veh: float, trial: Trial, why: Stale | Literal["hold"]) -> Decision:
    """Jerk-limited braking to ``mrm_decel`` and holding at rest (Autoware's emergency stop)."""
    if v_veh <= 0.0:
        return Decision(0.0, WATCHDOG_STATUS[why], fallback=True)
    a = max(min(previous, 0.0) - trial.mrm_jerk / trial.rate, trial.mrm_decel)
    return Decision(a, WATCHDOG_STATUS[why], fallback=True)
