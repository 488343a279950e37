"""The yield guard all algorithms share (issue 24): eq. (10)'s discount, counted from the
pedestrian's standstill, can end a yield while the car still approaches a person who waits
at the kerb with the button held; the guard stops the car first."""

import dataclasses
import itertools
import shutil
from unittest import mock

import pytest
import yaml

from experiment.core.algorithms import make
from experiment.core.algorithms.base import can_stop_before
from experiment.core.loop import YIELDS, Inputs, JoystickSample, TrackerSample, Trial, initial_world, step
from experiment.core.scene import Geometry, pedestrian_in_collision_zone, vehicle_in_collision_zone
from experiment.study import trials as study_trials
from experiment.study.plan import make_plan
from experiment.study.protocol import load_protocol
from tests.conftest import ROOT

G = Geometry()
# the RBDM trials of a virtual cohort of the paper's study (12 participants, public keys) in which,
# without the guard, the car left a yield at more than 0.5 m/s with the button held:
# (participant index, plan index)
RELEASED_MOVING = [(0, 5), (1, 26), (2, 24), (4, 26), (5, 21), (8, 16), (8, 17), (9, 18)]
# ... and of 84 participants (1008 RBDM trials), the three in which the person then stepped in
# and shared the collision zone with the car (173, 168 and 134 ticks)
STEPPED_IN = [(29, 4), (62, 35), (66, 35)]


def moving_releases(recs, g=G) -> list[tuple[float, float]]:
    """(x_veh, v_veh) where a yield gave way to acceleration with the button held, the pedestrian
    not across, and the car moving and able to stop before the crosswalk at 2.5 m/s²."""
    return [
        (b.x_veh, b.v_veh)
        for a, b in itertools.pairwise(recs)
        if a.status.startswith(YIELDS) and not b.status.startswith(YIELDS) and b.a_cmd > 0 and b.intention >= 0.5
        and b.v_veh > 0.5 and b.y_ped >= -g.kerb and can_stop_before(b.x_veh, b.v_veh, g.crosswalk_edge, 2.5)
    ]  # fmt: skip


def cohort_trial(p, index: int, plan_index: int, guard: bool):
    trials, key = make_plan(p, index, p.seed)
    t = trials[plan_index]
    row = dict(dataclasses.asdict(t), idx=t.index, trial_id=f"v{index}-{t.index}", attempt=0)
    request = study_trials.trial_request

    def with_guard(*args):
        req = request(*args)
        return {**req, "trial": {**req["trial"], "yield_guard": guard}}

    with mock.patch.object(study_trials, "trial_request", with_guard):
        return key[t.color], study_trials.simulate_trial(p, key, row, p.seed, index)


@pytest.fixture(scope="module")
def paper():
    return load_protocol(ROOT / "protocols" / "varga2026.yaml")


@pytest.mark.parametrize(("index", "plan_index"), RELEASED_MOVING)
def test_a_yield_is_never_released_while_the_car_moves_and_the_button_is_held(paper, index, plan_index):
    algorithm, (recs, _) = cohort_trial(paper, index, plan_index, guard=False)
    assert algorithm == "rbdm"
    released = moving_releases(recs)
    assert released and all(x > paper.geometry.crosswalk_edge for x, _ in released)  # the case exists
    algorithm, (recs, result) = cohort_trial(paper, index, plan_index, guard=True)
    assert moving_releases(recs) == [] and "yield_held" in {r.status for r in recs}
    assert result.end == "complete" and "conflict" not in result.flags


def both_in_collision_zone(recs, g=G) -> int:
    return sum(vehicle_in_collision_zone(r.x_veh, g) and pedestrian_in_collision_zone(r.y_ped, g) for r in recs)


@pytest.mark.parametrize(("index", "plan_index"), STEPPED_IN)
def test_a_person_who_steps_in_after_the_yield_ended_never_shares_the_collision_zone(paper, index, plan_index):
    _, (recs, result) = cohort_trial(paper, index, plan_index, guard=False)
    assert both_in_collision_zone(recs) > 100 and "conflict" in result.flags  # the case exists
    _, (recs, result) = cohort_trial(paper, index, plan_index, guard=True)
    assert both_in_collision_zone(recs) == 0 and "conflict" not in result.flags and result.end == "complete"


