"""Objective metrics of one trial (SPEC §7, the paper's §4.5): T_end, TTC_avg, DST_avg."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .scene import Geometry

KAPPA = 0.05  # [m/s] κ, speed floor of TTC
T_SAFE = 1.0  # [s] t_safe of DST
METRICS = ("T_end", "TTC_avg", "DST_avg")  # the paper's three, in its order: every table, column and message
TICK_COLUMNS = ("t", "x_veh", "v_veh", "y_ped", "v_ped")  # the tick fields they are computed from


def ttc(x_veh: float, v_veh: float, y_ped: float, kappa: float = KAPPA) -> float:
    """TTC(t) = (|x_veh| + |y_ped|) / max(v_veh, κ) [s]."""
    return (abs(x_veh) + abs(y_ped)) / (kappa if kappa > v_veh else v_veh)  # max(v_veh, κ), called every tick


def dst(x_veh: float, v_veh: float, y_ped: float, v_ped: float, t_safe: float = T_SAFE) -> float:
    """DST(t) = ½ (v_ped² + v_veh²) / (|x_veh| + |y_ped| + v_veh·t_safe) [m/s²]."""
    den = abs(x_veh) + abs(y_ped) + v_veh * t_safe
    return 0.5 * (v_ped * v_ped + v_veh * v_veh) / den if den > 0 else math.inf


def t_end(t: np.ndarray, x_veh: np.ndarray, y_ped: np.ndarray, g: Geometry) -> float:
    """First time the vehicle's rear or the pedestrian has left the collision zone [s].

    Interpolated linearly between ticks, so that the value does not depend on the
    tick rate; NaN if neither agent leaves it."""
    best = math.nan
    for s, limit in ((x_veh, g.vehicle_clear), (y_ped, -g.kerb)):
        hit = np.flatnonzero(s < limit)
        if hit.size == 0:
            continue
        k = int(hit[0])
        tk = float(t[k])
        if k > 0 and s[k - 1] != s[k]:
            frac = (s[k - 1] - limit) / (s[k - 1] - s[k])
            tk = float(t[k - 1] + frac * (t[k] - t[k - 1]))
        best = tk if math.isnan(best) else min(best, tk)
    return best


def pedestrian_first(x_veh: Sequence[float] | np.ndarray, y_ped: Sequence[float] | np.ndarray, g: Geometry) -> bool:
    """Whether the pedestrian crossed before the vehicle: reached the far kerb before the
    vehicle's rear left the collision zone (or the vehicle never did)."""
    x, y = np.asarray(x_veh), np.asarray(y_ped)
    crossed, passed = y < -g.kerb, x < g.vehicle_clear
    return bool(crossed.any() and (not passed.any() or np.argmax(crossed) < np.argmax(passed)))


def trial_metrics(
    t: Sequence[float],
    x_veh: Sequence[float],
    v_veh: Sequence[float],
    y_ped: Sequence[float],
    v_ped: Sequence[float],
    g: Geometry | None = None,
    kappa: float = KAPPA,
    t_safe: float = T_SAFE,
) -> dict[str, float]:
    """T_end, TTC_avg and DST_avg of one trial's ticks (NaN where undefined).

    TTC_avg and DST_avg are the means of the per-tick values over t0 ≤ t ≤ T_end."""
    g = g or Geometry()
    tt, x, v, y, vp = (np.asarray(a, dtype=float) for a in (t, x_veh, v_veh, y_ped, v_ped))
    if not (tt.size == x.size == v.size == y.size == vp.size):
        raise ValueError("metrics: all columns must have the same length")
    if tt.size == 0:
        return dict.fromkeys(METRICS, math.nan)
    te = t_end(tt, x, y, g)
    if math.isnan(te):
        return dict.fromkeys(METRICS, math.nan)
    sel = (tt >= tt[0]) & (tt <= te + 1e-12)
    d = np.abs(x[sel]) + np.abs(y[sel])
    ttc_avg = float(np.mean(d / np.maximum(v[sel], kappa)))
    dst_avg = float(np.mean(0.5 * (vp[sel] ** 2 + v[sel] ** 2) / (d + v[sel] * t_safe)))
    return {"T_end": te - float(tt[0]), "TTC_avg": ttc_avg, "DST_avg": dst_avg}


