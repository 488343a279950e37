"""IAMPDM: interaction-aware model predictive decision-making (SPEC §4, the paper's
eq. 3–10 and Algorithm 1), a CasADi NLP built once per process and warm-started.

The NLP is laid out stage by stage — ``[x_0, u_0, x_1, u_1, …, x_N]`` with the
continuity constraints written as ``x_{k+1} − F(x_k, u_k) = 0`` — so that FATROP
can detect the optimal-control structure; IPOPT solves the same NLP. Everything
that changes between decisions or between parameter sets (initial state,
w*_safe, d*_min, weights, references) is an NLP parameter, so one build serves
every trial and every tuning candidate.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import casadi as ca
import numpy as np

from ..params import param
from ..pedestrian import Discount, discounted_intention
from ..scene import Zone
from .base import Decision, Observation, track_speed

NX, NU = 4, 2  # state [x_veh, v_veh, y_ped, ẏ_ped]; input [u (acceleration), slack of eq. 7]
# parameters: x0 (unused: pinned by bounds), w*_safe, d*², w_com, w_ref_veh, w_ref_ped, v_ref_veh, v_ped_ref, c, ε,
# slack price
N_PARAM = 14


@dataclass(frozen=True)
class IampdmParams:
    """θ of the paper plus the solver settings (SPEC §4 defaults)."""

    w_safe: float = param(100.0, lo=0.0, hi=1e6)
    w_com: float = param(1.0, lo=0.0, hi=1e4)
    w_ref_ped: float = param(1.0, lo=0.0, hi=1e4)
    w_ref_veh: float = param(1.0, lo=0.0, hi=1e4)
    d_min: float = param(5.0, lo=0.0, hi=50.0, unit="m")
    k_d: float = param(1.0, lo=0.0, hi=100.0, unit="1/s")
    v_max: float = param(13.9, lo=0.1, hi=40.0, unit="m/s")
    a_min: float = param(-4.0, lo=-10.0, hi=-0.5, unit="m/s²")  # braking is negative
    a_max: float = param(2.0, lo=0.0, hi=5.0, unit="m/s²")
    v_ref_veh: float = param(8.33, lo=0.0, hi=40.0, unit="m/s")
    v_ped_ref: float = param(1.4, lo=0.1, hi=5.0, unit="m/s")
    c: float = param(1.0, lo=-20.0, hi=20.0, unit="s")
    horizon: int = param(30, lo=5, hi=100)  # N
    dt: float = param(0.1, lo=0.02, hi=0.5, unit="s")  # Δt, also the decision period
    safe_eps: float = param(0.1, lo=1e-6, hi=100.0, unit="m²")  # ε of the safety cost
    slack_weight: float = param(1000.0, lo=0.0, hi=1e8)  # L1 price of violating d*_min
    intention_tolerance: float = param(0.05, lo=0.0, hi=1.0)
    speed_gain: float = param(0.5, lo=0.01, hi=10.0, unit="1/s")  # velocity control
    solver: str = param("fatrop", choices=("fatrop", "ipopt"))
    max_iter: int = param(20, lo=1, hi=3000)  # bounds the warm solve by iterations (deterministic)
    restart_max_iter: int = param(12, lo=1, hi=3000)  # ... and the restart from a braking guess
    tol: float = param(1e-4, lo=1e-10, hi=1e-1)  # solver convergence tolerance
    compiled: bool = param(True)  # evaluate the NLP from generated C (needs a C compiler once)
    fallback_plan_steps: int = param(10, lo=0, hi=100)  # decisions the last plan may stand in
    fallback_decel: float = param(-2.5, lo=-10.0, hi=-0.5, unit="m/s²")
    fallback_jerk: float = param(1.5, lo=0.1, hi=50.0, unit="m/s³")


SLACK_TOL = 1e-3  # [m²] a plan leaning on the slack this much is checked against stopping


class _Solution(NamedTuple):
    ok: bool
    z: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    cost: float
    slack: float  # [m²] total violation of eq. (7)
    ms: float
    iterations: int
    status: str


@dataclass(frozen=True)
class MpcMemory:
    """Between decisions: the discount, the warm start and the last good plan."""

    discount: Discount = Discount()
    z: np.ndarray | None = None  # last primal solution, for the shifted warm start
    lam_g: np.ndarray | None = None
    lam_x: np.ndarray | None = None
    plan: tuple[float, ...] = ()  # accelerations of the last successful plan
    plan_age: int = 0  # decisions since that plan was made
    accel: float = 0.0  # last commanded acceleration (for the jerk-limited fallback)


def _smooth_floor(v, floor):
    """≈ max(v, floor), smooth: the solver needs derivatives where the car stops."""
    return 0.5 * (v + ca.sqrt(v * v + 4 * floor * floor))


def _sigmoid(a):
    return 0.5 * (1 + ca.tanh(0.5 * a))  # 1/(1+exp(−a)) without overflow in exp or its derivative


def _nlp(horizon: int, dt: float, v_floor: float) -> tuple[dict, list[bool]]:
    """The NLP of eq. (3)–(7), stage by stage, with every setting an NLP parameter."""
    n = horizon
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    p = ca.SX.sym("p", N_PARAM)
    w_safe, d_min_sq, w_com, w_ref_veh, w_ref_ped = p[4], p[5], p[6], p[7], p[8]
    v_ref_veh, v_ped_ref, c, eps, rho = p[9], p[10], p[11], p[12], p[13]

    # eq. (4) in the distance convention, with the pedestrian model eq. (1)–(2) as ẏ⁺
    ttc = x[0] / _smooth_floor(x[1], v_floor) - x[2] / v_ped_ref
    f_next = ca.vertcat(
        x[0] - dt * x[1] - 0.5 * dt * dt * u[0],
        x[1] + dt * u[0],
        x[2] - dt * x[3],
        v_ped_ref * _sigmoid(ttc - c),
    )
    dyn = ca.Function("F", [x, u, p], [f_next])

    xs = [ca.SX.sym(f"x{k}", NX) for k in range(n + 1)]
    us = [ca.SX.sym(f"u{k}", NU) for k in range(n)]
    z, g, eq = [], [], []
    cost = ca.SX(0)
    for k in range(n):
        z += [xs[k], us[k]]  # x_0 is pinned by its bounds (lbx = ubx = the measured state)
        g.append(xs[k + 1] - dyn(xs[k], us[k], p))
        eq += [True] * NX
        if k > 0:
            # eq. (7) softened: d*² ≤ x_veh² + y_ped² + slack, slack ≥ 0 priced by rho
            g.append(xs[k][0] ** 2 + xs[k][2] ** 2 + us[k][1] - d_min_sq)
            eq.append(False)
        xn = xs[k + 1]
        cost += w_com * us[k][0] ** 2 + rho * us[k][1] + 1e-3 * us[k][1] ** 2
        cost += w_ref_veh * (xn[1] - v_ref_veh) ** 2 + w_ref_ped * (xn[3] - v_ped_ref) ** 2  # eq. (6b)
        cost += w_safe / (xn[0] ** 2 + xn[2] ** 2 + eps)  # eq. (6c)
    z.append(xs[n])
    return {"x": ca.vertcat(*z), "f": cost, "g": ca.vertcat(*g), "p": p}, eq


def _options(solver: str, eq: list[bool], max_iter: int, tol: float, mu_init: float) -> dict:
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


def cache_dir() -> Path:
    """Where compiled NLPs are kept between processes ($HIL_CACHE, else ~/.cache)."""
    root = os.environ.get("HIL_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "hil-experiment")
    return Path(root)


def _compile(solver_fn) -> Path | None:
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
        lib.parent.mkdir(parents=True, exist_ok=True)
        part = lib.with_suffix(f".{os.getpid()}.part")
        done = subprocess.run(
            [cc, "-O2", "-shared", "-fPIC", str(Path(tmp, "iampdm_nlp.c")), "-o", str(part)], capture_output=True
        )
        if done.returncode != 0:
            part.unlink(missing_ok=True)
            return None
        os.replace(part, lib)
        return lib


@functools.lru_cache(maxsize=8)
def build_solver(
    horizon: int,
    dt: float,
    solver: str,
    max_iter: int,
    tol: float,
    mu_init: float,
    compiled: bool = True,
    v_floor: float = 0.1,
):
    """The NLP solver for one horizon and step, built once per process.

    Returns (solver, equality flags of g, whether the NLP runs compiled)."""
    nlp, eq = _nlp(horizon, dt, v_floor)
    opts = _options(solver, eq, max_iter, tol, mu_init)
    plain = ca.nlpsol("iampdm", solver, nlp, {**opts, "expand": True})
    lib = _compile(plain) if compiled else None
    if lib is None:
        return plain, np.array(eq), False
    return ca.nlpsol("iampdm", solver, str(lib), opts), np.array(eq), True


def build_key(prm: IampdmParams) -> tuple[tuple[str, object], ...]:
    """The settings a solver build depends on (the arguments of :class:`Iampdm`'s two
    ``build_solver`` calls): parameter sets that agree on them share one build."""
    names = ("horizon", "dt", "solver", "max_iter", "restart_max_iter", "tol", "compiled")
    return tuple((n, getattr(prm, n)) for n in names)


def _bounds(prm: IampdmParams) -> tuple[np.ndarray, np.ndarray]:
    n = prm.horizon
    stage_lo = [-np.inf, 0.0, -np.inf, -np.inf, prm.a_min, 0.0]
    stage_hi = [np.inf, prm.v_max, np.inf, np.inf, prm.a_max, np.inf]
    lbx = np.array(stage_lo * n + stage_lo[:NX])
    ubx = np.array(stage_hi * n + stage_hi[:NX])
    ubx[NX + 1] = 0.0  # no slack at stage 0 (no distance constraint there)
    return lbx, ubx


class Iampdm:
    """IAMPDM behind the :class:`~experiment.algorithms.base.Algorithm` interface."""

    name = "iampdm"

    def __init__(self, params: IampdmParams | None = None):
        self.params = params or IampdmParams()
        prm = self.params
        self.period = prm.dt
        # warm starts sit near the optimum: a small initial barrier; cold guesses need a large one
        self._warm, eq, self.compiled = build_solver(
            prm.horizon, prm.dt, prm.solver, prm.max_iter, prm.tol, 1e-3, prm.compiled
        )
        self._cold, _, _ = build_solver(
            prm.horizon, prm.dt, prm.solver, prm.restart_max_iter, prm.tol, 1e-1, prm.compiled
        )
        self._lbg = np.zeros(eq.size)
        self._ubg = np.where(eq, 0.0, np.inf)
        self._lbx, self._ubx = _bounds(prm)
        self._stride = NX + NU

    def initial_memory(self) -> MpcMemory:
        return MpcMemory()

    def decide(self, memory: MpcMemory, obs: Observation) -> tuple[MpcMemory, Decision]:
        prm = self.params
        discount, i_star = discounted_intention(
            memory.discount, obs.t, obs.intention, obs.still_since, obs.zone, prm.k_d, prm.intention_tolerance
        )
        if obs.ped_passed or obs.veh_passed:  # Algorithm 1, first branch
            a = track_speed(obs.v_veh, prm.v_ref_veh, prm.speed_gain, prm.a_min, prm.a_max)
            return (MpcMemory(discount=discount, accel=a), Decision(a, "velocity_control", intention_star=i_star))
        # eq. (8)–(9): intention scales the safety weight and distance outside the CZ
        scale = 1.0 if obs.zone == Zone.CROSSING else i_star
        x0 = np.array([obs.x_veh, obs.v_veh, obs.y_ped, obs.v_ped])
        p = np.array(
            [
                *x0,
                prm.w_safe * scale,
                (prm.d_min * scale) ** 2,
                prm.w_com,
                prm.w_ref_veh,
                prm.w_ref_ped,
                prm.v_ref_veh,
                prm.v_ped_ref,
                prm.c,
                prm.safe_eps,
                prm.slack_weight,
            ]
        )
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lbx[:NX] = ubx[:NX] = x0
        d_sq = p[5]
        z0, lam_g0, lam_x0 = self._warm_start(memory, x0)
        warm = best = self._solve(self._warm, self._with_slack(z0, d_sq), lam_g0, lam_x0, p, lbx, ubx)
        solve_ms, iters, status = best.ms, best.iterations, "mpc"
        if not best.ok or best.slack > SLACK_TOL:
            # The distance constraint splits the plans into "yield" and "go through"; a warm
            # start from "go" stays there even when stopping is feasible and far cheaper.
            guess = self._rollout(x0, self._braking(x0, prm.d_min * scale))
            brake = self._solve(self._cold, self._with_slack(guess, d_sq), 0.0, 0.0, p, lbx, ubx)
            solve_ms, iters = solve_ms + brake.ms, iters + brake.iterations
            if brake.ok and (not best.ok or brake.cost < best.cost):
                best, status = brake, ("mpc_restart" if best.ok else "mpc_rescued")
        if best.ok:
            plan = tuple(float(v) for v in best.z[NX : -NX : self._stride])
            a = min(max(plan[0], prm.a_min), prm.a_max)
            mem = MpcMemory(discount, best.z, best.lam_g, best.lam_x, plan, 0, a)
            return mem, Decision(a, status, solve_ms, False, iters, i_star)
        return self._fallback(memory, discount, i_star, obs, solve_ms, iters, warm)

    def _solve(self, solver, z0, lam_g0, lam_x0, p, lbx, ubx) -> _Solution:
        sol = solver(x0=z0, p=p, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg, lam_g0=lam_g0, lam_x0=lam_x0)
        st = solver.stats()
        z = np.asarray(sol["x"]).ravel()
        ok = bool(st.get("success")) and bool(np.all(np.isfinite(z)))
        return _Solution(
            ok,
            z,
            np.asarray(sol["lam_g"]).ravel(),
            np.asarray(sol["lam_x"]).ravel(),
            float(sol["f"]),
            float(np.sum(z[NX + 1 : -NX : self._stride])),
            1e3 * float(st.get("t_wall_total", 0.0)),
            int(st.get("iter_count", 0)),
            str(st.get("return_status", "?")),
        )

    def _warm_start(self, m: MpcMemory, x0: np.ndarray):
        """Shift the last solution and multipliers one stage; cold: a constant-speed rollout.

        g is laid out [gap_0(4), (gap_k(4), dist_k) for k = 1..N−1]; stage k of the new
        problem takes stage k+1 of the old one, and the last stage is repeated."""
        if m.z is None or m.lam_g is None or m.lam_x is None:
            return self._rollout(x0, 0.0), 0.0, 0.0
        s = self._stride
        z = np.concatenate([m.z[s:], m.z[-s:]])
        z[:NX] = x0
        g = m.lam_g
        lam_g = np.concatenate([g[NX : 2 * NX], g[2 * NX + 1 :], g[-(NX + 1) :]])
        lam_x = np.concatenate([m.lam_x[s:], m.lam_x[-s:]])
        return z, lam_g, lam_x

    def _with_slack(self, z: np.ndarray, d_sq: float) -> np.ndarray:
        """Start each slack at the violation of the guess: an interior point that is
        already feasible converges in far fewer iterations when d*_min jumps."""
        s = self._stride
        z = z.copy()
        xs, ys = z[0::s][1:-1], z[2::s][1:-1]  # stages 1..N−1 carry the constraint
        z[s + NX + 1 :: s] = np.maximum(d_sq - xs**2 - ys**2, 0.0) + 1e-3
        return z

    def _rollout(self, x0: np.ndarray, accel: float) -> np.ndarray:
        """An initial guess: the vehicle under constant acceleration (stopping at rest),
        the pedestrian at constant speed."""
        prm = self.params
        n, dt, s = prm.horizon, prm.dt, self._stride
        z = np.zeros(n * s + NX)
        xv, v, y, yd = (float(c) for c in x0)
        for k in range(n + 1):
            z[k * s : k * s + NX] = (xv, v, y, yd)
            a = accel if v > 0 else 0.0
            if k < n:
                z[k * s + NX] = a
            xv, v, y = xv - v * dt - 0.5 * dt * dt * a, max(v + dt * a, 0.0), y - yd * dt
        return z

    def _braking(self, x0: np.ndarray, d_min: float) -> float:
        """Constant deceleration that stops the vehicle 1 m outside the d*_min disc."""
        x, v, y = float(x0[0]), float(x0[1]), float(x0[2])
        stop = np.sqrt(max(d_min * d_min - y * y, 0.0)) + 1.0
        if x <= stop:
            return self.params.a_min
        return max(-v * v / (2 * (x - stop)), self.params.a_min)

    def _fallback(
        self,
        m: MpcMemory,
        discount: Discount,
        i_star: float,
        obs: Observation,
        solve_ms: float,
        iters: int,
        attempt: _Solution,
    ) -> tuple[MpcMemory, Decision]:
        """The shifted previous plan while it lasts, then jerk-limited braking (SPEC §4).

        The unconverged iterate of the capped solve becomes the next warm start, so the
        solver carries on from where it stopped instead of starting over."""
        prm = self.params
        usable = bool(np.all(np.isfinite(attempt.z)) and np.all(np.isfinite(attempt.lam_g)))
        m = replace(
            m,
            discount=discount,
            z=attempt.z if usable else None,
            lam_g=attempt.lam_g if usable else None,
            lam_x=attempt.lam_x if usable else None,
        )
        age = m.plan_age + 1
        if age < min(len(m.plan), prm.fallback_plan_steps + 1):
            a = m.plan[age]
            return replace(m, plan_age=age, accel=a), Decision(
                a, f"fallback_plan:{attempt.status}", solve_ms, True, iters, i_star
            )
        a = 0.0 if obs.v_veh <= 0.0 else min(max(m.accel - prm.fallback_jerk * prm.dt, prm.fallback_decel), 0.0)
        return replace(m, plan=(), plan_age=0, accel=a), Decision(
            a, f"fallback_brake:{attempt.status}", solve_ms, True, iters, i_star
        )
