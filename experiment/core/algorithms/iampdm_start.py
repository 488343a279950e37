"""Where an IAMPDM solve (:mod:`.iampdm`) starts: a homotopy class's initial guess — the
vehicle braking to rest before the d*_min disc (yield) or going towards v_ref — rolled out
through the prediction model, or the last plan and its multipliers shifted one stage (a
warm start); either way with each slack started at the start's violation of eq. (7).

``z`` is laid out as the NLP's decision vector (:mod:`.iampdm_nlp`): stage k's state
(nx values) then its input (NU values), for k = 0..N−1, then the last state."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..pedestrian import crossing_speed
from .base import track_speed
from .iampdm_nlp import NU

if TYPE_CHECKING:
    from .iampdm_params import IampdmParams

V_FLOOR = 0.1  # [m/s] the speed floor of eq. (2) inside the NLP


def rollout(prm: IampdmParams, nx: int, x0: np.ndarray, accel: float) -> np.ndarray:
    """An initial guess: the vehicle under constant acceleration (stopping at rest, never
    reversing), the pedestrian as the model of eq. (1)–(2) predicts them."""
    n, dt, s = prm.horizon, prm.dt, nx + NU
    z = np.zeros(n * s + nx)
    xv, v, y, yd = (float(c) for c in x0[:4])
    total = 0.0
    for k in range(n + 1):
        z[k * s : k * s + 4] = (xv, v, y, yd)
        if nx == 5:
            z[k * s + 4] = total
        a = min(max(accel, -v / dt), (prm.v_max - v) / dt)  # the speed stays in [0, v_max]
        if k < n:
            z[k * s + nx] = a
        floor = 0.5 * (v + math.sqrt(v * v + 4 * V_FLOOR * V_FLOOR))  # as the NLP's smooth floor
        ttc = xv / floor - y / prm.v_ped_ref
        xv, v, y, yd = (
            xv - v * dt - 0.5 * dt * dt * a,
            v + dt * a,
            y - yd * dt,
            crossing_speed(ttc, prm.v_ped_ref, prm.c),
        )
        total += xv * xv + y * y
    return z


def braking(prm: IampdmParams, x0: np.ndarray, d_min: float) -> float:
    """The yielding guess: constant deceleration to rest 1 m outside the d*_min disc."""
    x, v, y = float(x0[0]), float(x0[1]), float(x0[2])
    stop = np.sqrt(max(d_min * d_min - y * y, 0.0)) + 1.0
    if x <= stop:
        return prm.a_min
    return max(-v * v / (2 * (x - stop)), prm.a_min)


def going(prm: IampdmParams, x0: np.ndarray) -> float:
    """The going guess: the velocity controller's acceleration towards v_ref, held."""
    return track_speed(float(x0[1]), prm.v_ref_veh, prm.speed_gain, 0.0, prm.a_max)


def shifted(z: np.ndarray, nx: int, x0: np.ndarray) -> np.ndarray:
    """The last solution shifted one stage (the last stage repeated), starting at x0."""
    s = nx + NU
    z = np.concatenate([z[s:], z[-s:]])
    z[:nx] = x0
    return z


def shifted_multipliers(lam_g: np.ndarray, lam_x: np.ndarray, nx: int) -> tuple[np.ndarray, np.ndarray]:
    """g is laid out [gap_0(nx), (gap_k(nx), dist_k) for k = 1..N−1]; stage k of the new
    problem takes stage k+1 of the old one, and the last stage is repeated."""
    s = nx + NU
    g = np.concatenate([lam_g[nx : 2 * nx], lam_g[2 * nx + 1 :], lam_g[-(nx + 1) :]])
    return g, np.concatenate([lam_x[s:], lam_x[-s:]])


def with_slack(z: np.ndarray, nx: int, d_sq: float) -> np.ndarray:
    """Start each slack at the violation of the guess: an interior point that is
    already feasible converges in far fewer iterations when d*_min jumps."""
    s = nx + NU
    z = z.copy()
    xs, ys = z[0::s][1:-1], z[2::s][1:-1]  # stages 1..N−1 carry the constraint
    z[s + nx + 1 :: s] = np.maximum(d_sq - xs**2 - ys**2, 0.0) + 1e-3
    return z
