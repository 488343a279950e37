import math

import numpy as np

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
    d, i_star = discounted_intention(Discount(), 10.0, 1.0, 9.5, Zone.NEAR, 1.0, 0.05)
    assert math.isclose(i_star, 0.9**0.5)
    d, i_star = discounted_intention(d, 9.5 + 6.5, 1.0, 9.5, Zone.NEAR, 1.0, 0.05)
    assert i_star > 0.5
    d, i_star = discounted_intention(d, 9.5 + 6.7, 1.0, 9.5, Zone.NEAR, 1.0, 0.05)
    assert i_star < 0.5


def test_discount_resets_on_moving_or_a_new_intention_and_not_on_the_road():
    d, _ = discounted_intention(Discount(), 20.0, 1.0, 10.0, Zone.NEAR, 1.0, 0.05)
    assert discounted_intention(d, 21.0, 1.0, None, Zone.NEAR, 1.0, 0.05) == (Discount(), 1.0)  # moving
    assert discounted_intention(d, 21.0, 1.0, 10.0, Zone.CROSSING, 1.0, 0.05)[1] == 1.0  # in the CZ
    d2, i_star = discounted_intention(d, 21.0, 0.5, 10.0, Zone.NEAR, 1.0, 0.05)  # released halfway
    assert d2.onset == 21.0 and i_star == 0.5
    d3, i_star = discounted_intention(d, 21.0, 0.98, 10.0, Zone.NEAR, 1.0, 0.05)  # trigger noise
    assert d3.onset == 10.0 and math.isclose(i_star, 0.9**11)
