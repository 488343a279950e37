"""Simulated participants keep who they are across trials; the situation changes."""

import numpy as np

from experiment.core.people import WITHIN_PERSON_SD, draw_participant, draw_traits, make_person
from experiment.core.scene import Geometry


def test_a_person_without_a_participant_is_drawn_from_the_seed_alone():
    assert make_person("crossing", 5).traits == draw_traits(np.random.default_rng(5), Geometry())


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
