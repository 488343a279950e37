"""Several pedestrians in one interaction (issue 25): the loop's companions, the rules over all of
them, IAMPDM with one model each, the simulated groups and the group's metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiment.core.algorithms import make
from experiment.core.algorithms.base import Decision, Observation
from experiment.core.algorithms.iampdm_group import GroupIampdm
from experiment.core.algorithms.restrictive import MostRestrictive
from experiment.core.companions import make_companion, make_group, metrics_of_group
from experiment.core.loop import Trial
from experiment.core.params import ConfigError
from experiment.core.people import closed_loop_ticks, make_person
from experiment.core.scene import (
    CROSSING,
    NEAR,
    SAFE,
    Geometry,
    pedestrian_in_collision_zone,
    vehicle_in_collision_zone,
)
from experiment.core.script import GROUPS, CompanionScript, Script

G = Geometry()


def group_trial(algorithm: str, group: str, pedestrians: int, seed: int):
    person, companions, sides = make_group(group, seed, pedestrians, G)
    trial = Trial(make(algorithm, None, G, pedestrians=pedestrians), G, companions=sides)
    return list(closed_loop_ticks(trial, person, companions=companions))


def both_in_collision_zone(ticks) -> int:
    """Ticks with the vehicle and any pedestrian in the collision zone (as the loop estimated them)."""
    hits = 0
    for tick in ticks:
        r = tick.record
        ys = [r.y_ped, *(c.estimate.y for c in tick.world.others if c.estimate is not None)]
        hits += vehicle_in_collision_zone(r.x_veh, G) and any(pedestrian_in_collision_zone(y, G) for y in ys)
    return hits


def obs(y: float, zone=NEAR, intention: float = 1.0, others=()) -> Observation:
    return Observation(1.0, 30.0, 8.0, 0.0, y, 0.0, zone, intention, None, 4.0, False, False, others)


def test_the_most_restrictive_pedestrians_decision_is_applied_and_each_keeps_its_memory():
    class Inner:
        name, period = "fake", 0.0

        def initial_memory(self):
            return 0

        def decide(self, m, o):
            return m + 1, Decision(-o.y_ped, f"for {o.y_ped}")

    policy = MostRestrictive(Inner(), 3)
    memory, d = policy.decide(policy.initial_memory(), obs(1.0, others=(obs(3.0), obs(2.0))))
    assert memory == (1, 1, 1)
    assert (d.accel, d.status) == (-3.0, "for 3.0")


@pytest.mark.parametrize("algorithm", ["rbdm", "nia", "iampdm"])
def test_a_companion_who_crosses_alone_is_yielded_to(algorithm):
    """The first pedestrian stays back; the companion crosses in front of the car: every algorithm
    acts for them, as it would for the first one, and no one is ever in the crosswalk with the car."""
    first = make_person("crossing", 3, G, script=Script(intent="after"))
    companion = make_companion(CompanionScript(Script(intent="before"), offset=1.0), 11, first)
    trial = Trial(make(algorithm, None, G, pedestrians=2), G, companions=("near",))
    ticks = list(closed_loop_ticks(trial, first, companions=(companion,)))
    assert both_in_collision_zone(ticks) == 0
    m = metrics_of_group(ticks, G)
    crossed = [t for t in ticks if t.world.others[0].estimate.y < -G.kerb]
    assert crossed, "the companion crossed"
    passed_car = [t for t in ticks if t.record.x_veh < G.vehicle_clear]
    assert not passed_car or crossed[0].record.t < passed_car[0].record.t  # they crossed first
    assert min(t.record.v_veh for t in ticks) < 4.0  # the car slowed or stopped for them
    assert not math.isnan(m["pedestrians"][1]["T_end"])


@pytest.mark.parametrize("pedestrians", [2, 3, 4])
@pytest.mark.parametrize("algorithm", ["rbdm", "nia", "iampdm"])
def test_every_group_script_in_closed_loop_never_puts_the_car_and_a_pedestrian_in_the_collision_zone(
    algorithm, pedestrians
):
    for group in GROUPS:
        for seed in range(2):
            ticks = group_trial(algorithm, group, pedestrians, seed)
            assert ticks[-1].world.end == "complete", (group, seed)
            assert both_in_collision_zone(ticks) == 0, (group, seed)
            m = metrics_of_group(ticks, G)
            assert len(m["pedestrians"]) == pedestrians
            # the group's T_end is the last interaction's: the loop's own, where the trial ended
            assert m["T_end"] == pytest.approx(max(p["T_end"] for p in m["pedestrians"]))
            assert m["T_end"] <= ticks[-1].world.t_end + 1 / 90 + 1e-9


def test_a_companion_on_the_opposite_kerb_is_seen_from_their_own_kerb():
    ticks = group_trial("rbdm", "opposite_kerbs", 2, 0)
    ys = [t.world.others[0].estimate.y for t in ticks]
    assert ys[0] == pytest.approx(G.ped_start, abs=0.05)  # on their own start mark, not beyond the road
    assert min(ys) < -G.kerb  # ... and across, on the first pedestrian's side
    assert ticks[0].record.tracker_y > 0  # the first pedestrian's own raw position is not mirrored


def test_a_follower_steps_onto_the_road_after_the_leader():
    ticks = group_trial("rbdm", "leader_follower", 2, 1)
    leader = next(t.record.t for t in ticks if t.record.zone == CROSSING)
    follower = next(t.record.t for t in ticks if t.world.others[0].estimate.y <= G.kerb)
    assert follower > leader


def test_a_trial_of_several_pedestrians_needs_an_algorithm_made_for_them_and_one_lane_for_the_far_kerb():
    with pytest.raises(ConfigError, match="made for one"):
        Trial(make("rbdm", None, G), G, companions=("near",))
    with pytest.raises(ConfigError, match="allowed: up to 3 of near, opposite"):
        Trial(make("rbdm", None, G, pedestrians=2), G, companions=("left",))
    two = Geometry(lanes=2)
    with pytest.raises(ConfigError, match="one lane"):
        Trial(make("nia", None, two, pedestrians=2), two, companions=("opposite",))
    with pytest.raises(ValueError, match="allowed: 1 to 4"):
        make_group("late_joiner", 0, 5, G)
    with pytest.raises(ConfigError, match="allowed: 1 to 4"):
        make("iampdm", None, G, pedestrians=5)


def test_iampdm_labels_a_plan_by_the_pedestrians_it_passes_ahead_of_and_guesses_each_class():
    """Two pedestrians who want to cross, the car 20 m out: with the first on the road, the guesses
    yield to both, or let the first cross and go before the second (going at once cannot pass
    ahead of the one on the road); with the first still at the kerb, going passes ahead of both."""
    alg = GroupIampdm(pedestrians=2)

    def labels(x_veh, first, second):
        o = Observation(1.0, x_veh, 8.0, 0.0, *first, 1.0, None, 3.0, False, False)
        o = o._replace(others=(o._replace(y_ped=second[0], v_ped=second[1], zone=second[2]),))
        _, _, scale = alg.intentions(alg.initial_memory(), o)
        pb = alg.problem(o, scale)
        plans = [alg.solve(alg._cold, alg.guess(c, pb), pb) for c in range(3)]
        assert all(np.all(np.isfinite(s.z)) for s in plans)
        return [alg.homotopy(alg.guess(c, pb)) for c in range(3)]

    assert labels(20.0, (1.0, 1.3, CROSSING), (2.4, 0.0, NEAR)) == [0, 1, 1]
    assert labels(15.0, (1.9, 0.5, NEAR), (4.0, 0.0, SAFE)) == [0, 0, 2]
    assert [alg.class_name(c) for c in range(3)] == ["yield", "ahead_of_1", "go"]


@pytest.mark.slow
@pytest.mark.parametrize("pedestrians", [2, 3, 4])
@pytest.mark.parametrize("algorithm", ["rbdm", "nia", "iampdm"])
def test_500_group_trials_never_put_the_car_and_a_pedestrian_in_the_collision_zone(algorithm, pedestrians):
    """Issue 25's acceptance: 500 trials per algorithm and group size, over every group script."""
    groups, hits, ends = list(GROUPS), 0, {}
    for i in range(500):
        ticks = group_trial(algorithm, groups[i % len(groups)], pedestrians, 1000 + i)
        hits += both_in_collision_zone(ticks)
        ends[ticks[-1].world.end] = ends.get(ticks[-1].world.end, 0) + 1
    assert hits == 0
    assert ends == {"complete": 500}


