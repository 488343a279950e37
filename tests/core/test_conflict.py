"""The conflict rule all three algorithms share: a pedestrian steps onto the road when the
vehicle can no longer stop before the crosswalk."""

import numpy as np
import pytest

from experiment.core.algorithms import NAMES, make
from experiment.core.loop import Inputs, JoystickSample, TrackerSample, Trial, initial_world, step
from experiment.core.scene import Geometry
from experiment.core.vehicle import VehicleState

G = Geometry()
X_PED = -1.0  # [m] where along the crosswalk the pedestrian walks (the far half)


def step_in(algorithm: str, x_veh: float, v_veh: float, walk: float = 1.4):
    """The vehicle at ``x_veh`` with ``v_veh`` as a pedestrian walks off the kerb; closed
    loop until the trial ends. The pedestrian keeps walking whatever the car does."""
    trial = Trial(make(algorithm), G)
    world = initial_world(trial)._replace(vehicle=VehicleState(x_veh, v_veh, 0.0))
    y, recs = G.kerb + 0.05, []
    while not world.end:
        t = world.tick / trial.rate
        y -= walk / trial.rate
        world, _, rec = step(world, Inputs(TrackerSample(t, X_PED, y), JoystickSample(t, 1.0)), trial)
        recs.append(rec)
    return world, {f: np.array(c) for f, c in zip(recs[0]._fields, zip(*recs))}


def on_road(r):
    return np.abs(r["y_ped"]) <= G.kerb


@pytest.mark.parametrize("algorithm", NAMES)
@pytest.mark.parametrize("x_veh", [1.0, 0.0, -2.0])
def test_a_fast_vehicle_clears_the_path_without_braking_inside_it(algorithm, x_veh):
    world, r = step_in(algorithm, x_veh, 8.33)
    assert "conflict" in world.flags
    conflict = np.char.startswith(r["status"].astype(str), "conflict")
    assert conflict[on_road(r) & (r["x_veh"] >= G.vehicle_clear)].all()
    assert (r["status"][conflict] == "conflict_clear").all()
    assert (r["a_cmd"][conflict] >= 0.0).all()  # never brakes while it sits in the pedestrian's path
    assert r["x_veh"].min() < G.vehicle_clear


@pytest.mark.parametrize("algorithm", NAMES)
@pytest.mark.parametrize("x_veh", [1.0, 0.0])
def test_a_slow_vehicle_stops_before_the_pedestrian_and_waits(algorithm, x_veh):
    world, r = step_in(algorithm, x_veh, 1.0)
    assert "conflict" in world.flags
    road = on_road(r)
    assert (r["status"][road] == "conflict_brake").all()
    assert r["a_cmd"][road].max() == pytest.approx(-4.0)  # the conflict rule brakes at a_min
    at_rest = np.flatnonzero(r["v_veh"] == 0.0)
    assert at_rest.size and at_rest[0] < np.flatnonzero(road)[-1]  # at rest while they are still on the road
    assert r["x_veh"][at_rest[0]] > X_PED  # ... with its front before their path
    assert (r["v_veh"][at_rest[0] : np.flatnonzero(road)[-1] + 1] == 0.0).all()  # and waits for them


@pytest.mark.parametrize("algorithm", NAMES)
def test_a_vehicle_behind_the_pedestrians_path_lets_them_pass(algorithm):
    world, r = step_in(algorithm, -2.0, 1.0)
    inside = on_road(r) & (r["x_veh"] >= G.vehicle_clear)
    assert "conflict" in world.flags and (r["status"][inside] == "conflict_clear").all()
    assert (r["a_cmd"][inside] > 0).all()  # it drives on, out of their way


def test_nia_driving_off_stops_again_for_a_pedestrian_who_steps_in():
    """The issue's case in closed loop: NIA stops for a person waiting at the kerb, waits,
    drives off, and the person steps onto the road once its front is on the crosswalk
    (x_veh = 1.0 m); before the shared rule NIA accelerated towards v_ref."""
    trial = Trial(make("nia"), G)
    world, y, recs = initial_world(trial), G.kerb + 0.45, []
    walking = False
    while not world.end:
        t = world.tick / trial.rate
        walking = walking or world.vehicle.x <= 1.7  # on the road 0.32 s later, at x_veh ≈ 1.0
        y -= 1.4 / trial.rate if walking else 0.0
        world, _, rec = step(world, Inputs(TrackerSample(t, X_PED, y), JoystickSample(t, 0.0)), trial)
        recs.append(rec)
    r = {f: np.array(c) for f, c in zip(recs[0]._fields, zip(*recs))}
    road = on_road(r)
    first = np.flatnonzero(road)[0]
    assert "nia_restart" in set(r["status"][:first]) and 0.8 < r["x_veh"][first] < 1.3 and r["v_veh"][first] > 1.5
    assert "conflict" in world.flags and (r["status"][road] == "conflict_brake").all()
    rest = np.flatnonzero((r["v_veh"] == 0.0) & road)
    assert rest.size and r["x_veh"][rest].min() > X_PED  # stopped again, short of their path


def test_no_conflict_while_the_vehicle_can_still_stop_before_the_crosswalk():
    world, r = step_in("rbdm", 20.0, 8.33)
    assert "conflict" not in world.flags and r["v_veh"].min() < 3.0  # rule 2 brakes comfortably ...
    assert r["x_veh"][on_road(r)].min() >= G.crosswalk_edge  # ... and stays off the crosswalk