def metrics_of_ticks(ticks: Sequence[Any] | Mapping[str, Any], g: Geometry | None = None) -> dict[str, float]:
    """:func:`trial_metrics` of a trial's ticks: its tick records (anything with ``t``, ``x_veh``,
    ``v_veh``, ``y_ped`` and ``v_ped``), or its columns by name (a dict, a data frame).

    The one way from ticks to metrics: the loop node's, the session's, replay's and the
    commands' metrics of one trial are the same numbers."""
    if isinstance(ticks, Sequence):
        t, x, v, y, vp = ([getattr(r, f) for r in ticks] for f in TICK_COLUMNS)
    else:  # columns by name
        t, x, v, y, vp = (ticks[f] for f in TICK_COLUMNS)
    return trial_metrics(t, x, v, y, vp, g)


def group_metrics(
    t: Sequence[float],
    x_veh: Sequence[float],
    v_veh: Sequence[float],
    y_peds: Sequence[Sequence[float]],
    v_peds: Sequence[Sequence[float]],
    g: Geometry | None = None,
) -> dict[str, Any]:
    """Several pedestrians' trial (issue 25): each one's T_end, TTC_avg and DST_avg with the
    vehicle (``pedestrians``, in the loop's order), and the group's — T_end when the last of
    their interactions ends (the largest), TTC_avg the closest (the smallest), DST_avg the
    hardest (the largest); NaN where a pedestrian's is undefined is left out of the group's."""
    each = [trial_metrics(t, x_veh, v_veh, y, v, g) for y, v in zip(y_peds, v_peds, strict=True)]

    def over(name: str, pick: Any) -> float:
        values = [m[name] for m in each if not math.isnan(m[name])]
        return float(pick(values)) if values else math.nan

    return {
        "T_end": over("T_end", max),
        "TTC_avg": over("TTC_avg", min),
        "DST_avg": over("DST_avg", max),
        "pedestrians": each,
    }


# DST as the paper's text may be read (issue 24's sensitivity analysis; SPEC §7 is the first):
# each the mean over its window of its per-tick value. "minus": the safety time as a distance the
# vehicle must keep (Westhofen et al. 2023, after Hupfer 1997), over the ticks it can (positive
# distance), each capped at 1 g; "near_zone": SPEC's, from the pedestrian entering the near zone;
# "no_half": SPEC's without the ½; "vehicle": the vehicle's own, ½ v_veh² / (|x_veh| + v_veh·t_safe);
# "signed": x_veh + y_ped as printed (no |·|), over the ticks of a positive sum, capped at 1 g;
# "kmh": the speeds in km/h, the distances in m (a unit slip a lab's code could make).
DST_READINGS = ("spec", "minus", "near_zone", "no_half", "vehicle", "signed", "kmh")
G = 9.81  # [m/s²] the "minus" reading's cap


def _capped_mean(energy: np.ndarray, distance: np.ndarray) -> float:
    """The mean of energy / distance, capped at 1 g, over the ticks of a positive distance."""
    keep = distance > 0
    return float(np.mean(np.minimum(energy[keep] / distance[keep], G))) if keep.any() else math.nan


def dst_readings(
    t: Sequence[float],
    x_veh: Sequence[float],
    v_veh: Sequence[float],
    y_ped: Sequence[float],
    v_ped: Sequence[float],
    g: Geometry | None = None,
    t_safe: float = T_SAFE,
) -> dict[str, float]:
    """DST_avg of one trial's ticks in each of :data:`DST_READINGS` (NaN where undefined)."""
    g = g or Geometry()
    tt, x, v, y, vp = (np.asarray(a, dtype=float) for a in (t, x_veh, v_veh, y_ped, v_ped))
    te = t_end(tt, x, y, g) if tt.size else math.nan
    if math.isnan(te):
        return dict.fromkeys(DST_READINGS, math.nan)
    sel = tt <= te + 1e-12
    x, v, y, vp = x[sel], v[sel], y[sel], vp[sel]
    d, energy = np.abs(x) + np.abs(y), 0.5 * (vp**2 + v**2)
    spec = energy / (d + v * t_safe)
    room = d - v * t_safe
    near = y <= g.near_limit
    signed = x + y + v * t_safe
    kmh = 0.5 * 3.6**2 * (vp**2 + v**2) / (d + 3.6 * v * t_safe)
    return {
        "spec": float(np.mean(spec)),
        "minus": _capped_mean(energy, room),
        "near_zone": float(np.mean(spec[np.argmax(near) :])) if near.any() else math.nan,
        "no_half": float(np.mean(2 * spec)),
        "vehicle": float(np.mean(np.where(v > 0, 0.5 * v**2 / (np.abs(x) + v * t_safe + 1e-9), 0.0))),
        "signed": _capped_mean(energy, signed),
        "kmh": float(np.mean(kmh)),
    }
