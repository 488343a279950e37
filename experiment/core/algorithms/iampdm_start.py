"""Where an IAMPDM solve (:mod:`.iampdm`) starts: a homotopy class's initial guess — the
vehicle braking to rest before the d*_min disc (yield) or going towards v_ref — rolled out
through the prediction model, or the last plan and its multipliers shifted one stage (a
warm start); either way with each slack started at the start's violation of eq. (7).

``z`` is laid out as the NLP's decision vector (:mod:`.iampdm_nlp`): stage k's state
(nx values) then its input (NU values), for k = 0..N−1, then the last state."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..pedestrian import crossing_speed
from .base import track_speed
from .iampdm_nlp import input_size

if TYPE_CHECKING:
    from .iampdm_params import IampdmParams

V_FLOOR = 0.1  # [m/s] the speed floor of eq. (2) inside the NLP


def rollout(
    prm: IampdmParams, nx: int, x0: np.ndarray, accel: float | Sequence[float], pedestrians: int = 1
) -> np.ndarray:
    """An initial guess: the vehicle under constant acceleration (or one per stage: ``accel``
    a sequence), stopping at rest, never reversing; each pedestrian as the model of eq. (1)–(2)
    predicts them."""
    n, dt, m = prm.horizon, prm.dt, pedestrians
    s = nx + input_size(m)
    z = np.zeros(n * s + nx)
    xv, v = float(x0[0]), float(x0[1])
    ys, yds = [float(c) for c in x0[2 : 2 + 2 * m : 2]], [float(c) for c in x0[3 : 3 + 2 * m : 2]]
    totals = [0.0] * m
    paper = nx > 2 + 2 * m
    per_stage = [float(a) for a in accel] if isinstance(accel, Sequence) else None
    held = 0.0 if isinstance(accel, Sequence) else float(accel)
    for k in range(n + 1):
        z[k * s : k * s + 2] = (xv, v)
        z[k * s + 2 : k * s + 2 + 2 * m : 2], z[k * s + 3 : k * s + 3 + 2 * m : 2] = ys, yds
        if paper:
            z[k * s + 2 + 2 * m : k * s + nx] = totals
        wanted = per_stage[min(k, len(per_stage) - 1)] if per_stage is not None else held
        a = min(max(wanted, -v / dt), (prm.v_max - v) / dt)  # the speed stays in [0, v_max]
        if k < n:
            z[k * s + nx] = a
        floor = 0.5 * (v + math.sqrt(v * v + 4 * V_FLOOR * V_FLOOR))  # as the NLP's smooth floor
        speeds = [crossing_speed(xv / floor - y / prm.v_ped_ref, prm.v_ped_ref, prm.c) for y in ys]
        xv, v = xv - v * dt - 0.5 * dt * dt * a, v + dt * a
        ys, yds = [y - yd * dt for y, yd in zip(ys, yds, strict=True)], speeds
        totals = [tot + xv * xv + y * y for tot, y in zip(totals, ys, strict=True)]
    return z


def braking(prm: IampdmParams, x0: np.ndarray, d_min: float | Sequence[float]) -> float:
    """The yielding guess: constant deceleration to rest 1 m outside the d*_min disc (of every
    pedestrian: ``d_min`` one per pedestrian)."""
    x, v = float(x0[0]), float(x0[1])
    ds: Sequence[float] = d_min if isinstance(d_min, Sequence) else (d_min,)
    stop = max(np.sqrt(max(d * d - float(x0[2 + 2 * i]) ** 2, 0.0)) for i, d in enumerate(ds)) + 1.0
    if x <= stop:
        return prm.a_min
    return max(-v * v / (2 * (x - stop)), prm.a_min)


def going(prm: IampdmParams, x0: np.ndarray) -> float:
    """The going guess: the velocity controller's acceleration towards v_ref, held."""
    return track_speed(float(x0[1]), prm.v_ref_veh, prm.speed_gain, 0.0, prm.a_max)


def shifted(z: np.ndarray, nx: int, x0: np.ndarray, pedestrians: int = 1) -> np.ndarray:
    """The last solution shifted one stage (the last stage repeated), starting at x0."""
    s = nx + input_size(pedestrians)
    z = np.concatenate([z[s:], z[-s:]])
    z[:nx] = x0
    return z


def shifted_multipliers(
    lam_g: np.ndarray, lam_x: np.ndarray, nx: int, pedestrians: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """g is laid out [gap_0(nx), (gap_k(nx), dist_k(one per pedestrian)) for k = 1..N−1]; stage k
    of the new problem takes stage k+1 of the old one, and the last stage is repeated."""
    m = pedestrians
    s = nx + input_size(m)
    g = np.concatenate([lam_g[nx : 2 * nx], lam_g[2 * nx + m :], lam_g[-(nx + m) :]])
    return g, np.concatenate([lam_x[s:], lam_x[-s:]])


def with_slack(z: np.ndarray, nx: int, d_sq: float | Sequence[float], pedestrians: int = 1) -> np.ndarray:
    """Start each slack at the violation of the guess: an interior point that is
    already feasible converges in far fewer iterations when d*_min jumps."""
    s = nx + input_size(pedestrians)
    z = z.copy()
    xs = z[0::s][1:-1]  # stages 1..N−1 carry the constraint
    for i, d in enumerate(d_sq if isinstance(d_sq, Sequence) else (d_sq,)):
        ys = z[2 + 2 * i :: s][1:-1]
        z[s + nx + 1 + i :: s] = np.maximum(d - xs**2 - ys**2, 0.0) + 1e-3
    return z
