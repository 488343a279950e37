"""A finished trial's outcome is one record, its strings checked where they come in."""

from itertools import pairwise

import pytest

from experiment.core.algorithms import make
from experiment.core.loop import Trial
from experiment.core.metrics import metrics_of_ticks
from experiment.core.outcome import TrialResult, aborted_end, end_of, flags_of, trial_result
from experiment.core.people import closed_loop, closed_loop_ticks, make_person, simulate


def test_the_closed_loop_generator_is_the_closed_loop():
    trial, person = Trial(make("rbdm")), make_person("delayed_crossing", 3)
    ticks = list(closed_loop_ticks(trial, person))
    recs, world = closed_loop(trial, person)
    assert [k.record for k in ticks] == recs and ticks[-1].world == world
    assert all(a.world == b.before for a, b in pairwise(ticks))  # each step starts where the last ended
    assert ticks[0].before.tick == 0 and world.end


def test_a_simulated_trial_leaves_its_outcome():
    trial = Trial(make("nia"))
    recs, result = simulate(trial, make_person("crossing", 1))
    assert result == TrialResult("complete", metrics_of_ticks(recs, trial.geometry), (), len(recs))


def test_a_trial_that_timed_out_is_flagged_so():
    recs, result = simulate(Trial(make("rbdm"), timeout=5.0), make_person("press_and_stay", 0))
    assert result.end == "timeout" and result.flags == ("timeout",) and result.ticks == len(recs) == 450


def test_the_metrics_of_a_result_come_from_its_ticks():
    def failing(ticks, geometry):
        raise ZeroDivisionError("no")

    with pytest.raises(ZeroDivisionError):
        trial_result("complete", (), [], Trial(make("nia")).geometry, failing)


def test_ends_and_flags_read_from_the_wire_are_checked():
    assert end_of("vehicle_far") == "vehicle_far" and end_of("aborted:experimenter") == aborted_end("experimenter")
    assert flags_of(["conflict", "watchdog:tracker"]) == ("conflict", "watchdog:tracker")
    for bad in ("both_passed", "", None, 3):
        with pytest.raises(ValueError, match="expected one of"):
            end_of(bad)
    with pytest.raises(ValueError, match="flag 'late'"):
        flags_of(["conflict", "late"])
