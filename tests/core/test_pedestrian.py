import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from experiment.core.pedestrian import (
    Discount,
    EstimatorParams,
    crossing_speed,
    discounted_intention,
    initial_estimate,
    ttc_mpc,
    update_estimate,
)
from experiment.core.scene import Zone


def test_sigmoid_of_eq1():
    assert math.isclose(crossing_speed(1.0, 1.4, 1.0), 0.7)  # TTC = c: half of v_ref
    assert math.isclose(crossing_speed(3.0, 1.4, 1.0), 1.4 / (1 + math.exp(-2.0)))
    assert crossing_speed(-1e6, 1.4, 1.0) == 0.0 and crossing_speed(1e6, 1.4, 1.0) == 1.4


def test_ttc_mpc_of_eq2_with_speed_floor():
    assert math.isclose(ttc_mpc(30.0, 10.0, 2.8, 1.4), 3.0 - 2.0)
    assert math.isclose(ttc_mpc(5.0, 0.0, 0.0, 1.4), 50.0)  # v_veh floored at 0.1 m/s


def _track(ys, noise=0.005, seed=0, p=EstimatorParams()):
    rng = np.random.default_rng(seed)
    dt = 1 / 90
    e = initial_estimate(ys[0], 0.0, 0.0, p)
    out = []
    for k, y in enumerate(ys[1:], 1):
        e = update_estimate(e, y + rng.normal(0, noise), 0.0, k * dt, k * dt, p)
        out.append(e)
    return out


def test_estimator_holds_a_standing_person_still_despite_tracker_noise():
    est = _track(np.full(900, 2.2))
    assert max(abs(e.v) for e in est[90:]) < 0.1  # below the standstill threshold
    assert est[-1].standing_still(899 / 90, EstimatorParams())


def test_estimator_follows_a_walking_person_within_a_few_tenths_of_a_second():
    dt, v = 1 / 90, 1.3
    ys = [3.0 - v * k * dt for k in range(270)]
    est = _track(ys)
    assert abs(est[-1].v - v) < 0.1 and abs(est[-1].y - ys[-1]) < 0.02
    assert next(k for k, e in enumerate(est) if e.v > 0.1) * dt < 0.3
    assert all(e.still_since is None for e in est[45:])


def test_discount_of_eq10_starts_at_the_standstill_and_halves_in_6_6_s():
    d, i_star = discounted_intention(Discount(), 10.0, 1.0, 9.5, Zone.NEAR, 1.0, 0.25)
    assert math.isclose(i_star, 0.9**0.5)
    d, i_star = discounted_intention(d, 9.5 + 6.5, 1.0, 9.5, Zone.NEAR, 1.0, 0.25)
    assert i_star > 0.5
    d, i_star = discounted_intention(d, 9.5 + 6.7, 1.0, 9.5, Zone.NEAR, 1.0, 0.25)
    assert i_star < 0.5


def test_discount_resets_on_moving_or_a_change_of_mind_and_not_on_the_road():
    d, _ = discounted_intention(Discount(), 20.0, 1.0, 10.0, Zone.NEAR, 1.0, 0.25)
    assert discounted_intention(d, 21.0, 1.0, None, Zone.NEAR, 1.0, 0.25) == (Discount(), 1.0)  # moving
    assert discounted_intention(d, 21.0, 1.0, 10.0, Zone.CROSSING, 1.0, 0.25)[1] == 1.0  # in the CZ
    d2, i_star = discounted_intention(d, 21.0, 0.5, 10.0, Zone.NEAR, 1.0, 0.25)  # released halfway
    assert d2.onset == 21.0 and i_star == 0.5
    d3, i_star = discounted_intention(d, 21.0, 0.94, 10.0, Zone.NEAR, 1.0, 0.25)  # the jitter
    assert d3.onset == 10.0 and math.isclose(i_star, 0.97 * 0.9**11)  # the held value: the mean since t_s


