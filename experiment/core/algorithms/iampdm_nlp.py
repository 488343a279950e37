"""The NLP of IAMPDM (SPEC §4, the paper's eq. 3–7) and its solvers, built once per process.

The NLP is laid out stage by stage — ``[x_0, u_0, x_1, u_1, …, x_N]`` with the
continuity constraints written as ``x_{k+1} − F(x_k, u_k) = 0`` — so that FATROP
can detect the optimal-control structure; IPOPT solves the same NLP. Everything
that changes between decisions or between parameter sets (initial state,
w*_safe, d*_min, weights, references) is an NLP parameter, so one build serves
every trial and every tuning candidate.

Two forms of the safety cost (6c): ``per_stage``, a barrier w*/(x_k² + y_k² + ε) at
every stage (SPEC §4's reading), and ``paper``, the paper's single reciprocal
w*/(Σ_k x_k² + y_k² + ε) over the horizon. The paper's form couples all stages, so
a fifth state carries the running sum and the reciprocal is a terminal cost: the
structure FATROP needs survives.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..cache import cache_dir

NU = 2  # input [u (acceleration), slack of eq. 7] with one pedestrian; one slack more per pedestrian more
# parameters: x0 (unused: pinned by bounds), w*_safe, d*², w_com, w_ref_veh, w_ref_ped, v_ref_veh, v_ped_ref, c, ε,
# slack price; then w*_safe and d*² of every further pedestrian
N_PARAM = 14
SAFETY_COSTS = ("per_stage", "paper")
MAX_PEDESTRIANS = 4  # the NLP's cap: the tick budget is measured for 1 to 4 (README, bench loop --pedestrians)


def state_size(safety: str, pedestrians: int = 1) -> int:
    """[x_veh, v_veh, (y_ped, ẏ_ped) per pedestrian], and for the paper's safety cost the running
    sum of eq. (6c) per pedestrian."""
    return 2 + 2 * pedestrians + (pedestrians if safety == "paper" else 0)


def input_size(pedestrians: int = 1) -> int:
    """[u, a slack of eq. (7) per pedestrian]."""
    return 1 + pedestrians


def param_size(pedestrians: int = 1) -> int:
    return N_PARAM + 2 * (pedestrians - 1)


def _smooth_floor(v: ca.SX, floor: float) -> ca.SX:
    """≈ max(v, floor), smooth: the solver needs derivatives where the car stops."""
    return 0.5 * (v + ca.sqrt(v * v + 4 * floor * floor))


def _sigmoid(a: ca.SX) -> ca.SX:
    return 0.5 * (1 + ca.tanh(0.5 * a))  # 1/(1+exp(−a)) without overflow in exp or its derivative


def nlp(
    horizon: int, dt: float, v_floor: float, safety: str = "per_stage", pedestrians: int = 1
) -> tuple[dict[str, ca.SX], list[bool]]:
    """The NLP of eq. (3)–(7), stage by stage, with every setting an NLP parameter.

    With several pedestrians each has the model of eq. (1)–(2), the distance constraint of
    eq. (7) with its own slack and the safety cost of eq. (6c), each scaled by its own
    intention (eq. 8–9); with one, the expressions are the single pedestrian's, term for term."""
    n, m, nx = horizon, pedestrians, state_size(safety, pedestrians)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", input_size(m))
    p = ca.SX.sym("p", param_size(m))
    w_com, w_ref_veh, w_ref_ped = p[6], p[7], p[8]
    v_ref_veh, v_ped_ref, c, eps, rho = p[9], p[10], p[11], p[12], p[13]
    w_safe = [p[4], *(p[N_PARAM + 2 * i] for i in range(m - 1))]
    d_min_sq = [p[5], *(p[N_PARAM + 2 * i + 1] for i in range(m - 1))]
    ped = [2 + 2 * i for i in range(m)]  # where each pedestrian's y_ped sits in the state
    total = [2 + 2 * m + i for i in range(m)]  # ... and, for the paper's safety cost, its running sum

    # eq. (4) in the distance convention, with the pedestrian model eq. (1)–(2) as ẏ⁺
    floor = _smooth_floor(x[1], v_floor)
    x_next = x[0] - dt * x[1] - 0.5 * dt * dt * u[0]
    rows, y_next = [x_next, x[1] + dt * u[0]], []
    for i in ped:
        y_next.append(x[i] - dt * x[i + 1])
        rows += [y_next[-1], v_ped_ref * _sigmoid(x[0] / floor - x[i] / v_ped_ref - c)]
    if safety == "paper":  # the paper's eq. (6c): Σ_k x_k² + y_k² over the predicted stages
        rows += [x[s] + x_next**2 + y**2 for s, y in zip(total, y_next, strict=True)]
    dyn = ca.Function("F", [x, u, p], [ca.vertcat(*rows)])

    xs = [ca.SX.sym(f"x{k}", nx) for k in range(n + 1)]
    us = [ca.SX.sym(f"u{k}", input_size(m)) for k in range(n)]
    z, g, eq = [], [], []
    cost = ca.SX(0)
    for k in range(n):
        z += [xs[k], us[k]]  # x_0 is pinned by its bounds (lbx = ubx = the measured state)
        g.append(xs[k + 1] - dyn(xs[k], us[k], p))
        eq += [True] * nx
        if k > 0:
            # eq. (7) softened: d*² ≤ x_veh² + y_ped² + slack, slack ≥ 0 priced by rho
            for j, i in enumerate(ped):
                g.append(xs[k][0] ** 2 + xs[k][i] ** 2 + us[k][1 + j] - d_min_sq[j])
                eq.append(False)
        xn = xs[k + 1]
        effort = w_com * us[k][0] ** 2
        for j in range(m):
            effort = effort + rho * us[k][1 + j] + 1e-3 * us[k][1 + j] ** 2
        cost += effort
        track = w_ref_veh * (xn[1] - v_ref_veh) ** 2
        for i in ped:
            track = track + w_ref_ped * (xn[i + 1] - v_ped_ref) ** 2  # eq. (6b)
        cost += track
        if safety != "paper":
            for j, i in enumerate(ped):
                cost += w_safe[j] / (xn[0] ** 2 + xn[i] ** 2 + eps)  # eq. (6c), a barrier per stage
    if safety == "paper":
        for j, s in enumerate(total):
            cost += w_safe[j] / (xs[n][s] + eps)  # eq. (6c) as the paper writes it
    z.append(xs[n])
    return {"x": ca.vertcat(*z), "f": cost, "g": ca.vertcat(*g), "p": p}, eq


