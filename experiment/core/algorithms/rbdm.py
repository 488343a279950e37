"""RBDM: rule-based, intention-aware decision-making (SPEC §5).

Two readings of the paper's prose (``rules``): ``spec`` (the default, SPEC §5) stops for an
intending pedestrian in the near zone and slows for one in the safe zone whose TTC is below
τ_RB; ``paper`` reads the prose literally and swaps the two actions — it stops for an
intending pedestrian in the safe zone whose TTC is below τ_RB and only slows to v_slow for
one in the near zone. In both, the TTC test goes with the safe zone, a pedestrian on the
road is stopped for (rule 2), and the loop's conflict rule acts when a stop is too late."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from ..params import param
from ..pedestrian import ONSETS, Discount, discounted_intention, onset_speed
from ..scene import CROSSING, NEAR, SAFE, Geometry
from .base import Decision, Observation, can_stop_before, stop_at, track_speed

RULES = ("spec", "paper")


@dataclass(frozen=True)
class RbdmParams:
    tau_rb: float = param(
        4.0,
        lo=0.0,
        hi=60.0,
        unit="s",
        doc="τ_RB: anticipation horizon; slows for an intending pedestrian whose TTC is below it",
    )
    i_th: float = param(0.5, lo=0.0, hi=1.0, doc="I_th: the discounted intention from which the vehicle yields")
    v_slow: float = param(3.0, lo=0.0, hi=20.0, unit="m/s", doc="v_slow: the speed of anticipation")
    k_d: float = param(
        1.0,
        lo=0.0,
        hi=100.0,
        unit="1/s",
        doc="K_d of eq. (10): how fast a standing pedestrian's intention is discounted",
    )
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
    v_ref_veh: float = param(
        8.33,
        lo=0.0,
        hi=40.0,
        unit="m/s",
        doc="v_veh_ref: the speed it holds; in a protocol, left out: the scenario's cruise",
    )
    # braking is negative
    a_min: float = param(-4.0, lo=-10.0, hi=-0.5, unit="m/s²", doc="the vehicle's strongest braking")
    a_max: float = param(2.0, lo=0.0, hi=5.0, unit="m/s²", doc="the vehicle's strongest acceleration")
    speed_gain: float = param(0.5, lo=0.01, hi=10.0, unit="1/s", doc="gain of the velocity-tracking controller")
    rules: str = param(
        "spec", choices=RULES, doc="spec (SPEC §5) or paper (the paper's prose read literally, SPEC §5 note)"
    )


class RbdmMemory(NamedTuple):
    discount: Discount = Discount()
    anticipating: bool = False  # rule 4 latched: TTC rises as the car slows, so no re-test
    yielding: bool = False  # rule 3 holding
    released: bool = False  # a yield ended by the discount: no new yield while out of the CZ


class Rbdm:
    name = "rbdm"
    period = 0.0  # decides every tick

    def __init__(self, params: RbdmParams | None = None, geometry: Geometry | None = None):
        self.params = params or RbdmParams()
        self.geometry = geometry or Geometry()
        self._onset_speed = onset_speed(self.params.discount_onset, self.params.deadlock_speed)

    def initial_memory(self) -> RbdmMemory:
        return RbdmMemory()

    def decide(self, m: RbdmMemory, obs: Observation) -> tuple[RbdmMemory, Decision]:
        p, g = self.params, self.geometry
        discount, i_star = discounted_intention(
            m.discount,
            obs.t,
            obs.intention,
            obs.still_since,
            obs.zone,
            p.k_d,
            p.intention_band,
            obs.v_veh,
            self._onset_speed,
        )
        cruise = track_speed(obs.v_veh, p.v_ref_veh, p.speed_gain, p.a_min, p.a_max)
        before_crosswalk = obs.x_veh > g.crosswalk_edge
        # rule 1
        if obs.ped_passed or obs.veh_passed:
            return RbdmMemory(discount), Decision(cruise, "rule_passed", intention_star=i_star)
        # rule 2: a pedestrian on the road; stop at the line, or as hard as needed before the crosswalk
        if obs.zone == CROSSING and before_crosswalk:
            line = g.stop_line if obs.x_veh > g.stop_line else g.crosswalk_edge
            a = stop_at(obs.x_veh, obs.v_veh, line, p.a_min)
            return RbdmMemory(discount, released=m.released), Decision(a, "rule_crossing_zone", intention_star=i_star)
        wants = i_star >= p.i_th and not m.released
        stop_zone, slow_zone = (NEAR, SAFE) if p.rules == "spec" else (SAFE, NEAR)
        ttc_close = obs.zone != SAFE or obs.ttc < p.tau_rb  # the TTC test goes with the safe zone
        # rule 3: yield to an intending pedestrian, if a comfortable stop is possible
        if (
            obs.zone == stop_zone
            and wants
            and before_crosswalk
            and (m.yielding or (ttc_close and can_stop_before(obs.x_veh, obs.v_veh, g.crosswalk_edge, -p.a_min)))
        ):
            a = stop_at(obs.x_veh, obs.v_veh, g.stop_line, p.a_min)
            return RbdmMemory(discount, yielding=True), Decision(a, "rule_yield", intention_star=i_star)
        # a yield that the discount ended (the button still pressed) is not taken up again
        released = m.released or (m.yielding and obs.intention >= p.i_th and obs.zone == stop_zone)
        # rule 4: anticipate an intending pedestrian (latched: TTC rises as the car slows)
        if obs.zone == slow_zone and wants and (m.anticipating or ttc_close):
            a = track_speed(obs.v_veh, p.v_slow, p.speed_gain, p.a_min, p.a_max)
            return RbdmMemory(discount, anticipating=True), Decision(a, "rule_anticipate", intention_star=i_star)
        # rule 5
        return RbdmMemory(discount, released=released), Decision(cruise, "rule_cruise", intention_star=i_star)
