"""Scene geometry: the lanes, the zones, the collision zone and the tracker calibration.

All positions are *distances to the conflict point* (SPEC §2): ``x_veh`` is how far
the vehicle's front still has to drive to the crossing, ``y_ped`` how far the
pedestrian still has to walk to the lane centre; both are positive while
approaching and negative once past.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from enum import IntEnum
from functools import cached_property
from typing import Any

from .params import param

COLORS = ("red", "green", "blue")  # the vehicle's paints: all a participant learns of its algorithm


class Zone(IntEnum):
    """Where the pedestrian is, by ``y_ped`` (the paper's bird's-eye figure)."""

    SAFE = 0  # y_ped > kerb + near-zone width
    NEAR = 1  # at the kerb
    CROSSING = 2  # on the road: the crossing zone CZ
    PASSED = 3  # reached the far side


# The members as plain names too: each ``Zone.X`` lookup costs about 0.1 µs in Python 3.11, and the
# loop and the rules test zones several times a tick.
SAFE, NEAR, CROSSING, PASSED = Zone


@dataclass(frozen=True)
class Geometry:
    """Street layout and trial start, all protocol parameters (SPEC §2 defaults)."""

    lane_width: float = param(3.5, lo=1.0, hi=10.0, unit="m", doc="width of each lane")
    crosswalk_width: float = param(3.0, lo=0.5, hi=10.0, unit="m", doc="the crosswalk's width along the road (x)")
    vehicle_length: float = param(4.5, lo=1.0, hi=20.0, unit="m", doc="the vehicle's length, front to rear")
    stop_line_gap: float = param(
        2.0, lo=0.0, hi=20.0, unit="m", doc="distance from the stop line to the crosswalk's near edge"
    )
    near_zone_width: float = param(
        1.25, lo=0.1, hi=10.0, unit="m", doc="width of the near zone along the kerb, between the safe zone and the road"
    )
    ped_start: float = param(
        4.25, lo=0.0, hi=20.0, unit="m", doc="y_ped of the pedestrian's start mark (in the safe zone)"
    )
    veh_start: float = param(80.0, lo=5.0, hi=1000.0, unit="m", doc="x_veh of the vehicle's front at trial start")
    v_start: float = param(8.33, lo=0.0, hi=40.0, unit="m/s", doc="the vehicle's speed at trial start")
    lanes: int = param(
        1, lo=1, hi=8, doc="lanes of the road: the vehicle under test's nearest the start, the others beyond it"
    )
    crosswalk: bool = param(
        True, doc="a marked crosswalk; false: a mid-block crossing, the same crossing area unmarked (drawn only)"
    )
    kerb_height: float = param(
        0.12, lo=0.0, hi=0.3, unit="m", doc="the pavements' height above the road (drawn only: the model is flat)"
    )

    @cached_property  # read on every tick: computed once (a frozen dataclass keeps a __dict__)
    def kerb(self) -> float:
        """|y_ped| of the road edge [m]."""
        return self.lane_width / 2

    @cached_property
    def far_kerb(self) -> float:
        """y_ped of the road's far edge, beyond every lane [m] (−kerb on a road of one lane)."""
        return -(self.kerb + (self.lanes - 1) * self.lane_width)

    @cached_property
    def near_limit(self) -> float:
        """y_ped beyond which the pedestrian is in the safe zone [m]."""
        return self.kerb + self.near_zone_width

    @cached_property
    def crosswalk_edge(self) -> float:
        """x_veh of the crosswalk's near edge [m]."""
        return self.crosswalk_width / 2

    @cached_property
    def stop_line(self) -> float:
        """x_veh at which a yielding vehicle's front comes to rest [m]."""
        return self.crosswalk_edge + self.stop_line_gap

    @cached_property
    def vehicle_clear(self) -> float:
        """x_veh below which the vehicle's rear has left the collision zone [m]."""
        return -(self.crosswalk_edge + self.vehicle_length)


def zone(y_ped: float, g: Geometry) -> Zone:
    """The pedestrian's zone for a distance ``y_ped`` to the lane centre."""
    if y_ped > g.near_limit:
        return SAFE
    if y_ped > g.kerb:
        return NEAR
    if y_ped >= -g.kerb:
        return CROSSING
    return PASSED


def pedestrian_in_collision_zone(y_ped: float, g: Geometry) -> bool:
    """The pedestrian is on the lane (the crosswalk spans the lane's width)."""
    return -g.kerb <= y_ped <= g.kerb


def vehicle_in_collision_zone(x_veh: float, g: Geometry) -> bool:
    """Any part of the vehicle overlaps the crosswalk (front at x_veh, rear behind it)."""
    return g.vehicle_clear <= x_veh <= g.crosswalk_edge


def pedestrian_passed(y_ped: float, g: Geometry) -> bool:
    """The pedestrian has left the collision zone on the far side."""
    return y_ped < -g.kerb


def vehicle_passed(x_veh: float, g: Geometry) -> bool:
    """The vehicle's rear has left the collision zone."""
    return x_veh < g.vehicle_clear


@dataclass(frozen=True)
class Calibration:
    """Rigid 2-D transform from room (tracker) coordinates to the scene.

    ``scene = R(yaw) · room + offset``; the scene's x runs along the road (conflict
    point at 0) and its y is ``y_ped``, positive on the pedestrian's start side.
    """

    yaw: float = param(0.0, lo=-7.0, hi=7.0, unit="rad", doc="rotation from the tracker's room frame to the scene")
    offset_x: float = param(
        0.0, lo=-100.0, hi=100.0, unit="m", doc="scene x (along the road) of the room frame's origin"
    )
    offset_y: float = param(0.0, lo=-100.0, hi=100.0, unit="m", doc="scene y (y_ped) of the room frame's origin")

    @cached_property
    def _rotation(self) -> tuple[float, float]:
        return math.cos(self.yaw), math.sin(self.yaw)

    def to_scene(self, room_x: float, room_y: float) -> tuple[float, float]:
        """Scene (x along the road, y_ped) of a room position."""
        c, s = self._rotation
        return (c * room_x - s * room_y + self.offset_x, s * room_x + c * room_y + self.offset_y)

    def to_room(self, scene_x: float, scene_y: float) -> tuple[float, float]:
        """Inverse of :meth:`to_scene` (simulated participants publish room positions)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = scene_x - self.offset_x, scene_y - self.offset_y
        return (c * dx + s * dy, -s * dx + c * dy)


def scene_json(g: Geometry, cal: Calibration, ehmi: bool, traffic: Sequence[Any] = ()) -> dict[str, Any]:
    """The street as a view draws it — the ``scene`` of the session's state and of the loop
    node's ``trial/scene`` (docs/WIRE.md): geometry, calibration, eHMI on or off, and the
    other road users' scripts (core.traffic.RoadUser; the key only when there are some)."""
    scene = {"geometry": asdict(g), "calibration": asdict(cal), "ehmi": bool(ehmi)}
    return {**scene, "traffic": [asdict(u) for u in traffic]} if traffic else scene
