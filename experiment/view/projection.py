"""Where the participant's view looks from and through: the rig's wall screen, the eye,
and the exact off-axis (head-coupled) projection of a point onto the screen's pixels.

The browser computes the same frustum (web/participant.js, after Kooima's generalized
perspective projection); this module is its reference, for tests and for the screen
file. Positions are in the room frame of the tracker (x, y on the floor, z up, metres);
the protocol's calibration maps the room into the scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.params import ConfigError
from ..core.scene import Calibration
from ..wire.yamlfile import load_yaml

Vec = tuple[float, float, float]


@dataclass(frozen=True)
class Screen:
    """A rectangular screen by three corners (as seen by the viewer), its pixels, and the
    offset from the tracked point (a waist tracker) to the eyes."""

    lower_left: Vec = (2.0, 4.75, 0.0)  # [m] room frame: an 8 m wall 2 m ahead, the start mark at its left
    lower_right: Vec = (2.0, -3.25, 0.0)
    upper_left: Vec = (2.0, 4.75, 4.5)
    pixels: tuple[int, int] = (1920, 1080)
    eye_offset: Vec = (0.0, 0.0, 0.65)  # [m] tracked point -> eyes

    @property
    def width(self) -> float:
        return float(np.linalg.norm(np.subtract(self.lower_right, self.lower_left)))

    @property
    def height(self) -> float:
        return float(np.linalg.norm(np.subtract(self.upper_left, self.lower_left)))

    def in_scene(self, calibration: Calibration) -> Screen:
        """The same screen with its corners mapped from the room into the scene."""

        def move(p: Vec) -> Vec:
            x, y = calibration.to_scene(p[0], p[1])
            return (x, y, p[2])

        c, s = math.cos(calibration.yaw), math.sin(calibration.yaw)
        ox, oy, oz = self.eye_offset
        return Screen(
            move(self.lower_left),
            move(self.lower_right),
            move(self.upper_left),
            self.pixels,
            (c * ox - s * oy, s * ox + c * oy, oz),
        )

    def as_json(self) -> dict:
        return {"pa": list(self.lower_left), "pb": list(self.lower_right), "pc": list(self.upper_left)}


def eye(tracked: Vec, screen: Screen) -> Vec:
    """The eye point of a tracked position."""
    return (tracked[0] + screen.eye_offset[0], tracked[1] + screen.eye_offset[1], tracked[2] + screen.eye_offset[2])


def frustum(eye_at: Vec, screen: Screen, near: float = 0.05) -> dict:
    """The asymmetric frustum (left, right, bottom, top at distance ``near``) and the
    screen's basis: what a renderer needs for the exact projection from ``eye_at``."""
    pa, pb, pc, e = (
        np.asarray(v, dtype=float) for v in (screen.lower_left, screen.lower_right, screen.upper_left, eye_at)
    )
    vr = (pb - pa) / np.linalg.norm(pb - pa)
    vu = (pc - pa) / np.linalg.norm(pc - pa)
    vn = np.cross(vr, vu)
    vn /= np.linalg.norm(vn)
    va, vb, vc = pa - e, pb - e, pc - e
    d = -float(va @ vn)  # distance from the eye to the screen's plane
    if d <= 1e-6:
        raise ValueError("the eye is not in front of the screen")
    k = near / d
    return {
        "left": float(vr @ va) * k,
        "right": float(vr @ vb) * k,
        "bottom": float(vu @ va) * k,
        "top": float(vu @ vc) * k,
        "near": near,
        "distance": d,
        "right_axis": vr,
        "up_axis": vu,
        "normal": vn,
    }


def project(eye_at: Vec, point: Vec, screen: Screen) -> tuple[float, float]:
    """The pixel (column, row from the top-left corner) at which ``point`` appears on the
    screen for an eye at ``eye_at``: where the line of sight crosses the screen."""
    f = frustum(eye_at, screen)
    pa, e, p = (np.asarray(v, dtype=float) for v in (screen.lower_left, eye_at, point))
    ray = p - e
    along = float(ray @ -f["normal"])
    if along <= 1e-9:
        raise ValueError("the point is behind the eye")
    hit = e + ray * (f["distance"] / along)
    u = float((hit - pa) @ f["right_axis"]) / screen.width
    v = float((hit - pa) @ f["up_axis"]) / screen.height
    w, h = screen.pixels
    return u * w, (1.0 - v) * h


def load_screen(path: Path) -> Screen:
    """A screen file (YAML, see protocols/screen.yaml); errors name the file, the key and
    what is allowed."""
    path = Path(path)
    try:
        data, _ = load_yaml(path)  # strict: a key given twice is an error, not the second one
    except OSError as e:
        raise ConfigError(f"{path}: cannot read the screen file ({e.strerror})") from None
    if not isinstance(data, dict) or set(data) - {"screen", "eye_offset"} or "screen" not in data:
        raise ConfigError(f"{path}: expected the keys screen (and optionally eye_offset)")
    s = data["screen"]
    allowed = ("lower_left", "lower_right", "upper_left", "pixels")
    if not isinstance(s, dict) or set(s) != set(allowed):
        raise ConfigError(f"{path}: screen: expected exactly the keys {', '.join(allowed)}")

    def point(key: str, value, n: int = 3) -> tuple:
        if (
            not isinstance(value, list)
            or len(value) != n
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
            or any(abs(v) > 1000 for v in value)
        ):
            raise ConfigError(f"{path}: {key}: {value!r} is not allowed; expected {n} numbers [m], within ±1000")
        return tuple(float(v) for v in value)

    pixels = s["pixels"]
    if (
        not isinstance(pixels, list)
        or len(pixels) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) and 16 <= v <= 16384 for v in pixels)
    ):
        raise ConfigError(f"{path}: screen.pixels: {pixels!r} is not allowed; expected [width, height] in 16..16384")
    screen = Screen(
        point("screen.lower_left", s["lower_left"]),
        point("screen.lower_right", s["lower_right"]),
        point("screen.upper_left", s["upper_left"]),
        (pixels[0], pixels[1]),
        point("eye_offset", data.get("eye_offset", [0.0, 0.0, 0.65])),
    )
    right = np.subtract(screen.lower_right, screen.lower_left)
    up = np.subtract(screen.upper_left, screen.lower_left)
    if min(screen.width, screen.height) < 0.1 or abs(float(right @ up)) > 1e-3 * screen.width * screen.height:
        raise ConfigError(f"{path}: screen: the corners must span a rectangle at least 0.1 m wide and high")
    return screen