def wait_then_step_in(guard: bool):
    """RBDM and a person who reaches the kerb at 5 s with the button held and stands there, then
    steps in 1.5 s after the yielding car has slowed below 2.5 m/s: the discount from their
    standstill ends the yield 5.6 m out at 1.9 m/s (the issue's case)."""
    g = Geometry()
    trial = Trial(make("rbdm"), g, yield_guard=guard)
    world, y, recs, slow_at = initial_world(trial), g.kerb + 0.3 + 1.4 * 5.0, [], None
    while not world.end:
        t = world.tick / trial.rate
        if slow_at is None and world.vehicle.v < 2.5:
            slow_at = t
        if y > g.kerb + 0.3 or (slow_at is not None and t > slow_at + 1.5):
            y -= 1.4 / trial.rate
        world, _, rec = step(world, Inputs(TrackerSample(t, -1.0, y), JoystickSample(t, 1.0)), trial)
        recs.append(rec)
    return world, recs, both_in_collision_zone(recs, g)


def test_the_guard_keeps_a_pedestrian_who_steps_in_after_the_discount_out_of_the_cars_way():
    world, recs, both = wait_then_step_in(guard=False)
    assert moving_releases(recs) and "conflict" in world.flags and both > 0  # the case, without the guard
    world, recs, both = wait_then_step_in(guard=True)
    assert moving_releases(recs) == [] and "conflict" not in world.flags and both == 0
    held = [r for r in recs if r.status == "yield_held"]
    assert held and min(r.x_veh for r in held) > Geometry().crosswalk_edge  # stopped before the crosswalk


def test_a_car_that_can_no_longer_stop_is_let_go(paper):
    # IAMPDM in the cohort: the button pressed with the car 9.5 m out at 8.2 m/s; one decision
    # yields, the next goes. Holding the yield would leave the car in the crosswalk at 3 m/s.
    algorithm, (free, _) = cohort_trial(paper, 1, 23, guard=False)
    assert algorithm == "iampdm" and "mpc_yield" in {r.status for r in free if r.t > 8.0}
    algorithm, (guarded, _) = cohort_trial(paper, 1, 23, guard=True)
    assert [r._replace(solve_ms=0.0) for r in guarded] == [r._replace(solve_ms=0.0) for r in free]  # wall times aside


@pytest.mark.slow  # 1008 trials per case: about 1 min per RBDM or NIA case and 5 min for IAMPDM here
@pytest.mark.parametrize(
    ("algorithm", "changes"), [("iampdm", {}), ("rbdm", {}), ("rbdm", {"rules": "paper"}), ("nia", {})]
)
def test_a_virtual_cohort_of_84_never_shares_the_collision_zone(tmp_path, algorithm, changes):
    """Issue 24's acceptance: over 1,000 virtual trials per algorithm (and RBDM reading) in all
    four scenarios, no tick with both agents in the collision zone, no yield released towards
    a waiting person, no conflict."""
    shutil.copytree(ROOT / "protocols", tmp_path / "p")
    parameters = tmp_path / "p" / "parameters.yaml"
    values = yaml.safe_load(parameters.read_text())
    values[algorithm].update(changes)
    parameters.write_text(yaml.safe_dump(values))
    p = load_protocol(tmp_path / "p" / "varga2026.yaml")
    trials = both = released = conflicts = 0
    for index in range(84):
        plan, key = make_plan(p, index, p.seed)
        for t in (t for t in plan if key[t.color] == algorithm):
            _, (recs, result) = cohort_trial(p, index, t.index, guard=True)
            trials += 1
            both += both_in_collision_zone(recs, p.geometry)
            released += bool(moving_releases(recs, p.geometry))
            conflicts += "conflict" in result.flags
    assert (trials, both, released, conflicts) == (1008, 0, 0, 0)
