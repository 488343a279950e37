"""Fitting a rig to what the tracker measured (``experiment calibrate``): the room→scene
transform from marks on the floor, and the wall's rectangle from its four corners.
Pure: measured points in, the fit and each point's residual out."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .scene import Calibration, Geometry

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


class Fit(NamedTuple):
    value: object  # a Calibration, or the wall's (lower_left, lower_right, upper_left)
    residuals: tuple[float, ...]  # [m] each measured point's distance from the fit

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(np.square(self.residuals))))


def floor_marks(g: Geometry) -> dict[str, tuple[float, float]]:
    """Scene (x along the road, y_ped) of the marks a lab tapes on its floor by default: the
    start mark and the crosswalk's four corners at the kerbs."""
    e, k = g.crosswalk_edge, g.kerb
    return {
        "start mark": (0.0, g.ped_start),
        "near kerb, left edge of the crosswalk": (-e, k),
        "near kerb, right edge of the crosswalk": (e, k),
        "far kerb, right edge of the crosswalk": (e, -k),
        "far kerb, left edge of the crosswalk": (-e, -k),
    }


def fit_calibration(room: list[tuple[float, float]], scene: list[tuple[float, float]]) -> Fit:
    """The rigid transform scene = R(yaw)·room + offset that fits the pairs best (least
    squares, Kabsch in the plane); three or more marks, not all on one line."""
    p, q = np.asarray(room, dtype=float), np.asarray(scene, dtype=float)
    if p.shape != q.shape or p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError(f"need three or more marks measured in the room and known in the scene (got {len(p)})")
    pc, qc = p - p.mean(axis=0), q - q.mean(axis=0)
    if np.linalg.matrix_rank(pc, tol=0.05) < 2:
        raise ValueError("the marks measured lie on one line (or on one spot): the rotation is undetermined")
    cross = float(np.sum(pc[:, 0] * qc[:, 1] - pc[:, 1] * qc[:, 0]))
    dot = float(np.sum(pc[:, 0] * qc[:, 0] + pc[:, 1] * qc[:, 1]))
    yaw = math.atan2(cross, dot)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    offset = q.mean(axis=0) - rot @ p.mean(axis=0)
    cal = Calibration(yaw=yaw, offset_x=float(offset[0]), offset_y=float(offset[1]))
    fitted = p @ rot.T + offset
    return Fit(cal, tuple(float(d) for d in np.linalg.norm(fitted - q, axis=1)))


def fit_wall(lower_left: ArrayLike, lower_right: ArrayLike, upper_right: ArrayLike, upper_left: ArrayLike) -> Fit:
    """The rectangle nearest to the four measured corners of the projected image (room frame):
    its centre their mean, its sides their averages made square; a screen file's three corners."""
    ll, lr, ur, ul = (np.asarray(v, dtype=float) for v in (lower_left, lower_right, upper_right, upper_left))
    centre = (ll + lr + ur + ul) / 4.0
    right = ((lr - ll) + (ur - ul)) / 2.0
    up = ((ul - ll) + (ur - lr)) / 2.0
    width, height = float(np.linalg.norm(right)), float(np.linalg.norm(up))
    if min(width, height) < 0.1:
        raise ValueError("the corners span less than 0.1 m: measure the four corners of the projected image")
    ex = right / width
    up_perp = up - (up @ ex) * ex  # square the corners
    ey = up_perp / np.linalg.norm(up_perp)
    corners = [centre + sx * width / 2 * ex + sy * height / 2 * ey for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    residuals = tuple(float(np.linalg.norm(c - m)) for c, m in zip(corners, (ll, lr, ur, ul)))
    value = tuple(tuple(round(float(v), 4) for v in c) for c in (corners[0], corners[1], corners[3]))
    return Fit(value, residuals)
