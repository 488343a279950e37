"""Other road users (issue 22): scripted vehicles beside the vehicle under test — a platoon with
given gaps and speed, in either direction and any lane, that keeps its speed or yields by a
fixed profile (brakes to the stop line, stands, drives on).

Each is a pure function of trial time: the loop keeps no state for them, a replay reproduces
them bit for bit, and a view places them from the trial time it shows. Like the vehicle under
test, a road user's ``x`` is its front's distance to the crossing along its own direction of
travel (positive while approaching); its lane ``k`` is centred at scene y = −k·lane_width (lane
0 is the vehicle under test's; higher lanes lie further from the pedestrian's start).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

from .params import ConfigError, build, declared, param, refused
from .scene import Geometry

DIRECTIONS = ("same", "opposite")  # as the vehicle under test (coming from +x), or towards it (from −x)
MAX_ROAD_USERS = 32


class Phase(NamedTuple):
    """A stretch of constant acceleration from time ``t`` on: position, speed, acceleration there."""

    t: float
    x: float
    v: float
    a: float  # [m/s²] along the direction of travel


@dataclass(frozen=True)
class RoadUser:
    """One scripted vehicle."""

    lane: int = param(0, lo=0, hi=7, doc="its lane: 0 the vehicle under test's, 1 the next one beyond it, ...")
    direction: str = param("same", choices=DIRECTIONS, doc="its direction: as the vehicle under test, or opposite")
    distance: float = param(60.0, lo=-1000.0, hi=1000.0, unit="m", doc="its front's distance to the crossing at t=0")
    speed: float = param(8.33, lo=0.0, hi=40.0, unit="m/s", doc="the speed it keeps")
    length: float = param(4.5, lo=1.0, hi=20.0, unit="m", doc="its length, front to rear")
    yields: bool = param(
        False, doc="it (in a platoon: each of it) brakes to a stop at the stop line, stands, drives on"
    )
    wait: float = param(3.0, lo=0.0, hi=600.0, unit="s", doc="how long a yielding vehicle stands")
    decel: float = param(2.0, lo=0.5, hi=8.0, unit="m/s²", doc="how hard a yielding vehicle brakes")
    accel: float = param(1.5, lo=0.1, hi=5.0, unit="m/s²", doc="how hard it drives off again")
    stop_at: float = param(
        3.5, lo=0.0, hi=50.0, unit="m", doc="x where a yielding vehicle's front rests (the default stop line)"
    )

    @cached_property
    def phases(self) -> tuple[Phase, ...]:
        """Its motion as stretches of constant acceleration (one, unless it yields)."""
        v, x0, line = self.speed, self.distance, self.stop_at
        if not self.yields or v <= 0.0 or x0 <= line:
            return (Phase(0.0, x0, v, 0.0),)
        decel = max(self.decel, v * v / (2.0 * (x0 - line)))  # brakes harder if it starts too close
        t_brake = max(0.0, (x0 - line - v * v / (2.0 * decel)) / v)
        t_stop = t_brake + v / decel
        t_go = t_stop + self.wait
        return (
            Phase(0.0, x0, v, 0.0),
            Phase(t_brake, x0 - v * t_brake, v, -decel),
            Phase(t_stop, line, 0.0, 0.0),
            Phase(t_go, line, 0.0, self.accel),
            Phase(t_go + v / self.accel, line - 0.5 * v * v / self.accel, v, 0.0),
        )

    @cached_property
    def _starts(self) -> tuple[float, ...]:
        return tuple(p.t for p in self.phases)

    def at(self, t: float) -> tuple[float, float]:
        """Its front's distance to the crossing [m] and its speed [m/s] at trial time ``t``."""
        p = self.phases[max(0, bisect_right(self._starts, t) - 1)]
        dt = t - p.t
        return p.x - p.v * dt - 0.5 * p.a * dt * dt, p.v + p.a * dt

    def lane_y(self, g: Geometry) -> float:
        """Scene y of its lane's centre."""
        return -self.lane * g.lane_width

    def scene_x(self, x: float) -> float:
        """Scene x of its front at distance ``x``: the vehicle under test's comes from +x."""
        return x if self.direction == "same" else -x


