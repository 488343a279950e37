"""The decision delay (trial.decision_delay): IAMPDM decides from the state at its decision
tick and its decision takes effect d ticks later, made at once headless or on a thread live —
the same ticks either way; the rules decide in every tick and are never delayed."""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import pytest

from experiment.core.algorithms import make
from experiment.core.loop import Trial
from experiment.core.params import ConfigError
from experiment.core.people import make_person, run_trial


def _without_wall_time(records):
    return [r._replace(solve_ms=0.0) for r in records]  # the solver's wall time is the one field of the clock


@pytest.mark.parametrize("delay", [1, 2])
def test_a_delayed_decision_takes_effect_d_ticks_after_its_state_the_same_on_a_thread(delay):
    trial = Trial(make("iampdm"), decision_delay=delay)
    person = make_person("delayed_crossing", 1, trial.geometry)
    headless = run_trial(trial, person)
    assert trial.decision_ticks == 9
    decided = [r.tick for r in headless if r.decided]
    assert decided and all(k % 9 == delay for k in decided)
    for k in decided[1:]:  # until it takes effect, the previous decision holds
        before = headless[k - delay : k]
        assert len({r.status for r in before}) == 1 and before[0].status == headless[k - delay - 1].status
    with ThreadPoolExecutor(1) as decider:
        live = run_trial(replace(trial, decide_later=decider.submit), person)
    assert _without_wall_time(live) == _without_wall_time(headless)
    undelayed = run_trial(Trial(make("iampdm")), person)
    assert _without_wall_time(undelayed) != _without_wall_time(headless)
    assert abs(undelayed[-1].t - headless[-1].t) < 0.2  # one or two ticks late: the same interaction


@pytest.mark.parametrize("name", ["rbdm", "nia"])
def test_rules_decide_in_every_tick_whatever_the_delay(name):
    person = make_person("crossing", 2, Trial(make(name)).geometry)
    delayed = Trial(make(name), decision_delay=3)
    assert delayed.delay == 0
    assert _without_wall_time(run_trial(delayed, person)) == _without_wall_time(run_trial(Trial(make(name)), person))


def test_a_delay_as_long_as_the_decision_period_is_refused_naming_the_key_and_the_range():
    with pytest.raises(ConfigError, match=r"trial.decision_delay: 4 ticks.*every 4 ticks; allowed: 0 to 3"):
        Trial(make("iampdm", {"dt": 0.05}), decision_delay=4)
