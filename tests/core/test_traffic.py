"""Other road users: scripted vehicles as pure functions of trial time, in the loop's conflict
flag and its start request, and unchanged trials without them."""

import itertools
import math
from dataclasses import replace

import pytest

from experiment.core import traffic
from experiment.core.loop import Inputs, TrackerSample, initial_world, step, trial_from_request
from experiment.core.params import ConfigError
from experiment.core.scene import Geometry
from experiment.core.traffic import RoadUser, platoon

G = Geometry(lanes=2)


def test_a_vehicle_that_keeps_its_speed_and_one_that_yields_at_the_line_stands_and_drives_on():
    steady = RoadUser(distance=50.0, speed=10.0)
    assert steady.at(0.0) == (50.0, 10.0) and steady.at(2.5) == (25.0, 10.0) and steady.at(8.0) == (-30.0, 10.0)
    y = RoadUser(distance=50.0, speed=10.0, yields=True, decel=2.0, wait=3.0, accel=1.0, stop_at=3.5)
    t_brake = (50.0 - 3.5 - 100.0 / 4.0) / 10.0  # 2.15 s: then 5 s of braking to the line
    assert y.at(t_brake)[0] == pytest.approx(50.0 - 10.0 * t_brake)
    x, v = y.at(t_brake + 5.0)
    assert x == pytest.approx(3.5) and v == pytest.approx(0.0, abs=1e-12)
    assert y.at(t_brake + 7.9) == pytest.approx((3.5, 0.0))  # stands for 3 s
    x, v = y.at(t_brake + 8.0 + 10.0)  # 10 s of driving off at 1 m/s²: back at its speed
    assert v == pytest.approx(10.0) and x == pytest.approx(3.5 - 50.0)
    ts = [i / 90 for i in range(90 * 25)]
    xs = [y.at(t)[0] for t in ts]
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(xs))  # never backwards
    close = RoadUser(distance=8.0, speed=10.0, yields=True, decel=2.0, stop_at=3.5)  # too close: brakes harder
    assert close.phases[1].t == 0.0 and close.at(close.phases[2].t) == pytest.approx((3.5, 0.0))


def test_a_platoon_keeps_its_time_gaps_rear_to_front_and_one_of_it_yields():
    cars = platoon([2.0, 3.0], yielding=1, lane=1, direction="opposite", distance=40.0, speed=10.0, length=4.0)
    assert [c.distance for c in cars] == [40.0, 40.0 + 4.0 + 20.0, 64.0 + 4.0 + 30.0]
    assert [c.yields for c in cars] == [False, True, False] and {c.lane for c in cars} == {1}
    rear_passes = (cars[0].distance + 4.0) / 10.0
    assert cars[1].distance / 10.0 - rear_passes == pytest.approx(2.0)  # the gap a pedestrian sees, in s
    assert cars[0].scene_x(40.0) == -40.0 and RoadUser().scene_x(40.0) == 40.0


def test_a_pedestrian_on_a_road_users_lane_while_it_is_in_the_crosswalk_is_a_conflict():
    u = RoadUser(lane=1, distance=10.0, speed=10.0)
    lane1 = -G.lane_width  # the pedestrian at the centre of lane 1
    assert traffic.in_conflict((u,), 1.0, lane1, G)  # front at the crossing
    assert not traffic.in_conflict((u,), 1.0, 0.0, G)  # on lane 0
    assert not traffic.in_conflict((u,), 0.0, lane1, G)  # 10 m away
    assert traffic.distance_to(u, 0.0, 0.0, lane1, G) == 0.0
    assert traffic.distance_to(u, 10.0, 0.0, 0.0, G) == pytest.approx(math.hypot(10.0, G.lane_width))


def _request(**more):
    return {"command": "start", "algorithm": "rbdm", "geometry": {"lanes": 2}, **more}


