"""IAMPDM: interaction-aware model predictive decision-making (SPEC §4, the paper's
eq. 3–10 and Algorithm 1): the NLP of :mod:`.iampdm_nlp`, warm-started decision by
decision (:mod:`.iampdm_start`: the guesses and the shifted plans a solve starts from).

Eq. (7) asks for the arg min, but the distance constraint splits the plans into two
homotopy classes — the vehicle *yields* (the pedestrian passes the conflict point
first) or *goes* — and a solver converges to the local minimum of the class it starts
in. So every decision solves the class applied last from its warm start and, while
the classes can differ (d*_min > 0 and the disc within the horizon's reach), the other
class from its own guess (braking to rest before the disc, or accelerating towards
v_ref); the cheaper converged plan is applied, a plan that keeps d*_min before one
that leans on the slack of the softened eq. (7). Every solve is bounded by iterations,
never by the clock, so a replay reproduces every choice bit for bit.
"""

from __future__ import annotations

import math
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..pedestrian import NO_DISCOUNT, discounted_intention, onset_speed
from ..scene import Zone
from .base import BuiltBase, Decision, Observation, built_status, track_speed
from .iampdm_nlp import bounds, build_solver, input_size, objective, state_size
from .iampdm_params import IampdmParams
from .iampdm_start import braking, going, rollout, shifted, shifted_multipliers, with_slack

if TYPE_CHECKING:
    import casadi as ca

CLASSES = ("yield", "go")  # the homotopy classes, by index
MPC_STATUS: tuple[BuiltBase, BuiltBase] = ("mpc_yield", "mpc_go")  # the status of a plan of each class
D_MIN_JUMP = 0.5  # [m] a change of d*_min between decisions that makes the last plan no warm start
SAME_COST = 1e-3  # relative cost difference within which two plans are the same minimum
RIVAL_GUESS = 10.0  # a rival class is explored from its guess only if the guess costs at most this × the plan
SWITCH = 5e-3  # the other class is applied when it is cheaper by this fraction (no flicker at a tie)
SLACK_TOL = 1e-3  # [m²] a plan whose slack stays below this keeps d*_min (the solver's tolerance)


def build_key(prm: IampdmParams) -> tuple[tuple[str, object], ...]:
    """The settings a solver build depends on (the arguments of :class:`Iampdm`'s
    ``build_solver`` calls): parameter sets that agree on them share one build."""
    names = ("horizon", "dt", "solver", "max_iter", "restart_max_iter", "rival_max_iter", "tol", "compiled")
    return tuple((n, getattr(prm, n)) for n in (*names, "safety_cost"))


class Solution(NamedTuple):
    ok: bool
    z: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    cost: float
    ms: float
    iterations: int
    status: str


class Start(NamedTuple):
    """Where a class's next solve starts: its last iterate and multipliers."""

    z: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray


class Problem(NamedTuple):
    """One decision's NLP data."""

    x0: np.ndarray
    p: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    d_min: Any  # [m] d*_min of eq. (8)–(9) (with several pedestrians, a tuple: one each)
    d_sq: Any  # [m²] its square (... one each)


@dataclass(frozen=True)
class MpcMemory:
    """Between decisions: the discount, the warm start and the last good plan."""

    discount: Any = NO_DISCOUNT  # a Discount (with several pedestrians, a tuple: one each)
    start: Start | None = None  # where the next solve of the chosen class starts
    rival: Start | None = None  # ... and of the other class, while it is a minimum of its own
    chosen: int = 1  # the class applied last (an index of CLASSES); a trial starts going
    plan: tuple[float, ...] = ()  # accelerations of the last successful plan
    plan_age: int = 0  # decisions since that plan was made
    accel: float = 0.0  # last commanded acceleration (for the jerk-limited fallback)
    cost: float = math.nan  # cost of the plan applied last
    d_min: Any = 0.0  # [m] d*_min of the last decision (... a tuple: one each)