def test_a_deadlock_onset_starts_the_discount_only_once_the_vehicle_waits_too():
    # the pedestrian stands from t = 10 with the button held; the car approaches, stops at t = 14
    d, i_star = discounted_intention(Discount(), 12.0, 1.0, 10.0, Zone.NEAR, 1.0, 0.25, 4.0, 0.5)
    assert (d, i_star) == (Discount(), 1.0)  # no deadlock while the car moves: not discounted
    d, i_star = discounted_intention(d, 14.0, 1.0, 10.0, Zone.NEAR, 1.0, 0.25, 0.3, 0.5)
    assert d.onset == 14.0 and i_star == 1.0  # t_s: the first decision of the deadlock
    d, i_star = discounted_intention(d, 20.7, 1.0, 10.0, Zone.NEAR, 1.0, 0.25, 0.0, 0.5)
    assert i_star < 0.5  # 6.6 s later, as from a standstill in the paper's reading
    d, i_star = discounted_intention(d, 21.0, 1.0, 10.0, Zone.NEAR, 1.0, 0.25, 2.0, 0.5)
    assert d.onset == 14.0 and i_star < 0.5  # begun, it runs on as the car drives off: no stop-and-go
    d, i_star = discounted_intention(d, 21.1, 0.2, 10.0, Zone.NEAR, 1.0, 0.25, 2.0, 0.5)
    assert (d, i_star) == (Discount(), 0.2)  # a change of mind while the car moves waits for a new deadlock
    # in the paper's reading (any speed) t_s is the standstill's onset, whatever the car does
    d, i_star = discounted_intention(Discount(), 12.0, 1.0, 10.0, Zone.NEAR, 1.0, 0.25, 4.0)
    assert d.onset == 10.0 and math.isclose(i_star, 0.9**2)


def _hold(values, band=0.25, dt=0.1, zone=Zone.NEAR):
    """I* over a standstill from t = 0 with the intention samples ``values`` at period dt."""
    d, out = Discount(), []
    for k, v in enumerate(values):
        d, i_star = discounted_intention(d, k * dt, float(v), 0.0, zone, 1.0, band)
        out.append((d.onset, i_star))
    return out


@settings(max_examples=200, deadline=None)
@given(
    held=st.floats(0.1, 0.9),
    noise=st.lists(st.floats(-0.1, 0.1), min_size=20, max_size=200),
)
def test_trigger_noise_of_a_tenth_around_a_held_value_never_restarts_the_discount(held, noise):
    out = _hold([held + n for n in noise])
    assert all(onset == 0.0 for onset, _ in out)  # the standstill's onset, throughout
    t = (len(noise) - 1) * 0.1
    assert out[-1][1] == pytest.approx(np.mean([held + n for n in noise]) * 0.9**t, abs=1e-9)


@pytest.mark.parametrize("before, after", [(1.0, 0.0), (0.0, 1.0), (0.95, 0.6), (0.3, 0.9)])
def test_a_change_of_mind_restarts_the_discount_within_one_decision(before, after):
    rng = np.random.default_rng(3)
    values = np.clip(np.r_[np.full(60, before), np.full(30, after)] + rng.uniform(-0.1, 0.1, 90), 0.0, 1.0)
    out = _hold(values)
    assert {onset for onset, _ in out[:60]} == {0.0}
    assert out[60][0] == pytest.approx(6.0)  # restarted at the change, from the new value
    assert {onset for onset, _ in out[60:]} == {out[60][0]}
    assert out[-1][1] == pytest.approx(np.mean(values[60:]) * 0.9**2.9, abs=1e-9)


def test_a_person_pressing_with_a_jittering_trigger_is_discounted_below_one_half_in_7_s():
    """Eq. (10)'s deadlock breaker acts with a real trigger: the issue's noise (1.0 ↔ 0.9)."""
    rng = np.random.default_rng(0)
    out = _hold(np.clip(1.0 - rng.uniform(0.0, 0.2, 70), 0, 1), dt=0.1)
    assert out[-1][1] < 0.5 and {onset for onset, _ in out} == {0.0}
