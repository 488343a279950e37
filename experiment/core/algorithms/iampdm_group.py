"""IAMPDM with several pedestrians (issue 25): one pedestrian model (eq. 1–2), one intention
discount (eq. 10), one distance constraint (eq. 7) and one safety cost (eq. 6c) per pedestrian,
in one NLP (:mod:`.iampdm_nlp` with ``pedestrians``), and the homotopy choice over the
orderings that matter.

With N pedestrians the plans split into N + 1 classes by the number of pedestrians the vehicle
passes ahead of (in the order they reach the conflict point): 0 yields to all, N goes before
all, the ones between let the first arrivals cross and go before the rest. A pedestrian already
at or past the conflict point counts as passed ahead of (no choice is left there), so every
plan of one problem is labelled on one scale. As with one pedestrian, each decision solves the
class applied last from its warm start and one rival class — the one it kept exploring, else
the one whose guess costs least — and applies the cheaper converged plan.
"""

from __future__ import annotations

from concurrent.futures import Executor
from typing import Any

import numpy as np

from ..params import ConfigError
from ..pedestrian import NO_DISCOUNT, discounted_intention
from ..scene import Zone
from .base import Observation
from .iampdm import D_MIN_JUMP, Iampdm, MpcMemory, Problem
from .iampdm_nlp import MAX_PEDESTRIANS
from .iampdm_params import IampdmParams


class GroupIampdm(Iampdm):
    """IAMPDM for 2 to ``MAX_PEDESTRIANS`` pedestrians: the first is the observation's own, the
    others its ``others``, in the loop's order."""

    def __init__(self, params: IampdmParams | None = None, helper: Executor | None = None, pedestrians: int = 2):
        if not 2 <= pedestrians <= MAX_PEDESTRIANS:
            raise ConfigError(f"iampdm: {pedestrians} pedestrians; allowed: 1 to {MAX_PEDESTRIANS}")
        self.pedestrians = pedestrians
        super().__init__(params, helper)

    def initial_memory(self) -> MpcMemory:
        n = self.pedestrians
        return MpcMemory(discount=(NO_DISCOUNT,) * n, chosen=n, d_min=(0.0,) * n)

    def intentions(self, memory: MpcMemory, obs: Observation) -> tuple[Any, float, Any]:
        """Each pedestrian's discount and I*, and each one's scale: 0 once they are across (their
        constraint and cost then vanish), 1 on the road, else their I*."""
        prm, discounts, scales = self.params, [], []
        last = memory.discount if isinstance(memory.discount, tuple) else (NO_DISCOUNT,) * self.pedestrians
        i_first = 0.0
        for k, o in enumerate((obs, *obs.others)):
            d, i_star = discounted_intention(
                last[k], o.t, o.intention, o.still_since, o.zone, prm.k_d, prm.intention_band, o.v_veh,
                self._onset_speed,
            )  # fmt: skip
            discounts.append(d)
            scales.append(0.0 if o.ped_passed else 1.0 if o.zone == Zone.CROSSING else i_star)
            i_first = i_star if k == 0 else i_first
        return tuple(discounts), i_first, tuple(scales)

    @staticmethod
    def _done(obs: Observation) -> bool:
        """Algorithm 1's first branch: the vehicle has passed, or every pedestrian has."""
        return obs.veh_passed or (obs.ped_passed and all(o.ped_passed for o in obs.others))

    def problem(self, obs: Observation, scale: Any) -> Problem:
        prm = self.params
        x0 = np.zeros(self.nx)
        x0[:2] = (obs.x_veh, obs.v_veh)
        for k, o in enumerate((obs, *obs.others)):
            x0[2 + 2 * k : 4 + 2 * k] = (o.y_ped, o.v_ped)
        d_min = tuple(prm.d_min * s for s in scale)
        rest = [prm.w_com, prm.w_ref_veh, prm.w_ref_ped, prm.v_ref_veh, prm.v_ped_ref, prm.c]
        p = [*x0[:4], prm.w_safe * scale[0], d_min[0] ** 2, *rest, prm.safe_eps, prm.slack_weight]
        for s, d in zip(scale[1:], d_min[1:], strict=True):
            p += [prm.w_safe * s, d * d]
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lbx[: self.nx] = ubx[: self.nx] = x0
        return Problem(x0, np.array(p), lbx, ubx, d_min, tuple(d * d for d in d_min))

    @staticmethod
    def _same(d_min: Any, last: Any) -> bool:
        return isinstance(last, tuple) and all(abs(a - b) <= D_MIN_JUMP for a, b in zip(d_min, last, strict=True))

    def _rival(self, memory: MpcMemory, pb: Problem) -> int:
        """The class it kept exploring, else the cheapest guess of the classes not applied last."""
        if memory.rival is not None and self._same(pb.d_min, memory.d_min):
            return self.homotopy(memory.rival.z)
        others = [c for c in range(self.pedestrians + 1) if c != memory.chosen]
        costs = [self._guess_cost(c, pb) for c in others]
        return others[int(np.argmin(costs))]

    def homotopy(self, z: np.ndarray) -> int:
        """The number of pedestrians the plan passes ahead of (one at or past the conflict point
        at its start counts): 0 yields to all, N goes before all."""
        s, n = self._stride, self.params.horizon + 1
        xs = z[0::s]
        k_veh = int(np.argmax(xs <= 0.0)) if np.any(xs <= 0.0) else n
        c = 0
        for i in range(self.pedestrians):
            ys = z[2 + 2 * i :: s]
            if ys[0] <= 0.0:
                c += 1
                continue
            k_ped = int(np.argmax(ys <= 0.0)) if np.any(ys <= 0.0) else n
            c += int(k_veh < k_ped)
        return c

    def class_name(self, c: int) -> str:
        """yield (to all), go (before all), or ahead_of_<c> between."""
        return "yield" if c == 0 else "go" if c == self.pedestrians else f"ahead_of_{c}"

    def guess(self, c: int, pb: Problem) -> np.ndarray:
        """Class ``c``'s guess: going (c = N), braking before every disc (the fewest), or between:
        braking until the first arrivals of the braking guess have crossed, then going."""
        brake = self.braking(pb.x0, pb.d_min)
        ahead = sum(1 for i in range(self.pedestrians) if pb.x0[2 + 2 * i] <= 0.0)
        if c >= self.pedestrians:
            return self.rollout(pb.x0, self.going(pb.x0))
        yielded = self.pedestrians - c  # the first arrivals it lets cross
        braked = self.rollout(pb.x0, brake)
        if c <= ahead:
            return braked
        s, n = self._stride, self.params.horizon
        # the stage at which each pedestrian still to come has passed the conflict point
        coming = [braked[2 + 2 * i :: s] for i in range(self.pedestrians) if pb.x0[2 + 2 * i] > 0.0]
        clear = sorted(int(np.argmax(ys < 0.0)) if np.any(ys < 0.0) else n + 1 for ys in coming)
        k = clear[yielded - 1]
        if k > n:  # they do not cross within the horizon: the guess is to yield
            return braked
        accels = [brake] * k + [self.going(braked[k * s : k * s + 2])] * (n - k)
        return self.rollout(pb.x0, accels)
