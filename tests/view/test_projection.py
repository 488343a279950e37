"""The off-axis projection's reference math and the screen file."""

import math
from pathlib import Path

import numpy as np
import pytest

from experiment.core.params import ConfigError
from experiment.core.scene import Calibration
from experiment.view.projection import Screen, eye, frustum, load_screen, project

ROOT = Path(__file__).resolve().parents[2]
WALL = Screen()


def test_a_point_on_the_screen_lands_on_its_own_pixel_from_any_eye():
    corner_right_top = (2.0, -3.25, 4.5)
    for e in ((0.0, 0.0, 1.65), (-1.0, 2.0, 1.2), (0.5, -3.0, 2.0)):
        assert project(e, WALL.lower_left, WALL) == pytest.approx((0.0, 1080.0), abs=1e-6)
        assert project(e, corner_right_top, WALL) == pytest.approx((1920.0, 0.0), abs=1e-6)
        assert project(e, (2.0, 0.75, 2.25), WALL) == pytest.approx((960.0, 540.0), abs=1e-6)


def test_the_frustum_is_asymmetric_off_centre_and_matches_the_projection():
    f = frustum((0.0, 0.75, 1.65), WALL)
    assert f["left"] == pytest.approx(-f["right"])  # centred across
    assert f["distance"] == pytest.approx(2.0)
    g = frustum((0.0, 2.75, 1.65), WALL)
    assert g["right"] > -g["left"]  # the eye moved left: more of the screen to its right
    # the pixel of a far point from the frustum agrees with the line-of-sight construction
    p, e = (40.0, -1.0, 0.8), (0.0, 2.75, 1.65)
    u, v = project(e, p, WALL)
    d = np.subtract(p, e)
    x_n = -d[1] / d[0] * g["near"]  # screen right is -y, the normal +x: a point at depth d[0]
    y_n = d[2] / d[0] * g["near"]
    assert u == pytest.approx((x_n - g["left"]) / (g["right"] - g["left"]) * 1920, abs=1e-6)
    assert v == pytest.approx((g["top"] - y_n) / (g["top"] - g["bottom"]) * 1080, abs=1e-6)


def test_calibration_moves_the_screen_and_the_eye_offset_with_the_room():
    cal = Calibration(yaw=math.pi / 2, offset_x=1.0, offset_y=-2.0)
    s = WALL.in_scene(cal)
    assert s.lower_left == pytest.approx((1.0 - 4.75, -2.0 + 2.0, 0.0))
    assert s.width == pytest.approx(8.0) and s.height == pytest.approx(4.5)
    assert eye((0.0, 4.25, 1.0), WALL) == pytest.approx((0.0, 4.25, 1.65))


def test_the_repository_screen_file_is_the_default_wall():
    assert load_screen(ROOT / "protocols" / "screen.yaml") == WALL


@pytest.mark.parametrize(
    "text, words",
    [
        ("screen: {lower_left: [0, 0, 0]}", "expected exactly the keys"),
        (
            "screen: {lower_left: [2, 4], lower_right: [2, -4, 0], upper_left: [2, 4, 4.5], pixels: [640, 360]}",
            "screen.lower_left",
        ),
        (
            "screen: {lower_left: [2, 4, 0], lower_right: [2, -4, 0], upper_left: [2, 4, 4.5], pixels: [640, 0]}",
            "screen.pixels",
        ),
        (
            "screen: {lower_left: [2, 4, 0], lower_right: [2, -4, 0], upper_left: [2, 0, 4.5], pixels: [640, 360]}",
            "rectangle",
        ),
        ("screen: [1, 2", "not valid YAML"),
        (
            "screen: {lower_left: [2, 4, 0], lower_right: [2, -4, 0], upper_left: [2, 4, 4.5], pixels: [640, 360]}\n"
            "eye_offset: [0, 0, .nan]",
            "eye_offset",
        ),
    ],
)
def test_a_bad_screen_file_names_the_file_and_the_key(tmp_path, text, words):
    f = tmp_path / "s.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_screen(f)
    assert str(f) in str(e.value) and words in str(e.value)