def _options(solver: str, eq: list[bool], max_iter: int, tol: float, mu_init: float) -> dict[str, Any]:
    common = {"print_time": False, "record_time": True, "error_on_fail": False}
    if solver == "fatrop":  # FATROP takes no warm-start switch: it always starts from x0
        return {
            **common,
            "structure_detection": "auto",
            "equality": eq,
            "fatrop": {"print_level": 0, "max_iter": max_iter, "mu_init": mu_init, "bound_push": 1e-6, "tol": tol},
        }
    return {
        **common,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "max_iter": max_iter,
            "tol": tol,
            "warm_start_init_point": "yes",
            "mu_init": mu_init,
            "warm_start_bound_push": 1e-6,
            "warm_start_mult_bound_push": 1e-6,
            "linear_solver": "mumps",
        },
    }


def _compile(solver_fn: ca.Function) -> Path | None:
    """C code of the NLP's functions compiled once per machine, keyed by its hash.

    Generated code evaluates the NLP several times faster than CasADi's virtual
    machine. Written to a temporary name and renamed, so concurrent processes
    never load a half-written library; None when no C compiler is available."""
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)  # CasADi writes the file by bare name
            solver_fn.generate_dependencies("iampdm_nlp.c")
        finally:
            os.chdir(cwd)
        source = Path(tmp, "iampdm_nlp.c").read_bytes()
        lib = cache_dir() / f"iampdm_{hashlib.sha256(source).hexdigest()[:16]}.so"
        if lib.exists():
            return lib
        cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
        if cc is None:
            return None
        part = lib.with_suffix(f".{os.getpid()}.part")
        done = subprocess.run(
            [cc, "-O2", "-shared", "-fPIC", str(Path(tmp, "iampdm_nlp.c")), "-o", str(part)], capture_output=True
        )
        if done.returncode != 0:
            part.unlink(missing_ok=True)
            return None
        os.replace(part, lib)
        return lib


@functools.lru_cache(maxsize=16)
def build_solver(
    horizon: int,
    dt: float,
    solver: str,
    max_iter: int,
    tol: float,
    mu_init: float,
    compiled: bool = True,
    v_floor: float = 0.1,
    safety: str = "per_stage",
    copy: int = 0,
    pedestrians: int = 1,
) -> tuple[ca.Function, np.ndarray, bool]:
    """The NLP solver for one horizon, step, safety cost and number of pedestrians, built once
    per process (``copy`` numbers separate instances of the same solver, one per thread).

    Returns (solver, equality flags of g, whether the NLP runs compiled)."""
    problem, eq = nlp(horizon, dt, v_floor, safety, pedestrians)
    opts = _options(solver, eq, max_iter, tol, mu_init)
    plain = ca.nlpsol("iampdm", solver, problem, {**opts, "expand": True})
    lib = _compile(plain) if compiled else None
    if lib is None:
        return plain, np.array(eq), False
    return ca.nlpsol("iampdm", solver, str(lib), opts), np.array(eq), True


@functools.lru_cache(maxsize=8)
def objective(
    horizon: int, dt: float, v_floor: float = 0.1, safety: str = "per_stage", pedestrians: int = 1
) -> ca.Function:
    """The cost J of eq. (5)–(6) as a function of (z, p), to price an initial guess."""
    problem, _ = nlp(horizon, dt, v_floor, safety, pedestrians)
    return ca.Function("J", [problem["x"], problem["p"]], [problem["f"]])


def bounds(
    horizon: int, nx: int, v_max: float, a_min: float, a_max: float, pedestrians: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of z: speed in [0, v_max], acceleration in [a_min, a_max], slacks ≥ 0 (none at stage 0)."""
    m = pedestrians
    stage_lo = [-np.inf, 0.0, *([-np.inf] * (nx - 2)), a_min, *([0.0] * m)]
    stage_hi = [np.inf, v_max, *([np.inf] * (nx - 2)), a_max, *([np.inf] * m)]
    lbx = np.array(stage_lo * horizon + stage_lo[:nx])
    ubx = np.array(stage_hi * horizon + stage_hi[:nx])
    ubx[nx + 1 : nx + 1 + m] = 0.0  # no slack at stage 0 (no distance constraint there)
    return lbx, ubx
