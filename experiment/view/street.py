"""The street at real scale and the car, as viser scene nodes (scene frame: x along the
road, the conflict point at 0, the vehicle coming from +x; y across, positive on the
pedestrian's start side; z up; metres).

Static geometry is laid out as plain arrays (``street_boxes``, ``street_crowns``: pure,
tested) and sent as two batched meshes, so the whole street costs the browser two draw
calls; the car is a dozen separate parts so that its paint and its light strip change
without re-sending a model. A pedestrian (the others of a trial of several, on a
participant's page) is a figure of a few boxes and a sphere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from ..core.ehmi import Ehmi
from ..core.scene import Geometry
from ..core.traffic import RoadUser

if TYPE_CHECKING:  # the scene handles viser gives back
    from viser import FrameHandle

ASPHALT, MARKING, KERB, PAVEMENT, GRASS, EARTH = (
    (66, 68, 74),
    (235, 235, 228),
    (150, 150, 146),
    (176, 172, 164),
    (84, 122, 64),
    (72, 96, 58),
)
TRUNK, CROWN, POLE, LAMP = (92, 66, 44), (60, 110, 52), (70, 74, 80), (250, 240, 200)
FACADES = ((196, 178, 152), (172, 150, 130), (214, 204, 186), (160, 150, 140), (190, 156, 128), (150, 160, 172))
PAINT = {"red": (196, 32, 38), "green": (28, 140, 64), "blue": (32, 78, 190), "": (140, 140, 140)}
GLASS, TYRE, HEADLIGHT, TAILLIGHT = (34, 44, 56), (24, 24, 26), (255, 250, 225), (200, 20, 20)
SKY = (176, 206, 232)
# other road users' paints: none the red, green or blue a participant learns an algorithm by
TRAFFIC_PAINT = ((222, 184, 38), (236, 236, 232), (36, 36, 40), (168, 170, 176))
ROAD_FROM, ROAD_TO = -200.0, 400.0  # [m] along x


def street_boxes(g: Geometry, seed: int = 7, scenery: bool = True) -> dict[str, np.ndarray]:
    """Every box of the street — ground, road, markings, kerbs, pavements and, with
    ``scenery``, buildings, lamp posts and tree trunks — as centres, sizes [m] and colors
    (one batched mesh)."""
    rng = np.random.default_rng(seed)
    k, cw = g.kerb, g.crosswalk_edge
    kerbs = {1: k, -1: g.far_kerb}  # y of the road's edge on the start side and beyond every lane
    rows: list[tuple[tuple[float, float, float], tuple[float, float, float], tuple[int, int, int]]] = []

    def box(x0, x1, y0, y1, z0, z1, color):
        rows.append((((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2), (x1 - x0, abs(y1 - y0), z1 - z0), color))

    pave, verge = 4.5, 8.0  # [m] pavement and verge widths beyond the kerb
    # depth buffers of software renderers resolve a few centimetres at best: surfaces that lie
    # on one another are kept apart by more than that
    box(ROAD_FROM - 400, ROAD_TO + 400, -400, 400, -0.5, -0.3, EARTH)  # the land to the horizon
    box(ROAD_FROM, ROAD_TO, g.far_kerb, k, -0.02, 0.0, ASPHALT)
    top = g.kerb_height  # the pavements' surface; the kerb stones stand 4 cm above it
    gap = cw + 0.5 if g.crosswalk else -math.inf  # the lines break for a crosswalk, not for a mid-block crossing
    for side, e in kerbs.items():
        box(ROAD_FROM, ROAD_TO, e, e + side * 0.15, 0.0, top + 0.04, KERB)
        box(ROAD_FROM, ROAD_TO, e + side * 0.15, e + side * pave, 0.0, top, PAVEMENT)
        box(ROAD_FROM, ROAD_TO, e + side * pave, e + side * (pave + verge), -0.2, 0.04, GRASS)
        edge = e - side * 0.25  # solid edge lines
        for x0, x1 in ((gap, ROAD_TO), (ROAD_FROM, -gap)) if g.crosswalk else ((ROAD_FROM, ROAD_TO),):
            box(x0, x1, edge - 0.06, edge + 0.06, 0.0, 0.025, MARKING)
    for lane in range(1, g.lanes):  # dashed lines between the lanes: 3 m lines, 6 m apart
        y = k - lane * g.lane_width
        for x in np.arange(ROAD_FROM, ROAD_TO, 9.0):
            if x + 3.0 < -gap or x > gap:
                box(x, x + 3.0, y - 0.06, y + 0.06, 0.0, 0.025, MARKING)
    width = k - g.far_kerb
    stripes = max(1, round(width)) if g.crosswalk else 0  # zebra bars 0.5 m wide, 0.5 m apart, along the traffic
    for i in range(stripes):
        y = g.far_kerb + (i + 0.5) * width / stripes
        box(-cw, cw, y - 0.25, y + 0.25, 0.0, 0.025, MARKING)
    if g.crosswalk:  # where a yielding car's front rests
        box(g.stop_line, g.stop_line + 0.3, -k, k, 0.0, 0.025, MARKING)
    if not scenery:
        return _arrays(rows)
    for x in np.arange(math.floor(ROAD_FROM / 25) * 25 + 12.5, ROAD_TO, 25.0):  # lamp posts, both sides
        for side in (1, -1):
            y = kerbs[side] + side * 0.6
            box(x - 0.08, x + 0.08, y - 0.08, y + 0.08, top, 5.5, POLE)
            box(x - 0.3, x + 0.3, y - side * 0.9 - 0.12, y - side * 0.9 + 0.12, 5.4, 5.55, LAMP)
            box(x - 0.05, x + 0.05, y, y - side * 0.9, 5.5, 5.58, POLE)
    for x in np.arange(ROAD_FROM + 5.0, ROAD_TO, 15.0):  # tree trunks in the verges
        for side in (1, -1):
            if abs(x) < 8:  # keep the crossing open to view
                continue
            y = kerbs[side] + side * (pave + 2.5)
            box(x - 0.15, x + 0.15, y - 0.15, y + 0.15, 0.0, 2.6, TRUNK)
    for side in (1, -1):  # buildings set back behind the verges, varied widths and heights
        x = ROAD_FROM
        while x < ROAD_TO:
            w = float(rng.uniform(8.0, 22.0))
            gap = float(rng.uniform(1.0, 6.0))
            h = float(rng.uniform(6.0, 24.0))
            depth = float(rng.uniform(10.0, 16.0))
            y0 = kerbs[side] + side * (pave + verge + float(rng.uniform(0.5, 3.0)))
            box(x, x + w, y0, y0 + side * depth, 0.0, h, FACADES[int(rng.integers(len(FACADES)))])
            x += w + gap
    return _arrays(rows)


def _arrays(rows: list) -> dict[str, np.ndarray]:
    centres, sizes, colors = (np.array([r[i] for r in rows], dtype=float) for i in range(3))
    return {"centres": centres, "sizes": sizes, "colors": colors.astype(np.uint8)}


def street_crowns(g: Geometry) -> dict[str, np.ndarray]:
    """The trees' crowns (one batched mesh of spheres): centres and radii [m]."""
    out = []
    pave = 4.5
    for x in np.arange(ROAD_FROM + 5.0, ROAD_TO, 15.0):
        for side in (1, -1):
            if abs(x) >= 8:
                out.append((x, (g.kerb if side > 0 else g.far_kerb) + side * (pave + 2.5), 3.6))
    c = np.array(out, dtype=float)
    return {"centres": c, "radii": np.full(len(c), 1.7)}


