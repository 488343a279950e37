"""Simulated participants keep who they are across trials; the situation changes."""

from dataclasses import replace

import numpy as np

from experiment.core.people import (
    WITHIN_PERSON_SD,
    draw_participant,
    draw_traits,
    initial_state,
    make_person,
    person_step,
)
from experiment.core.scene import Geometry

TRIGGER = {"trigger_noise", "trigger_drift", "drift_period", "drift_phase"}  # drawn last, per trial


def test_a_person_without_a_participant_is_drawn_from_the_seed_alone():
    traits = make_person("crossing", 5).traits
    drawn = draw_traits(np.random.default_rng(5), Geometry())
    assert replace(traits, **{f: getattr(drawn, f) for f in TRIGGER}) == drawn
    assert make_person("crossing", 5).traits == traits


def test_a_held_trigger_jitters_and_drifts_within_a_tenth():
    """An analogue trigger held down is no constant: the samples of a person who presses and
    stays vary around their press, within ±0.1 of the drifting held value."""
    for seed in range(10):
        person = make_person("press_and_stay", seed)
        tr = person.traits
        s, values = initial_state(person), []
        for k in range(90 * 40):
            s, _, joy = person_step(person, s, k, k / 90, 1 / 90, 30.0, 0.0, 0.0)  # a car waiting 30 m out
            if s.pressing:
                values.append(joy.value)
        v = np.array(values)
        assert v.size > 90 * 10 and 0.01 < tr.trigger_noise <= 0.04 and tr.trigger_drift <= 0.06
        assert v.std() > 0.005  # it jitters ...
        assert v.min() >= tr.press - tr.trigger_drift - 0.1 - 1e-9 and v.max() <= min(tr.press + 0.1, 1.0)


def test_a_participant_keeps_their_traits_up_to_small_trial_to_trial_variation():
    who = draw_participant([7, 3])
    trials = [make_person("delayed_crossing", s, participant=who).traits for s in range(200)]
    for f, sd in WITHIN_PERSON_SD.items():
        values = np.array([getattr(t, f) for t in trials])
        assert abs(values.mean() - getattr(who, f)) < 4 * sd / np.sqrt(len(values)) + 1e-3, f
        assert values.std() <= 1.2 * sd, f
    starts = {t.start_distance for t in trials}  # the situation is drawn anew each trial
    assert len(starts) == len(trials)
    other = draw_participant([7, 4])
    assert abs(other.gap - who.gap) > 0 or abs(other.walk_speed - who.walk_speed) > 0
