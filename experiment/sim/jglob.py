"""J_glob of the paper's eq. (11)–(12) (SPEC §9) for one closed-loop trial, and the trial
that the tuning evaluates.

    J_glob = ∫_{t0}^{T_end} k1·t + k2·a_veh(t)² − k3·|d_min| + k4 / TTC_MPC(t) dt

[decision] Reading of the terms, which the paper does not define further:
- a_veh(t) is the vehicle's acceleration at t (the paper's |a²_max,veh(t)|: its square);
- d_min is the smallest distance between the vehicle and the pedestrian over the trial,
  √(x_veh² + y_ped²) as in eq. (7); a constant, so its integral is d_min·(T_end − t0);
- TTC_MPC is eq. (2) with the model's v_ped_ref and v_veh floored at 0.1 m/s (SPEC §3);
  the reciprocal of its magnitude, floored at 0.1 s, keeps the integrand finite when
  both would arrive together;
- a trial in which nobody leaves the collision zone (no T_end, a deadlock until the
  timeout) is integrated to its end, so that waiting is paid for.

Every term is returned apart, so that a report can say which one moved.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.loop import trial_from_request
from ..core.people import make_person, simulate
from ..core.scene import Geometry, pedestrian_in_collision_zone, vehicle_in_collision_zone

V_FLOOR = 0.1  # [m/s] SPEC §3
TTC_FLOOR = 0.1  # [s]
V_PED_REF = 1.4  # [m/s] the pedestrian model's reference speed (SPEC §3 default)
TERMS = ("time", "accel", "distance", "ttc")  # ∫t dt [s²], ∫a² dt [m²/s³], d_min·T [m·s], ∫1/|TTC| dt [1]


def j_glob(t, x_veh, v_veh, a_veh, y_ped, t_end: float, k, rate: float, v_ped_ref: float = V_PED_REF) -> dict:
    """J_glob and its four integrals over t0 ≤ t ≤ T_end (the whole trial without T_end)."""
    t, x, v, a, y = (np.asarray(c, dtype=float) for c in (t, x_veh, v_veh, a_veh, y_ped))
    sel = t <= t_end + 1e-12 if math.isfinite(t_end) else np.ones(t.size, bool)
    t, x, v, a, y = t[sel], x[sel], v[sel], a[sel], y[sel]
    dt = 1.0 / rate
    span = (t_end if math.isfinite(t_end) else t[-1] + dt) - t[0]
    ttc_mpc = x / np.maximum(v, V_FLOOR) - y / v_ped_ref  # eq. (2)
    terms = {
        "time": float(np.sum(t - t[0]) * dt),
        "accel": float(np.sum(a * a) * dt),
        "distance": float(np.min(np.hypot(x, y)) * span),
        "ttc": float(np.sum(1.0 / np.maximum(np.abs(ttc_mpc), TTC_FLOOR)) * dt),
    }
    k1, k2, k3, k4 = k
    value = k1 * terms["time"] + k2 * terms["accel"] - k3 * terms["distance"] + k4 * terms["ttc"]
    return {"J": value, **terms}


def evaluate(
    algorithm: str,
    parameters: dict,
    scenario: str,
    seed: int,
    k,
    geometry: dict | None = None,
    trial: dict | None = None,
) -> dict[str, Any]:
    """One closed-loop trial of ``algorithm`` with ``parameters`` and the simulated person
    ``seed`` behaving as in ``scenario``: J_glob, its terms, the three metrics and safety."""
    request = {"algorithm": algorithm, "parameters": parameters, "geometry": geometry or {}, "trial": trial or {}}
    tr, _ = trial_from_request(request)
    g: Geometry = tr.geometry
    recs, result = simulate(tr, make_person(scenario, seed, g))
    fields = ("t", "x_veh", "v_veh", "a_veh", "y_ped")
    cols: dict[str, Any] = {f: np.array([getattr(r, f) for r in recs]) for f in fields}  # arrays, read as sequences
    m = result.metrics
    v_ped_ref = float(parameters.get("v_ped_ref", V_PED_REF))
    j = j_glob(cols["t"], cols["x_veh"], cols["v_veh"], cols["a_veh"], cols["y_ped"], m["T_end"], k, tr.rate, v_ped_ref)
    conflict = sum(
        vehicle_in_collision_zone(x, g) and pedestrian_in_collision_zone(y, g)
        for x, y in zip(cols["x_veh"], cols["y_ped"])
    )
    return {
        **j,
        **m,
        "scenario": scenario,
        "conflict_ticks": int(conflict),
        "unresolved": not math.isfinite(m["T_end"]),
        "fallbacks": sum(r.decided and r.fallback for r in recs),
        "end": result.end,
    }
