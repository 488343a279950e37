"""IAMPDM's parameters: θ of the paper plus the solver settings, as a protocol gives them."""

from __future__ import annotations

from dataclasses import dataclass

from ..params import param
from ..pedestrian import ONSETS
from .iampdm_nlp import SAFETY_COSTS


@dataclass(frozen=True)
class IampdmParams:
    """θ of the paper plus the solver settings (SPEC §4 defaults)."""

    w_safe: float = param(100.0, lo=0.0, hi=1e6, doc="w_safe of eq. (6c): weight of the safety cost (θ)")
    w_com: float = param(1.0, lo=0.0, hi=1e4, doc="w_com of eq. (5): weight of the comfort cost u² (θ)")
    w_ref_ped: float = param(
        1.0, lo=0.0, hi=1e4, doc="w_ref_ped: weight of the pedestrian's deviation from v_ped_ref (θ)"
    )
    w_ref_veh: float = param(1.0, lo=0.0, hi=1e4, doc="w_ref_veh: weight of the vehicle's deviation from v_ref_veh (θ)")
    d_min: float = param(
        5.0, lo=0.0, hi=50.0, unit="m", doc="d_min of eq. (7): the least distance to the pedestrian, scaled by I* (θ)"
    )
    k_d: float = param(
        1.0,
        lo=0.0,
        hi=100.0,
        unit="1/s",
        doc="K_d of eq. (10): how fast a standing pedestrian's intention is discounted (θ)",
    )
    v_max: float = param(13.9, lo=0.1, hi=40.0, unit="m/s", doc="the vehicle's highest planned speed (θ)")
    # braking is negative
    a_min: float = param(-4.0, lo=-10.0, hi=-0.5, unit="m/s²", doc="the vehicle's strongest planned braking (θ)")
    a_max: float = param(2.0, lo=0.0, hi=5.0, unit="m/s²", doc="the vehicle's strongest planned acceleration (θ)")
    v_ref_veh: float = param(
        8.33,
        lo=0.0,
        hi=40.0,
        unit="m/s",
        doc="v_veh_ref: the speed it holds; in a protocol, left out: the scenario's cruise",
    )
    v_ped_ref: float = param(
        1.4, lo=0.1, hi=5.0, unit="m/s", doc="v_ped_ref of the pedestrian model: a pedestrian's free walking speed"
    )
    c: float = param(
        1.0, lo=-20.0, hi=20.0, unit="s", doc="c of the pedestrian model: the TTC offset of its logistic speed"
    )
    horizon: int = param(30, lo=5, hi=100, doc="N: stages of the MPC horizon")
    dt: float = param(0.1, lo=0.02, hi=0.5, unit="s", doc="Δt: the MPC step, also the decision period")
    safety_cost: str = param(
        "per_stage",
        choices=SAFETY_COSTS,
        doc="eq. (6c): per_stage (a barrier per stage, SPEC §4) or paper (one reciprocal over the horizon)",
    )
    safe_eps: float = param(0.1, lo=1e-6, hi=100.0, unit="m²", doc="ε of the safety cost")
    slack_weight: float = param(1000.0, lo=0.0, hi=1e8, doc="L1 price of violating d*_min (the softened eq. (7))")
    intention_band: float = param(
        0.25, lo=0.0, hi=1.0, doc="a change of the intention beyond this restarts the discount of eq. (10)"
    )
    discount_onset: str = param(
        "pedestrian_standstill",
        choices=ONSETS,
        doc="t_s of eq. (10): the pedestrian's standstill (the paper) or a deadlock (standing, the vehicle waiting)",
    )
    deadlock_speed: float = param(
        0.5, lo=0.0, hi=5.0, unit="m/s", doc="with discount_onset deadlock: the vehicle waits below this speed"
    )
    speed_gain: float = param(
        0.5, lo=0.01, hi=10.0, unit="1/s", doc="gain of the velocity-tracking controller (once either has passed)"
    )
    solver: str = param("fatrop", choices=("fatrop", "ipopt"), doc="the NLP solver CasADi calls")
    # bounds a warm solve by iterations (deterministic)
    max_iter: int = param(40, lo=1, hi=3000, doc="iterations of a warm solve at most")
    restart_max_iter: int = param(
        20, lo=1, hi=3000, doc="iterations of a restart of the applied class from its guess at most"
    )
    rival_max_iter: int = param(20, lo=1, hi=3000, doc="iterations of a solve of the other homotopy class at most")
    tol: float = param(1e-4, lo=1e-10, hi=1e-1, doc="the solver's convergence tolerance")
    compiled: bool = param(True, doc="evaluate the NLP from generated C (needs a C compiler once)")
    fallback_plan_steps: int = param(10, lo=0, hi=100, doc="decisions the last plan may stand in for failed solves")
    fallback_decel: float = param(
        -2.5, lo=-10.0, hi=-0.5, unit="m/s²", doc="braking of the fallback profile once the last plan is used up"
    )
    fallback_jerk: float = param(1.5, lo=0.1, hi=50.0, unit="m/s³", doc="jerk limit of the fallback braking")