GAPS = refused(
    lambda v, ctx: isinstance(v, list) and len(v) < MAX_ROAD_USERS
    and all(isinstance(g, (int, float)) and not isinstance(g, bool) and 0.0 <= g <= 60.0 for g in v),
    f"expected a list of at most {MAX_ROAD_USERS - 1} time gaps in [0, 60] s",
)  # fmt: skip


@dataclass(frozen=True)
class Platoon(RoadUser):
    """Other road users in a protocol: a platoon on one lane — its first vehicle as a road
    user's keys say, one more behind it per gap (none: one vehicle)."""

    gaps: tuple[float, ...] = param(
        (), rules=(GAPS,), unit="s", doc="time gaps between one vehicle's rear and the next one's front, at its speed"
    )
    yielding: int = param(
        -1, lo=-1, hi=MAX_ROAD_USERS - 1, doc="the number of the vehicle that yields (0 the first; -1 none)"
    )

    def road_users(self) -> tuple[RoadUser, ...]:
        """Its vehicles, front first."""
        first = {f.name: getattr(self, f.name) for f in declared(RoadUser)}
        return platoon(self.gaps, yielding=self.yielding, **first)


def platoon(gaps: Sequence[float], *, yielding: int | None = None, **first: float | str | bool) -> tuple[RoadUser, ...]:
    """A platoon: its first vehicle as given (RoadUser's keys), one more per time gap [s]
    between a vehicle's rear and the next one's front at the platoon's speed; vehicle number
    ``yielding`` (0 the first) yields, the others keep their speed (all yield with ``yields``)."""
    lead = RoadUser(**first)  # type: ignore[arg-type]
    users, x = [], lead.distance
    for i in range(len(gaps) + 1):
        if i:
            x += lead.length + gaps[i - 1] * lead.speed
        users.append(RoadUser(**{**first, "distance": x, "yields": bool(first.get("yields")) or i == yielding}))  # type: ignore[arg-type]
    return tuple(users)


def road_users_of(given: Any, where: str, g: Geometry) -> tuple[RoadUser, ...]:
    """The road users of a start request's or a scene's ``traffic`` (a list of mappings), each
    checked and on a lane of the street ``g``; errors name the key."""
    if given is None:
        return ()
    if not isinstance(given, list) or len(given) > MAX_ROAD_USERS:
        raise ConfigError(f"{where}: expected a list of at most {MAX_ROAD_USERS} road users")
    users = tuple(build(RoadUser, u, f"{where}[{i}]") for i, u in enumerate(given))
    for i, u in enumerate(users):
        if u.lane >= g.lanes:
            raise ConfigError(f"{where}[{i}].lane: {u.lane} is not allowed; the street has lanes 0 to {g.lanes - 1}")
    return users


def on_its_lane(u: RoadUser, y_ped: float, g: Geometry) -> bool:
    """The pedestrian is on the road user's lane."""
    return abs(y_ped - u.lane_y(g)) <= 0.5 * g.lane_width


def in_crosswalk(u: RoadUser, x: float, g: Geometry) -> bool:
    """Some part of the road user (front at ``x``, rear behind it) overlaps the crosswalk."""
    return -(g.crosswalk_edge + u.length) <= x <= g.crosswalk_edge


def in_conflict(traffic: Sequence[RoadUser], t: float, y_ped: float, g: Geometry) -> bool:
    """A road user and the pedestrian share a collision zone: the pedestrian on its lane while
    the vehicle overlaps the crosswalk (the vehicle under test's own conflict is the loop's)."""
    w = g.lane_width
    if y_ped > 0.5 * w or y_ped < -(g.lanes - 0.5) * w:  # on a pavement, on no lane: most ticks
        return False
    return any(on_its_lane(u, y_ped, g) and in_crosswalk(u, u.at(t)[0], g) for u in traffic)


def distance_to(u: RoadUser, x: float, x_ped: float, y_ped: float, g: Geometry) -> float:
    """The pedestrian's distance [m] to the road user's footprint centre line (its front at
    ``x``): along the road to the nearest point between front and rear, across to its lane."""
    front = u.scene_x(x)
    rear = u.scene_x(x + u.length)
    lo, hi = min(front, rear), max(front, rear)
    dx = lo - x_ped if x_ped < lo else x_ped - hi if x_ped > hi else 0.0
    return math.hypot(dx, y_ped - u.lane_y(g))