def street_meshes(g: Geometry, scenery: bool = True) -> dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]]:
    """The whole static street as one mesh per colour (vertices, faces): a few draw calls,
    and none of the per-instance culling that batched meshes do."""
    boxes = street_boxes(g, scenery=scenery)
    unit = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    parts = [
        (unit.vertices * size + centre, unit.faces, tuple(int(c) for c in color))
        for centre, size, color in zip(boxes["centres"], boxes["sizes"], boxes["colors"])
    ]
    if scenery:
        ball = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        crowns = street_crowns(g)
        parts += [(ball.vertices * r + c, ball.faces, CROWN) for c, r in zip(crowns["centres"], crowns["radii"])]
    out: dict = {}
    for v, f, color in parts:
        vs, fs = out.setdefault(color, ([], []))
        fs.append(f + sum(len(x) for x in vs))
        vs.append(v)
    return {c: (np.vstack(vs), np.vstack(fs)) for c, (vs, fs) in out.items()}


def add_street(scene, g: Geometry, name: str = "/street", scenery: bool = True) -> None:
    """The static street, one mesh per colour (the sky is the page's background)."""
    for i, (color, (v, f)) in enumerate(sorted(street_meshes(g, scenery).items())):
        scene.add_mesh_simple(
            f"{name}/part{i}", v, f, color=color, flat_shading=True, cast_shadow=False, receive_shadow=False
        )


