from hypothesis import given
from hypothesis import strategies as st

from experiment.core.vehicle import VehicleParams, VehicleState, step_vehicle

P = VehicleParams()


def test_braking_stops_without_reversing_and_holds():
    s = VehicleState(20.0, 8.33, 0.0)
    for _ in range(900):
        s = step_vehicle(s, -4.0, 1 / 90, P)
    assert s.v == 0.0 and s.a == 0.0
    x = s.x
    s = step_vehicle(s, -4.0, 1 / 90, P)
    assert s.x == x  # at rest, braking holds it


def test_acceleration_follows_the_command_with_lag_and_jerk_limit():
    s = VehicleState(50.0, 5.0, 0.0)
    s1 = step_vehicle(s, 2.0, 1 / 90, P)
    assert 0 < s1.a < 2.0 and s1.a <= P.jerk_max / 90 + 1e-12
    for _ in range(90):
        s1 = step_vehicle(s1, 2.0, 1 / 90, P)
    assert abs(s1.a - 2.0) < 0.01


@given(st.floats(-100, 100), st.floats(0, 20), st.floats(-8, 3), st.floats(-50, 50))
def test_speed_stays_within_physical_limits(x, v, a, cmd):
    s = step_vehicle(VehicleState(x, v, a), cmd, 1 / 90, P)
    assert 0.0 <= s.v <= P.v_max and s.x <= x + 1e-12
