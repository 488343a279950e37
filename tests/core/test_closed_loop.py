"""Closed loop with simulated pedestrians: the acceptance behaviour of each algorithm."""

import numpy as np
import pytest

from experiment.core.algorithms import NAMES, make
from experiment.core.loop import Trial
from experiment.core.people import make_person, run_trial
from experiment.core.scene import Geometry, pedestrian_in_collision_zone, vehicle_in_collision_zone
from experiment.core.script import SCRIPTS as BEHAVIOURS

G = Geometry()
SEEDS = range(4)
_cache: dict = {}


def trial(algorithm: str, behaviour: str, seed: int) -> dict:
    key = (algorithm, behaviour, seed)
    if key not in _cache:
        recs = run_trial(Trial(make(algorithm), G), make_person(behaviour, seed, G))
        cols = {f: np.array(c) for f, c in zip(recs[0]._fields, zip(*recs))}
        cols["end"] = recs[-1]
        _cache[key] = cols
    return _cache[key]


def first_passed(r) -> str:
    ped = np.flatnonzero(r["y_ped"] < -G.kerb)
    veh = np.flatnonzero(r["x_veh"] < G.vehicle_clear)
    if ped.size and (not veh.size or ped[0] < veh[0]):
        return "pedestrian"
    return "vehicle" if veh.size else "nobody"


@pytest.mark.parametrize("algorithm", NAMES)
@pytest.mark.parametrize("behaviour", BEHAVIOURS)
def test_never_both_in_the_collision_zone(algorithm, behaviour):
    for seed in SEEDS:
        r = trial(algorithm, behaviour, seed)
        both = [
            vehicle_in_collision_zone(x, G) and pedestrian_in_collision_zone(y, G)
            for x, y in zip(r["x_veh"], r["y_ped"])
        ]
        assert not any(both), f"{algorithm}/{behaviour}/{seed}: both in the collision zone"
        assert first_passed(r) != "nobody", f"{algorithm}/{behaviour}/{seed} ended without anyone passing"


@pytest.mark.parametrize("algorithm", ["iampdm", "rbdm"])
def test_intention_aware_algorithms_yield_to_a_crossing_pedestrian(algorithm):
    for seed in SEEDS:
        r = trial(algorithm, "crossing", seed)
        assert first_passed(r) == "pedestrian", f"{algorithm}/{seed}"
        assert r["v_veh"].min() < 2.0  # it slowed down for them, rather than the person squeezing through


@pytest.mark.parametrize("algorithm", ["iampdm", "rbdm"])
def test_intention_aware_algorithms_pass_a_remaining_pedestrian_without_stopping(algorithm):
    for seed in SEEDS:
        r = trial(algorithm, "remaining", seed)
        assert first_passed(r) == "vehicle"
        assert r["v_veh"].min() > 7.0, f"{algorithm}/{seed} slowed to {r['v_veh'].min():.2f} m/s"


def test_nia_stops_for_a_pedestrian_waiting_at_the_kerb():
    for seed in SEEDS:
        r = trial("nia", "remaining", seed)
        assert r["v_veh"].min() == 0.0
        stopped = r["v_veh"] == 0.0
        assert np.all(r["x_veh"][stopped] >= G.stop_line - 0.05)  # at the stop line, not on the crosswalk
        assert first_passed(r) == "vehicle"  # ... and drives off after t_NIA


@pytest.mark.parametrize("algorithm", NAMES)
def test_pressing_forever_at_the_kerb_does_not_deadlock(algorithm):
    for seed in SEEDS:
        r = trial(algorithm, "press_and_stay", seed)
        passed = np.flatnonzero(r["x_veh"] < G.vehicle_clear)
        assert passed.size and r["t"][passed[0]] < 60.0, f"{algorithm}/{seed}"


def test_rbdm_never_creeps_towards_a_waiting_pedestrian():
    """Once at rest for a pedestrian, RBDM either holds or drives off for good (SPEC §5)."""
    for behaviour in BEHAVIOURS:
        for seed in SEEDS:
            v = trial("rbdm", behaviour, seed)["v_veh"]
            starts = np.flatnonzero((v[:-1] == 0.0) & (v[1:] > 0.0))
            stops = np.flatnonzero((v[:-1] > 0.0) & (v[1:] == 0.0))
            assert len(stops) <= 1 and len(starts) <= 1, f"{behaviour}/{seed}: stop-and-go"