def add_lights(scene) -> None:
    """A hemisphere light above the scene (at the origin it renders black with z up) and a
    low sun; viser's default lights and environment map are off."""
    scene.configure_default_lights(False)
    scene.configure_environment_map(None)
    scene.add_light_hemisphere(
        "/light/sky", sky_color=SKY, ground_color=(90, 84, 70), intensity=2.4, position=(0, 0, 100)
    )
    scene.add_light_ambient("/light/ambient", color=(255, 255, 255), intensity=1.0)  # no black faces
    scene.add_light_directional(
        "/light/sun", color=(255, 246, 230), intensity=2.4, wxyz=_look_down(0.9, 0.5), cast_shadow=False
    )


def _look_down(pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """A rotation tilting the light's axis down by ``pitch`` and round by ``yaw`` [rad]."""
    a = trimesh.transformations.euler_matrix(0.0, pitch, yaw)
    q = trimesh.transformations.quaternion_from_matrix(a)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


# -- the car -------------------------------------------------------------------------------

AXLE = (1.0, 0.0, 0.0)  # wheels turn about y: a cylinder's z axis rotated onto y
WHEEL_WXYZ = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)


@dataclass
class Car:
    """Handles of the car's parts; the car's frame has its origin at the front bumper on the
    lane centre, and the body extends along +x (it drives towards −x)."""

    frame: FrameHandle
    paint: list
    strips: list
    length: float

    y: float = 0.0  # its lane's centre

    def place(self, x_veh: float) -> None:
        self.frame.position = (x_veh, self.y, 0.0)

    def repaint(self, color: str) -> None:
        for part in self.paint:
            part.color = PAINT.get(color, PAINT[""])

    def light(self, state: int, t: float) -> None:
        """The light strip: dark when off, steady turquoise while cruising, slow pulses while
        yielding, quick flashes when about to go (turquoise: SAE J3134's ADS marker colour)."""
        if state == Ehmi.OFF:
            level = 0.0
        elif state == Ehmi.CRUISING:
            level = 0.45
        elif state == Ehmi.YIELDING:
            level = 0.55 + 0.45 * math.sin(2 * math.pi * 0.8 * t)
        else:
            level = 1.0 if (t * 3.0) % 1.0 < 0.5 else 0.1
        color = tuple(int(24 + level * (c - 24)) for c in (0, 235, 220))
        for s in self.strips:
            s.color = color


def add_car(
    scene, g: Geometry, name: str = "/car", length: float | None = None, y: float = 0.0, towards_plus_x: bool = False
) -> Car:
    """A car of the protocol's length (or ``length``) from boxes and cylinders (about 400
    faces), on the lane centred at ``y``, driving towards −x (or +x)."""
    L = g.vehicle_length if length is None else length
    turned = (0.0, 0.0, 0.0, 1.0) if towards_plus_x else (1.0, 0.0, 0.0, 0.0)  # half a turn about z
    frame = scene.add_frame(name, show_axes=False, position=(g.veh_start, y, 0.0), wxyz=turned)
    body = scene.add_box(f"{name}/body", dimensions=(L, 1.8, 0.72), position=(L / 2, 0, 0.66), color=PAINT[""])
    roof = scene.add_box(
        f"{name}/roof", dimensions=(0.44 * L, 1.56, 0.06), position=(0.55 * L, 0, 1.62), color=PAINT[""]
    )
    scene.add_box(f"{name}/cabin", dimensions=(0.5 * L, 1.6, 0.6), position=(0.55 * L, 0, 1.31), color=GLASS)
    scene.add_box(f"{name}/bumper", dimensions=(0.08, 1.84, 0.22), position=(0.0, 0, 0.38), color=(40, 40, 44))
    scene.add_box(f"{name}/rear_bumper", dimensions=(0.08, 1.84, 0.22), position=(L, 0, 0.38), color=(40, 40, 44))
    for side in (1, -1):
        scene.add_box(
            f"{name}/head{side}", dimensions=(0.04, 0.36, 0.14), position=(-0.01, side * 0.62, 0.8), color=HEADLIGHT
        )
        scene.add_box(
            f"{name}/tail{side}", dimensions=(0.04, 0.3, 0.12), position=(L + 0.01, side * 0.66, 0.84), color=TAILLIGHT
        )
        for i, x in enumerate((0.2 * L, 0.8 * L)):
            scene.add_cylinder(
                f"{name}/wheel{side}{i}",
                radius=0.33,
                height=0.24,
                color=TYRE,
                wxyz=WHEEL_WXYZ,
                position=(x, side * 0.82, 0.33),
                radial_segments=16,
                cast_shadow=False,
                receive_shadow=False,
            )
    strips = [  # the eHMI: a band above the windscreen and one across the grille
        scene.add_box(
            f"{name}/ehmi_roof", dimensions=(0.06, 1.4, 0.07), position=(0.33 * L, 0, 1.66), color=(24, 24, 24)
        ),
        scene.add_box(f"{name}/ehmi_front", dimensions=(0.04, 1.2, 0.06), position=(-0.02, 0, 0.6), color=(24, 24, 24)),
    ]
    return Car(frame, [body, roof], strips, L, y)