class Iampdm:
    """IAMPDM behind the :class:`~experiment.algorithms.base.Algorithm` interface."""

    name = "iampdm"

    pedestrians = 1  # the NLP's pedestrian models (iampdm_group.GroupIampdm: several)

    def __init__(self, params: IampdmParams | None = None, helper: Executor | None = None):
        """``helper``: a one-thread executor on which the solves from guesses run beside the
        warm solve (the loop node's second core). FATROP's results are bit-identical on any
        thread, so decisions do not depend on it; IPOPT's MUMPS is not thread-safe and never
        uses it."""
        self.params = params or IampdmParams()
        prm, m = self.params, self.pedestrians
        self.period = prm.dt
        self.nx = state_size(prm.safety_cost, m)
        self.helper = helper if prm.solver == "fatrop" else None
        # warm starts sit near the optimum: a small initial barrier; cold guesses need a large one
        build = (prm.horizon, prm.dt, prm.solver)
        kw = {"safety": prm.safety_cost, "pedestrians": m}
        self._warm, eq, self.compiled = build_solver(*build, prm.max_iter, prm.tol, 1e-3, prm.compiled, **kw)
        self._cold, _, _ = build_solver(*build, prm.restart_max_iter, prm.tol, 1e-1, prm.compiled, **kw)
        # the rival class's solvers: their own instances, as they may run on the helper thread
        rival = (prm.rival_max_iter, 1e-3)
        self._rival_warm = build_solver(*build, *rival, 1e-3, prm.compiled, copy=1, **kw)[0]
        self._rival_cold = build_solver(*build, *rival, 1e-1, prm.compiled, copy=1, **kw)[0]
        self._objective = objective(prm.horizon, prm.dt, **kw)
        self._lbg = np.zeros(eq.size)
        self._ubg = np.where(eq, 0.0, np.inf)
        self._lbx, self._ubx = bounds(prm.horizon, self.nx, prm.v_max, prm.a_min, prm.a_max, m)
        self._stride = self.nx + input_size(m)
        self._onset_speed = onset_speed(prm.discount_onset, prm.deadlock_speed)

    def initial_memory(self) -> MpcMemory:
        return MpcMemory()

    def decide(self, memory: MpcMemory, obs: Observation) -> tuple[MpcMemory, Decision]:
        prm = self.params
        discount, i_star, scale = self.intentions(memory, obs)
        if self._done(obs):  # Algorithm 1, first branch
            a = track_speed(obs.v_veh, prm.v_ref_veh, prm.speed_gain, prm.a_min, prm.a_max)
            return (MpcMemory(discount=discount, accel=a), Decision(a, "velocity_control", intention_star=i_star))
        pb = self.problem(obs, scale)
        split = self._split(pb)
        # a warm start from another problem leads nowhere: d*_min jumps when the button is pressed
        # or released, or the pedestrian steps onto the road
        same = self._same(pb.d_min, memory.d_min)
        start, rival_start = (memory.start, memory.rival) if same else (None, None)
        # one class: the plan is to go (before every pedestrian)
        main, rival = (memory.chosen, self._rival(memory, pb)) if split else (self.pedestrians, 0)
        # a guess far costlier than the plan in force descends into that plan's basin (measured): only
        # one class exists there, e.g. going through while the pedestrian is on the road
        if split and same and rival_start is None and memory.cost < math.inf:
            split = self._guess_cost(rival, pb) <= RIVAL_GUESS * memory.cost
        if not split:
            first, other = self._solve_class(main, start, pb), None
        elif self.helper is not None:  # the rival class on the helper thread, beside the warm solve
            helped = self.helper.submit(self._solve_rival, rival, rival_start, pb)
            first, other = self._solve_class(main, start, pb), helped.result()
        else:
            first, other = self._solve_class(main, start, pb), self._solve_rival(rival, rival_start, pb)
        mine = first
        if not first.ok and start is not None:  # the warm start led nowhere: start the class over
            mine = self._solve_guess(main, pb, self._cold)
        used = [s for s in (first, mine if mine is not first else None, other) if s is not None]
        solve_ms, iters = sum(s.ms for s in used), sum(s.iterations for s in used)
        best, loser = mine, other
        if other is not None and self._better(other, mine):
            best, loser = other, mine
        if not best.ok:
            return self._fallback(memory, discount, i_star, obs, solve_ms, iters, first, pb.d_min)
        c = self.homotopy(best.z)
        plan = tuple(float(v) for v in best.z[self.nx : -self.nx : self._stride])
        a = min(max(plan[0], prm.a_min), prm.a_max)
        suffix = ""
        if start is not None and not first.ok:
            suffix += f":{self.class_name(main)}_{first.status}"  # the warm solve failed: a solver failure
        if other is not None and not other.ok:
            suffix += "~"  # the rival class's solve did not converge within its cap
        status = built_status(MPC_STATUS[int(c == self.pedestrians)], suffix)
        # the loser is the rival's next warm start while it stays in the other class (an unconverged
        # iterate too: the solver carries on from where it stopped)
        kept = self._start(loser) if loser is not None and self._usable(loser) and self.homotopy(loser.z) != c else None
        mem = MpcMemory(discount, self._start(best), kept, c, plan, 0, a, best.cost, pb.d_min)
        return mem, Decision(a, status, solve_ms, False, iters, i_star)

    def intentions(self, memory: MpcMemory, obs: Observation) -> tuple[Any, float, Any]:
        """Eq. (10)'s discount after this observation, I*, and eq. (8)–(9)'s scale of the safety
        weight and distance: I* outside the CZ, 1 on the road."""
        prm = self.params
        discount, i_star = discounted_intention(
            memory.discount,
            obs.t,
            obs.intention,
            obs.still_since,
            obs.zone,
            prm.k_d,
            prm.intention_band,
            obs.v_veh,
            self._onset_speed,
        )
        return discount, i_star, 1.0 if obs.zone == Zone.CROSSING else i_star

    def class_name(self, c: int) -> str:
        """How a status names class ``c``."""
        return CLASSES[c]

    @staticmethod
    def _done(obs: Observation) -> bool:
        return obs.ped_passed or obs.veh_passed

    @staticmethod
    def _same(d_min: Any, last: Any) -> bool:
        return bool(abs(d_min - last) <= D_MIN_JUMP)

    def _rival(self, memory: MpcMemory, pb: Problem) -> int:
        """The class solved beside the one applied last: the other one."""
        return 1 - memory.chosen

    def _better(self, a: Solution, b: Solution) -> bool:
        """Whether plan ``a`` replaces plan ``b``: converged, and keeping d*_min where ``b`` leans
        on the slack (the L1 penalty is exact only within a class: a plan of the other class
        can be cheaper with a small violation), else cheaper by more than SWITCH."""
        if not a.ok:
            return False
        if not b.ok:
            return True
        if self.violates(a) != self.violates(b):
            return self.violates(b)
        return a.cost < b.cost * (1 - SWITCH) - 1e-9

    def violates(self, sol: Solution) -> bool:
        """The plan leans on the slack of eq. (7): it comes closer than d*_min."""
        s, first = self._stride, self._stride + self.nx + 1
        return bool(max(np.max(sol.z[first + i :: s]) for i in range(self.pedestrians)) > SLACK_TOL)

    def homotopy(self, z: np.ndarray) -> int:
        """The class of a plan: 1 (go) if the vehicle reaches the conflict point before the
        pedestrian is predicted to, within the horizon; else 0 (yield)."""
        s, n = self._stride, self.params.horizon + 1
        k_veh = int(np.argmax(z[0::s] <= 0.0)) if np.any(z[0::s] <= 0.0) else n
        k_ped = int(np.argmax(z[2::s] <= 0.0)) if np.any(z[2::s] <= 0.0) else n
        return int(k_veh < k_ped)

    def _split(self, pb: Problem) -> bool:
        """Whether the plans can split into classes: the distance constraint is in force and the
        vehicle could reach the d*_min disc (of several pedestrians, the widest) within the horizon."""
        prm = self.params
        horizon = prm.horizon * prm.dt
        reach = pb.x0[1] * horizon + 0.5 * prm.a_max * horizon * horizon
        widest = max(pb.d_min) if isinstance(pb.d_min, tuple) else pb.d_min
        return bool(widest > 0 and pb.x0[0] - reach < widest)

    def problem(self, obs: Observation, scale: float) -> Problem:
        """The NLP's parameters and bounds for an observation and the intention's scale."""
        prm = self.params
        x0 = np.zeros(self.nx)
        x0[:4] = (obs.x_veh, obs.v_veh, obs.y_ped, obs.v_ped)
        d_min = prm.d_min * scale
        p = np.array(
            [
                *x0[:4],
                prm.w_safe * scale,
                d_min**2,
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
        lbx[: self.nx] = ubx[: self.nx] = x0
        return Problem(x0, p, lbx, ubx, d_min, d_min**2)

    def _solve_class(self, c: int, start: Start | None, pb: Problem) -> Solution:
        """One solve of class ``c``: warm from its last iterate, else cold from its guess."""
        if start is None:
            return self._solve_guess(c, pb, self._cold)
        return self.solve(self._warm, self._shift(start, pb.x0), pb, start.lam_g, start.lam_x, shift=True)

    def _solve_rival(self, c: int, start: Start | None, pb: Problem) -> Solution:
        """The other class: warm from its last iterate while it is a minimum of its own, else
        from its guess; on its own solver instances (it may run on the helper thread)."""
        if start is None:
            return self._solve_guess(c, pb, self._rival_cold)
        return self.solve(self._rival_warm, self._shift(start, pb.x0), pb, start.lam_g, start.lam_x, shift=True)

    @staticmethod
    def _usable(sol: Solution) -> bool:
        return bool(all(np.all(np.isfinite(a)) for a in (sol.z, sol.lam_g, sol.lam_x)))

    @staticmethod
    def _start(sol: Solution) -> Start:
        return Start(sol.z, sol.lam_g, sol.lam_x)

    def _solve_guess(self, c: int, pb: Problem, solver: ca.Function) -> Solution:
        """A solve from class ``c``'s guess: braking to rest before the disc, or going."""
        return self.solve(solver, self.guess(c, pb), pb)

    def guess(self, c: int, pb: Problem) -> np.ndarray:
        """Class ``c``'s initial guess: braking to rest before the disc (yield), or going."""
        return self.rollout(pb.x0, self.braking(pb.x0, pb.d_min) if c == 0 else self.going(pb.x0))

    def _guess_cost(self, c: int, pb: Problem) -> float:
        """The cost of class ``c``'s guess, its slacks at the guess's violation of eq. (7)."""
        return float(self._objective(self._with_slack(self.guess(c, pb), pb.d_sq), pb.p))

    def solve(
        self,
        solver: ca.Function,
        z0: np.ndarray,
        pb: Problem,
        lam_g0: np.ndarray | float = 0.0,
        lam_x0: np.ndarray | float = 0.0,
        shift: bool = False,
    ) -> Solution:
        """One bounded solve from ``z0`` and the multipliers ``lam_g0``, ``lam_x0`` (0: none),
        shifted one stage when ``shift`` (then they are a solve's arrays)."""
        if shift:
            lam_g0, lam_x0 = self._shift_multipliers(np.asarray(lam_g0), np.asarray(lam_x0))
        sol = solver(
            x0=self._with_slack(z0, pb.d_sq),
            p=pb.p,
            lbx=pb.lbx,
            ubx=pb.ubx,
            lbg=self._lbg,
            ubg=self._ubg,
            lam_g0=lam_g0,
            lam_x0=lam_x0,
        )
        st = solver.stats()
        z = np.asarray(sol["x"]).ravel()
        ok = bool(st.get("success")) and bool(np.all(np.isfinite(z)))
        return Solution(
            ok,
            z,
            np.asarray(sol["lam_g"]).ravel(),
            np.asarray(sol["lam_x"]).ravel(),
            float(sol["f"]),
            1e3 * float(st.get("t_wall_total", 0.0)),
            int(st.get("iter_count", 0)),
            str(st.get("return_status", "?")),
        )

    def _shift(self, start: Start, x0: np.ndarray) -> np.ndarray:
        return shifted(start.z, self.nx, x0, self.pedestrians)

    def _shift_multipliers(self, lam_g: np.ndarray, lam_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return shifted_multipliers(lam_g, lam_x, self.nx, self.pedestrians)

    def _with_slack(self, z: np.ndarray, d_sq: Any) -> np.ndarray:
        return with_slack(z, self.nx, d_sq, self.pedestrians)

    def rollout(self, x0: np.ndarray, accel: Any) -> np.ndarray:
        return rollout(self.params, self.nx, x0, accel, self.pedestrians)

    def braking(self, x0: np.ndarray, d_min: Any) -> float:
        return braking(self.params, x0, d_min)

    def going(self, x0: np.ndarray) -> float:
        return going(self.params, x0)

    def _fallback(
        self,
        m: MpcMemory,
        discount: Any,
        i_star: float,
        obs: Observation,
        solve_ms: float,
        iters: int,
        attempt: Solution,
        d_min: Any,
    ) -> tuple[MpcMemory, Decision]:
        """The shifted previous plan while it lasts, then jerk-limited braking (SPEC §4).

        The unconverged iterate of the capped solve becomes the next warm start, so the
        solver carries on from where it stopped instead of starting over."""
        prm = self.params
        carry = self._start(attempt) if self._usable(attempt) else None
        m = replace(m, discount=discount, start=carry, rival=None, d_min=d_min)
        age = m.plan_age + 1
        if age < min(len(m.plan), prm.fallback_plan_steps + 1):
            a = m.plan[age]
            return replace(m, plan_age=age, accel=a), Decision(
                a, built_status("fallback_plan", f":{attempt.status}"), solve_ms, True, iters, i_star
            )
        a = 0.0 if obs.v_veh <= 0.0 else min(max(m.accel - prm.fallback_jerk * prm.dt, prm.fallback_decel), 0.0)
        return replace(m, plan=(), plan_age=0, accel=a), Decision(
            a, built_status("fallback_brake", f":{attempt.status}"), solve_ms, True, iters, i_star
        )
