"""What every decision-making algorithm sees, returns and shares.

An algorithm is an immutable policy: ``decide(memory, observation) -> (memory,
decision)``. Its memory (warm starts, modes, timers) is plain data owned by the
loop's world state, so a recorded trial replays exactly and nothing is hidden in
an object.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

from ..scene import Zone


class Observation(NamedTuple):
    """The world as an algorithm sees it at one decision (a named tuple: built every tick)."""

    t: float  # [s] time since trial start
    x_veh: float  # [m]
    v_veh: float  # [m/s]
    a_veh: float  # [m/s²]
    y_ped: float  # [m] estimated
    v_ped: float  # [m/s] estimated, positive towards the lane
    zone: Zone
    intention: float  # I, the joystick value in [0, 1]
    still_since: float | None  # [s] onset of a confirmed standstill, None while moving
    ttc: float  # [s] TTC of SPEC §7 at this tick
    ped_passed: bool
    veh_passed: bool


class Decision(NamedTuple):
    """One decision: the commanded acceleration and how it came about (never raises)."""

    accel: float  # [m/s²]
    status: str  # e.g. "mpc", "velocity_control", "rule_yield", "fallback_brake"
    solve_ms: float = 0.0  # [ms] solver wall time reported by the solver, 0 for rules
    fallback: bool = False  # the planner failed and a fallback acted
    iterations: int = 0
    intention_star: float = 0.0  # I* the decision used (eq. 10); the raw I for NIA


class Algorithm(Protocol):
    """The one interface of IAMPDM, RBDM and NIA."""

    name: str
    period: float  # [s] between decisions; the loop holds the command in between

    def initial_memory(self) -> Any:
        """Memory at the start of a trial."""

    def decide(self, memory: Any, obs: Observation) -> tuple[Any, Decision]:
        """The decision for one observation, and the memory for the next one."""


def track_speed(v: float, v_ref: float, gain: float, a_min: float, a_max: float) -> float:
    """Velocity-tracking controller: proportional on the speed error, within bounds."""
    a = gain * (v_ref - v)
    return a_min if a_min > a else a_max if a_max < a else a  # min(max(a, a_min), a_max), without the builtins' cost


def stop_at(x_veh: float, v_veh: float, x_stop: float, a_min: float, margin: float = 0.05) -> float:
    """Constant deceleration that brings the vehicle to rest at ``x_stop`` (a = −v²/2d),
    never harder than ``a_min``; holds a vehicle at rest where it stands."""
    d = x_veh - x_stop
    if v_veh <= 0.0:
        return 0.0
    if d <= margin:
        return a_min
    a = -(v_veh * v_veh) / (2.0 * d)
    return a_min if a_min > a else a  # max(a, a_min)


def can_stop_before(x_veh: float, v_veh: float, x_stop: float, decel: float) -> bool:
    """The vehicle can come to rest before ``x_stop`` braking at ``decel`` (> 0) [m/s²]."""
    return x_veh - x_stop >= v_veh * v_veh / (2.0 * decel)