@dataclass
class Traffic:
    """The other road users' cars, placed from the trial time (core.traffic: each a function of it)."""

    users: tuple[RoadUser, ...]
    cars: list[Car]

    def place(self, t: float) -> None:
        for u, car in zip(self.users, self.cars, strict=True):
            car.place(u.scene_x(u.at(t)[0]))

    def show(self, visible: bool) -> None:
        for car in self.cars:
            if car.frame.visible != visible:
                car.frame.visible = visible

    def remove(self) -> None:
        for car in self.cars:
            car.frame.remove()


def add_traffic(scene, g: Geometry, users: tuple[RoadUser, ...], name: str = "/traffic") -> Traffic:
    """A car for each road user (yellow, white, black, silver in turn), hidden until placed."""
    cars = []
    for i, u in enumerate(users):
        car = add_car(scene, g, f"{name}/{i}", u.length, u.lane_y(g), u.direction == "opposite")
        for part in car.paint:
            part.color = TRAFFIC_PAINT[i % len(TRAFFIC_PAINT)]
        car.frame.visible = False
        cars.append(car)
    return Traffic(users, cars)


# -- people ----------------------------------------------------------------------------------

SKIN = (214, 170, 138)
CLOTHES = ((196, 160, 96), (72, 72, 78), (226, 224, 216), (146, 104, 74))  # none a car's red, green or blue


@dataclass
class Person:
    """Handles of a pedestrian's figure; its frame has its origin between the feet."""

    frame: FrameHandle

    def place(self, x: float, y: float, z: float = 0.0) -> None:
        self.frame.position = (x, y, z)

    def show(self, visible: bool) -> None:
        if self.frame.visible != visible:
            self.frame.visible = visible


def add_person(scene, name: str, clothes: tuple[int, int, int] = CLOTHES[0], height: float = 1.75) -> Person:
    """A person of ``height`` [m] from a few boxes and a sphere (legs, body, arms, head),
    facing across the road, hidden until placed."""
    h = height / 1.75  # the parts below are those of a 1.75 m figure
    frame = scene.add_frame(name, show_axes=False, visible=False)
    legs = (60, 62, 70)
    parts = (
        ("leg_l", (0.16, 0.14, 0.84), (-0.1, 0.0, 0.42), legs),  # the shoulders along the road
        ("leg_r", (0.16, 0.14, 0.84), (0.1, 0.0, 0.42), legs),
        ("body", (0.44, 0.26, 0.62), (0.0, 0.0, 1.15), clothes),
        ("arm_l", (0.1, 0.12, 0.6), (-0.28, 0.0, 1.13), clothes),
        ("arm_r", (0.1, 0.12, 0.6), (0.28, 0.0, 1.13), clothes),
    )
    for part, size, centre, color in parts:
        scene.add_box(
            f"{name}/{part}",
            dimensions=tuple(s * h for s in size),
            position=tuple(c * h for c in centre),
            color=color,
            cast_shadow=False,
            receive_shadow=False,
        )
    scene.add_icosphere(
        f"{name}/head", radius=0.12 * h, color=SKIN, subdivisions=2, position=(0.0, 0.0, 1.6 * h), cast_shadow=False
    )
    return Person(frame)