@pytest.mark.parametrize(
    "value, message",
    [
        ([{"tracker": "p1", "joystick": "p1"}], "expected a list of 2 to 4 pedestrians"),
        ("p1,p2", "expected a list of 2 to 4 pedestrians"),
        ([{"tracker": "p1", "joystick": "p1"}, {"tracker": "p2"}], "start.pedestrians[1].joystick: required"),
        ([{"tracker": "p1", "joystick": "p1"}, {"tracker": "a/b", "joystick": "p2"}], "pedestrians[1].tracker: 'a/b'"),
        ([{"tracker": "p1", "joystick": "p1", "kerb": "opposite"}, {"tracker": "p2", "joystick": "p2"}],
         "start.pedestrians[0].kerb: 'opposite' is not allowed; allowed: near"),
        ([{"tracker": "p1", "joystick": "p1"}, {"tracker": "p2", "joystick": "p2", "kerb": "left"}],
         "allowed: near, opposite"),
        ([{"tracker": "p1", "joystick": "p1"}, {"tracker": "p1", "joystick": "p2"}], "each pedestrian needs their own"),
        ([{"tracker": "p1", "joystick": "p1"}, {"tracker": "p2", "joystick": "p2", "seat": 1}],
         "start.pedestrians[1].seat: unknown key; allowed: tracker, joystick, kerb"),
    ],
)  # fmt: skip
def test_a_start_requests_pedestrians_are_checked_naming_the_field_and_what_is_allowed(value, message):
    from experiment.core.loop import trial_from_request

    with pytest.raises(ConfigError) as e:
        trial_from_request({"v": 1, "command": "start", "algorithm": "rbdm", "pedestrians": value})
    assert message in str(e.value)


def test_a_start_request_with_pedestrians_builds_a_trial_of_them():
    from experiment.core.loop import scene_message, trial_from_request

    group = [{"tracker": "p1", "joystick": "p1"}, {"tracker": "p2", "joystick": "p2", "kerb": "opposite"}]
    trial, info = trial_from_request({"v": 1, "command": "start", "algorithm": "nia", "pedestrians": group})
    assert trial.companions == ("opposite",) and trial.algorithm.pedestrians == 2
    assert scene_message(trial, info)["pedestrians"][1] == {"tracker": "p2", "joystick": "p2", "kerb": "opposite"}
    trial, info = trial_from_request({"v": 1, "command": "start", "algorithm": "nia"})
    assert trial.companions == () and "pedestrians" not in scene_message(trial, info)