def test_the_start_request_carries_road_users_on_lanes_of_the_street():
    trial, _ = trial_from_request(_request(traffic=[{"lane": 1, "distance": 30.0}]))
    assert trial.traffic == (RoadUser(lane=1, distance=30.0),)
    with pytest.raises(ConfigError, match=r"start.traffic\[0\].lane: 2 is not allowed; the street has lanes 0 to 1"):
        trial_from_request(_request(traffic=[{"lane": 2}]))
    with pytest.raises(
        ConfigError, match=r"start.traffic\[0\].colour: unknown key 'colour'; allowed keys: lane, direction"
    ):
        trial_from_request(_request(traffic=[{"colour": "red"}]))
    with pytest.raises(ConfigError, match=r"start\.traffic: expected a list"):
        trial_from_request(_request(traffic={"lane": 1}))


def _run(trial, y_of_t, ticks=900):
    w, records = initial_world(trial), []
    for k in range(ticks):
        t = k / trial.rate
        w, _, r = step(w, Inputs(TrackerSample(t, 0.0, y_of_t(t)), None), trial)
        records.append(r)
        if w.end:
            break
    return w, records


def test_a_pedestrian_who_walks_into_a_road_user_flags_the_trial_and_the_vehicle_under_test_is_untouched():
    u = RoadUser(lane=1, direction="opposite", distance=30.0, speed=10.0)  # at the crossing at t = 3 s

    def walk(t):  # across both lanes: on lane 1 from t ≈ 4.6 s
        return max(Geometry().ped_start - 1.2 * t, -6.0)

    plain = trial_from_request(_request())[0]
    late = replace(plain, traffic=(replace(u, distance=30.0 + 10.0 * 2.5),))  # in the crosswalk at t ≈ 5.5 s
    early = replace(plain, traffic=(u,))  # long gone when the pedestrian reaches lane 1
    w0, r0 = _run(plain, walk)
    w1, r1 = _run(late, walk)
    w2, r2 = _run(early, walk)
    assert "traffic_conflict" in w1.flags and "traffic_conflict" not in w2.flags + w0.flags
    assert r0 == r1 == r2  # the vehicle under test's ticks do not depend on scripted traffic


def test_a_road_users_metrics_over_a_trial_by_hand():
    u = RoadUser(lane=1, distance=30.0, speed=10.0)
    t = [k * 0.5 for k in range(11)]  # its front at 30, 25, ... 0 (t = 3 s), ... -20 m
    y = -G.lane_width + 1.0  # standing on its lane, 1 m off its centre towards the start
    (m,) = traffic.road_user_metrics((u,), t, [0.0] * len(t), [y] * len(t), G)
    assert m["TTC_min"] == pytest.approx(0.1) and m["distance_min"] == pytest.approx(1.0) and m["conflict"]
    (far,) = traffic.road_user_metrics((u,), t, [0.0] * len(t), [G.ped_start] * len(t), G)  # on the kerb
    assert far["distance_min"] == pytest.approx(G.ped_start + G.lane_width) and not far["conflict"]
    (past,) = traffic.road_user_metrics((u,), t, [0.0] * len(t), [-9.0] * len(t), G)  # across its lane already
    assert math.isnan(past["TTC_min"])


def test_the_gap_a_pedestrian_accepts_counts_every_vehicle_on_every_lane_by_hand():
    from types import SimpleNamespace as Tick

    users = (RoadUser(lane=1, distance=10.0, speed=10.0, length=4.0), RoadUser(lane=1, distance=60.0, speed=10.0))
    ticks = [
        Tick(t=k / 10, y_ped=G.kerb + 1.0 if k < 30 else G.kerb - 0.1, x_veh=80.0 - k, intention=float(20 <= k < 30))
        for k in range(100)
    ]  # the first car's rear leaves the crossing at 1.4 s, the second's front reaches it at 6 s, the test car's at 8 s
    m = traffic.crossing_metrics(users, ticks, G)
    assert m["crossing_start"] == pytest.approx(3.0) and m["accepted_gap"] == pytest.approx(6.0 - 1.4)
    assert m["button_held"] == pytest.approx(1.0)
    stays = traffic.crossing_metrics(users, [r for r in ticks if r.t < 3.0], G)
    assert math.isnan(stays["crossing_start"]) and math.isnan(stays["accepted_gap"])
