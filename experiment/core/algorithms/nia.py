"""NIA: the non-interactive, cautious baseline that ignores the intention (SPEC §6)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from ..params import param
from ..scene import CROSSING, NEAR, Geometry
from .base import Decision, Observation, stop_at, track_speed


@dataclass(frozen=True)
class NiaParams:
    tau_nia: float = param(
        6.0, lo=0.0, hi=60.0, unit="s", doc="τ_NIA: stops for a pedestrian near or on the road whose TTC is below it"
    )
    t_nia: float = param(6.0, lo=0.0, hi=120.0, unit="s", doc="t_NIA: wait once stopped, then drive off")
    a_restart: float = param(0.8, lo=0.01, hi=5.0, unit="m/s²", doc="the cautious drive-off's acceleration at most")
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
    stopped_speed: float = param(0.05, lo=0.0, hi=1.0, unit="m/s", doc="the vehicle is at rest below this speed")


class NiaMemory(NamedTuple):
    stopping: bool = False  # a stop for this pedestrian was decided (TTC grows as the car slows)
    stopped_since: float | None = None  # [s]
    released: bool = False  # waited t_NIA: drive off, no new stop while out of the CZ


class Nia:
    name = "nia"
    period = 0.0

    def __init__(self, params: NiaParams | None = None, geometry: Geometry | None = None):
        self.params = params or NiaParams()
        self.geometry = geometry or Geometry()

    def initial_memory(self) -> NiaMemory:
        return NiaMemory()

    def decide(self, m: NiaMemory, obs: Observation) -> tuple[NiaMemory, Decision]:
        p, g = self.params, self.geometry
        i = obs.intention  # reported, never used
        cruise = track_speed(obs.v_veh, p.v_ref_veh, p.speed_gain, p.a_min, p.a_max)
        if obs.ped_passed or obs.veh_passed:
            return NiaMemory(), Decision(cruise, "nia_passed", intention_star=i)
        if obs.zone == CROSSING and obs.x_veh > g.crosswalk_edge:
            line = g.stop_line if obs.x_veh > g.stop_line else g.crosswalk_edge
            a = stop_at(obs.x_veh, obs.v_veh, line, p.a_min)
            return NiaMemory(stopping=True, stopped_since=self._since(m, obs)), Decision(
                a, "nia_crossing_zone", intention_star=i
            )
        if m.released:
            a = min(cruise, p.a_restart)
            return m, Decision(a, "nia_restart", intention_star=i)
        near = obs.zone in (NEAR, CROSSING) and obs.x_veh > g.crosswalk_edge
        if near and (m.stopping or obs.ttc < p.tau_nia):
            since = self._since(m, obs)
            if since is not None and obs.t - since >= p.t_nia:
                return NiaMemory(released=True), Decision(min(cruise, p.a_restart), "nia_restart", intention_star=i)
            a = stop_at(obs.x_veh, obs.v_veh, g.stop_line, p.a_min)
            return NiaMemory(stopping=True, stopped_since=since), Decision(a, "nia_stop", intention_star=i)
        if m.stopped_since is not None:  # stopped for a pedestrian who went back: drive off gently
            return NiaMemory(released=True), Decision(min(cruise, p.a_restart), "nia_restart", intention_star=i)
        return NiaMemory(), Decision(cruise, "nia_cruise", intention_star=i)

    def _since(self, m: NiaMemory, obs: Observation) -> float | None:
        if obs.v_veh > self.params.stopped_speed:
            return None
        return m.stopped_since if m.stopped_since is not None else obs.t
