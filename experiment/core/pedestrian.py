"""The pedestrian: the sigmoid crossing model, a state estimate from tracker samples,
and the discounting of the crossing intention (SPEC §3–4, the paper's eq. 1–2, 10)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .params import param
from .scene import NEAR, SAFE, Zone


@dataclass(frozen=True)
class EstimatorParams:
    """Pedestrian state estimation and standstill detection (SPEC §4 defaults)."""

    still_speed: float = param(0.1, lo=0.0, hi=1.0, unit="m/s")  # below this: standing still
    still_time: float = param(0.5, lo=0.0, hi=5.0, unit="s")  # ... for at least this long
    position_noise: float = param(0.005, lo=1e-5, hi=0.5, unit="m")  # tracker noise (std)
    process_noise: float = param(0.02, lo=1e-4, hi=1e3, unit="m²/s³")  # white-acceleration density


def ttc_mpc(x_veh: float, v_veh: float, y_ped: float, v_ref: float, v_floor: float = 0.1) -> float:
    """Eq. (2): the vehicle's time to the crossing minus the pedestrian's time to the lane [s]."""
    return x_veh / max(v_veh, v_floor) - y_ped / v_ref


def crossing_speed(ttc: float, v_ref: float, c: float) -> float:
    """Eq. (1): the predicted crossing speed ẏ_ped = v_ref / (1 + exp(−TTC_MPC + c)) [m/s]."""
    return v_ref * 0.5 * (1.0 + math.tanh(0.5 * (ttc - c)))  # the same sigmoid, overflow-free


class PedestrianEstimate(NamedTuple):
    """Filtered pedestrian state from raw tracker samples.

    A constant-velocity Kalman filter on ``y_ped``: tracker noise of a few mm at
    90 Hz differentiates to ±0.3 m/s, more than the 0.1 m/s standstill threshold,
    so the speed must be filtered, and the filter must follow a person who starts
    walking within a few tenths of a second.
    """

    y: float  # [m] y_ped
    v: float  # [m/s] v_ped, positive towards (and across) the lane
    x: float  # [m] position along the road (for views; the models ignore it)
    t: float  # [s] source time of the last sample used
    p_yy: float
    p_yv: float
    p_vv: float
    still_since: float | None  # [s] loop time at which |v| fell below still_speed

    def standing_still(self, now: float, p: EstimatorParams) -> bool:
        """|v_ped| has stayed below the threshold for the standstill time."""
        return self.still_since is not None and now - self.still_since >= p.still_time


def initial_estimate(y: float, x: float, t: float, p: EstimatorParams) -> PedestrianEstimate:
    """Estimate from the first sample of a trial: at rest, position as measured."""
    r = p.position_noise**2
    return PedestrianEstimate(y=y, v=0.0, x=x, t=t, p_yy=r, p_yv=0.0, p_vv=1.0, still_since=None)


def update_estimate(
    e: PedestrianEstimate, y: float, x: float, t: float, now: float, p: EstimatorParams
) -> PedestrianEstimate:
    """Fuse one tracker sample taken at source time ``t``; ``now`` is the loop's time."""
    dt = t - e.t
    if dt <= 0.0:  # a repeated or older sample carries no news
        return e
    dt = 1.0 if dt > 1.0 else dt  # min(dt, 1): after a gap, do not let the covariance explode
    # predict (state: y decreasing at speed v)
    y_pred = e.y - e.v * dt
    q = p.process_noise
    p_yy = e.p_yy - 2 * dt * e.p_yv + dt * dt * e.p_vv + q * dt**3 / 3
    p_yv = e.p_yv - dt * e.p_vv - q * dt**2 / 2  # cov(y, v) with dy/dt = -v
    p_vv = e.p_vv + q * dt
    # correct with the measured y
    s = p_yy + p.position_noise**2
    k_y, k_v = p_yy / s, p_yv / s
    innovation = y - y_pred
    y_new = y_pred + k_y * innovation
    v_new = e.v + k_v * innovation
    p_yy, p_yv, p_vv = (1 - k_y) * p_yy, (1 - k_y) * p_yv, p_vv - k_v * p_yv
    still = abs(v_new) < p.still_speed
    still_since = (e.still_since if e.still_since is not None else now) if still else None
    return PedestrianEstimate(y_new, v_new, x, t, p_yy, p_yv, p_vv, still_since)


class Discount(NamedTuple):
    """Memory of eq. (10): the onset t_s of the standstill and the intention held since then."""

    onset: float | None = None
    held: float = 0.0  # the running mean of I since t_s: I(t_s) as the person holds it
    samples: int = 0  # decisions that went into that mean


NO_DISCOUNT = Discount()
_DISCOUNTED = (SAFE, NEAR)  # zones where a standing pedestrian's intention is discounted


def discounted_intention(
    d: Discount,
    now: float,
    intention: float,
    still_since: float | None,
    zone: Zone,
    k_d: float,
    band: float,
    v_veh: float = 0.0,
    onset_speed: float = math.inf,
) -> tuple[Discount, float]:
    """Eq. (10): I* = I(t_s)·0.9^(K_d·(t − t_s)) while the pedestrian stands still in the
    safe or near zone (``still_since`` is the standstill's onset, or None while moving),
    I* = I otherwise.

    t_s is the standstill's onset (the paper's reading, ``onset_speed`` infinite), or, in the
    ``deadlock`` reading, the first decision at which the vehicle too is slower than
    ``onset_speed`` (v_veh): a person who waits at the kerb for an approaching car is then
    not discounted before the car has stopped for them. Once begun, the discount runs while
    the pedestrian stands, whatever the car does.

    An analogue trigger jitters and drifts while held, so I(t_s) is the intention *held*
    since t_s — the running mean of every I the decisions saw since then — and only a
    value more than ``band`` away from it is a change of mind that restarts the discount
    from the new value (hysteresis). Noise of ±band/2 around a held value never restarts it,
    whatever value the first sample caught; a press or a release always does."""
    if still_since is None or zone not in _DISCOUNTED:
        return NO_DISCOUNT, intention
    if d.onset is None or abs(intention - d.held) > band:  # a standstill or a change of mind: it starts
        if not v_veh < onset_speed:
            return NO_DISCOUNT, intention  # no deadlock yet: the vehicle still moves
        onset = still_since if d.onset is None and onset_speed == math.inf else now
        d = Discount(onset, intention, 1)
    else:
        onset = d.onset
        d = Discount(onset, d.held + (intention - d.held) / (d.samples + 1), d.samples + 1)
    return d, d.held * 0.9 ** (k_d * (now - onset))


ONSETS = ("pedestrian_standstill", "deadlock")  # where eq. (10)'s discount counts from


def onset_speed(onset: str, deadlock_speed: float) -> float:
    """The vehicle's speed below which the discount may start: any, or a deadlock's."""
    return math.inf if onset == "pedestrian_standstill" else deadlock_speed
