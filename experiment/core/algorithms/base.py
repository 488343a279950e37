"""What every decision-making algorithm sees, returns and shares.

An algorithm is an immutable policy: ``decide(memory, observation) -> (memory,
decision)``. Its memory (warm starts, modes, timers) is plain data owned by the
loop's world state, so a recorded trial replays exactly and nothing is hidden in
an object.
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple, NewType, Protocol, get_args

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
    others: tuple[Observation, ...] = ()  # the further pedestrians', each with others () (core/group.py)


# A decision's status (docs/DATA.md lists them all): one of the words below as it stands, or
# one of IAMPDM's, built at run time from a base and what failed (``built_status``).
LoopStatus = Literal[
    "start", "conflict_brake", "conflict_clear", "yield_held", "watchdog:hold",
    "watchdog:tracker", "watchdog:joystick", "watchdog:tracker+joystick",
]  # fmt: skip  # the loop's own, the same for every algorithm
AlgorithmStatus = Literal[
    "velocity_control",  # IAMPDM's first branch
    "rule_cruise", "rule_anticipate", "rule_yield", "rule_crossing_zone", "rule_passed",  # RBDM
    "nia_cruise", "nia_stop", "nia_restart", "nia_crossing_zone", "nia_passed",  # NIA
]  # fmt: skip
BuiltBase = Literal["mpc_yield", "mpc_go", "fallback_plan", "fallback_brake"]  # IAMPDM's, suffixed at run time
BuiltStatus = NewType("BuiltStatus", str)  # a BuiltBase and its suffix, checked: made by built_status only
Status = LoopStatus | AlgorithmStatus | BuiltStatus

BUILT_BASES = frozenset(get_args(BuiltBase))


def built_status(base: BuiltBase, suffix: str = "") -> BuiltStatus:
    """IAMPDM's status ``base`` + ``suffix``: ``:<what failed>`` (a class and the solver's status,
    or the solver's status alone; whatever the solver says, so a decision never raises), then ``~``
    (the rival class's solve did not converge), either, both or neither. Another base, or a suffix
    that starts otherwise, is a ValueError."""
    if base not in BUILT_BASES or not (suffix in ("", "~") or suffix.startswith(":")):
        raise ValueError(f"not a decision status: {base + suffix!r}")
    return BuiltStatus(base + suffix)


class Decision(NamedTuple):
    """One decision: the commanded acceleration and how it came about (never raises)."""

    accel: float  # [m/s²]
    status: Status  # e.g. "mpc_go", "velocity_control", "rule_yield", "fallback_brake:<solver status>"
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
