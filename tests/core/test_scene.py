import math

from hypothesis import given
from hypothesis import strategies as st

from experiment.core.scene import (
    Calibration,
    Geometry,
    Zone,
    pedestrian_in_collision_zone,
    pedestrian_passed,
    vehicle_in_collision_zone,
    vehicle_passed,
    zone,
)

G = Geometry()


def test_zones_follow_the_spec_boundaries():
    assert zone(4.25, G) is Zone.SAFE
    assert zone(3.01, G) is Zone.SAFE
    assert zone(3.0, G) is Zone.NEAR
    assert zone(1.76, G) is Zone.NEAR
    assert zone(1.75, G) is Zone.CROSSING
    assert zone(0.0, G) is Zone.CROSSING
    assert zone(-1.75, G) is Zone.CROSSING
    assert zone(-1.76, G) is Zone.PASSED


def test_collision_zone_and_passing():
    assert G.stop_line == 3.5 and G.vehicle_clear == -6.0
    assert not vehicle_in_collision_zone(1.51, G)
    assert vehicle_in_collision_zone(1.5, G) and vehicle_in_collision_zone(-6.0, G)
    assert not vehicle_in_collision_zone(-6.01, G) and vehicle_passed(-6.01, G)
    assert pedestrian_in_collision_zone(1.75, G) and not pedestrian_in_collision_zone(1.8, G)
    assert pedestrian_passed(-1.8, G) and not pedestrian_passed(-1.7, G)


@given(st.floats(-3.2, 3.2), st.floats(-5, 5), st.floats(-5, 5), st.floats(-10, 10), st.floats(-10, 10))
def test_calibration_round_trip(yaw, ox, oy, x, y):
    c = Calibration(yaw, ox, oy)
    back = c.to_room(*c.to_scene(x, y))
    assert math.isclose(back[0], x, abs_tol=1e-9) and math.isclose(back[1], y, abs_tol=1e-9)


def test_calibration_rotates_the_room_into_the_scene():
    c = Calibration(yaw=math.pi / 2, offset_x=1.0, offset_y=2.0)
    sx, sy = c.to_scene(1.0, 0.0)  # room x points along scene y after a quarter turn
    assert math.isclose(sx, 1.0, abs_tol=1e-12) and math.isclose(sy, 3.0)
