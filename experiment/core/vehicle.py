"""The automated vehicle's longitudinal model: a first-order acceleration lag, a jerk
limit, and no reversing. It stands in for SILAB's vehicle dynamics."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple


@dataclass(frozen=True)
class VehicleParams:
    """Physical limits of the simulated vehicle (not the planner's comfort bounds)."""

    accel_lag: float = 0.1  # [s] time constant from commanded to actual acceleration
    jerk_max: float = 20.0  # [m/s³] actuator rate limit
    a_min: float = -8.0  # [m/s²] full braking
    a_max: float = 3.0  # [m/s²]
    v_max: float = 20.0  # [m/s]


class VehicleState(NamedTuple):
    x: float  # [m] x_veh, distance of the front to the conflict point
    v: float  # [m/s] v_veh >= 0
    a: float  # [m/s²] actual acceleration


def step_vehicle(s: VehicleState, command: float, dt: float, p: VehicleParams) -> VehicleState:
    """Advance the vehicle by ``dt`` under a commanded acceleration."""
    # the clamps are min(max(value, lo), hi) written out: the same comparisons, without the builtins'
    # call cost (0.2 µs a pair in Python 3.11, in the loop's every tick)
    command = p.a_min if p.a_min > command else p.a_max if p.a_max < command else command
    target = s.a + (command - s.a) * (1.0 - math.exp(-dt / p.accel_lag)) if p.accel_lag > 0 else command
    da = p.jerk_max * dt
    lo, hi = s.a - da, s.a + da
    a = lo if lo > target else hi if hi < target else target
    v = s.v + a * dt
    if v <= 0.0:  # comes to rest inside this step; a vehicle does not reverse
        t_stop = s.v / -a if a < 0 else 0.0
        return VehicleState(s.x - 0.5 * s.v * t_stop, 0.0, 0.0 if command <= 0 else a)
    if v > p.v_max:
        v = p.v_max
    return VehicleState(s.x - 0.5 * (s.v + v) * dt, v, a)