def across(traffic: Sequence[RoadUser], t: float, y_ped: float, g: Geometry) -> bool:
    """The pedestrian has crossed every lane, or every road user has left the crosswalk behind:
    a trial with other road users ends (``end_delay`` later) only then, and after T_end."""
    return y_ped < g.far_kerb or all(u.at(t)[0] < -(g.crosswalk_edge + u.length) for u in traffic)


ROAD_USER_METRICS = ("TTC_min", "distance_min", "conflict")


def road_user_metrics(
    users: Sequence[RoadUser], t: Iterable[float], x_ped: Iterable[float], y_ped: Iterable[float], g: Geometry
) -> list[dict[str, float | bool]]:
    """Per road user, over a trial's ticks: ``TTC_min`` [s], the least (|x| + distance across
    to its lane) / max(speed, κ) while it can still meet the pedestrian (it has not left the
    crosswalk behind, the pedestrian has not crossed its lane; NaN if never); ``distance_min``
    [m] (:func:`distance_to`); ``conflict``, the two ever in its collision zone at once."""
    from .metrics import ttc

    ticks, out = list(zip(t, x_ped, y_ped, strict=True)), []
    for u in users:
        ttc_min, d_min, conflict = math.inf, math.inf, False
        y_lane, half = u.lane_y(g), 0.5 * g.lane_width
        for tk, xp, yp in ticks:
            x, v = u.at(tk)
            d_min = min(d_min, distance_to(u, x, xp, yp, g))
            if x >= -(g.crosswalk_edge + u.length) and yp >= y_lane - half:
                ttc_min = min(ttc_min, ttc(x, v, yp - y_lane))
            conflict = conflict or (on_its_lane(u, yp, g) and in_crosswalk(u, x, g))
        out.append(
            {"TTC_min": ttc_min if math.isfinite(ttc_min) else math.nan, "distance_min": d_min, "conflict": conflict}
        )
    return out


CROSSING_METRICS = ("crossing_start", "accepted_gap", "button_held")


def crossing_metrics(
    users: Sequence[RoadUser], ticks: Sequence[Any], g: Geometry, held: float = 0.5
) -> dict[str, float]:
    """A gap-acceptance trial's metrics from its tick records (``t``, ``y_ped``, ``x_veh``,
    ``intention``): ``crossing_start``, the trial time the pedestrian stepped onto the road;
    ``accepted_gap``, the time between the last vehicle's rear leaving the crossing before that
    and the next vehicle's front reaching it — the road users' and the vehicle under test's
    alike, on any lane; ``button_held``, how long the button was held (intention ≥ ``held``) [s].
    NaN where undefined (no crossing; no vehicle after it)."""
    t = [r.t for r in ticks]
    held_s = sum(1 for r in ticks if r.intention >= held) * ((t[1] - t[0]) if len(t) > 1 else 0.0)
    start = next((r.t for r in ticks if r.y_ped < g.kerb), math.nan)
    if math.isnan(start):
        return {"crossing_start": math.nan, "accepted_gap": math.nan, "button_held": held_s}
    # each vehicle's passage of the crossing: (front reaches x = 0, rear leaves it), at the ticks
    passages = [_passage(t, [u.at(tk)[0] for tk in t], u.length) for u in users]
    passages.append(_passage(t, [r.x_veh for r in ticks], g.vehicle_length))
    before = [rear for front, rear in passages if rear <= start]
    after = [front for front, rear in passages if start < front < math.inf]
    last = max(before, default=0.0)
    gap = min(after) - last if after else math.nan
    return {"crossing_start": start, "accepted_gap": gap, "button_held": held_s}


def _passage(t: Sequence[float], x: Sequence[float], length: float) -> tuple[float, float]:
    """When a front at ``x`` (per tick) reaches the crossing and its rear leaves it (inf: not in the trial)."""
    front = next((tk for tk, xk in zip(t, x, strict=True) if xk <= 0.0), math.inf)
    rear = next((tk for tk, xk in zip(t, x, strict=True) if xk <= -length), math.inf)
    return front, rear
