"""Cohorts of simulated participants as data: the uniform one draws as people were always
drawn, a file reads back to the cohort it was written from, and a wrong one is named."""

import numpy as np
import pytest

from experiment.core.cohort import TRAITS, UNIFORM, Cohort, Spread, cohort_from, cohort_mapping
from experiment.core.params import ConfigError, Source
from experiment.core.people import draw_participant, draw_traits, make_person
from experiment.core.scene import Geometry
from experiment.sim.cohort import load_cohort, write_cohort
from tests.conftest import ROOT


def test_the_shipped_uniform_file_is_the_uniform_cohort_and_draws_as_before():
    assert load_cohort(ROOT / "protocols" / "cohorts" / "uniform.yaml") == UNIFORM == load_cohort(None)
    g = Geometry()
    rng = np.random.default_rng(7)
    # the draws of the ranges as written before cohorts were data, in their order
    old = [rng.uniform(1.1, 1.6), rng.uniform(2.5, 4.5), g.kerb + rng.uniform(0.2, 0.6), rng.uniform(40.0, 60.0)]
    new = draw_traits(np.random.default_rng(7), g)
    assert [new.walk_speed, new.gap, new.wait_y, new.start_distance] == old  # bit for bit


def test_a_cohort_written_reads_back_the_same_and_spreads_its_traits_as_it_says(tmp_path):
    slow = Cohort(
        "slow",
        {**UNIFORM.traits, "walk_speed": Spread("normal", 0.8, 0.1), "gap": Spread("uniform", 6.0, 8.0)},
        {**UNIFORM.within, "walk_speed": 0.0},
    )
    write_cohort(tmp_path / "slow.yaml", slow, {"target": "none", "seeds": [1, 2]})
    back = load_cohort(tmp_path / "slow.yaml")
    assert back == slow and cohort_mapping(back) == cohort_mapping(slow)
    people = [draw_participant([3, i], None, back) for i in range(2000)]
    speeds = np.array([p.walk_speed for p in people])
    assert abs(speeds.mean() - 0.8) < 0.01 and abs(speeds.std() - 0.1) < 0.01
    assert all(6.0 <= p.gap <= 8.0 for p in people)
    wide = Cohort("wide", {**UNIFORM.traits, "walk_speed": Spread("normal", 0.4, 2.0)}, {})
    assert min(draw_participant([4, i], None, wide).walk_speed for i in range(500)) == TRAITS["walk_speed"][0]
    # a participant of the cohort keeps their traits up to its within-person SDs: none for walking speed here
    who = people[0]
    trial = make_person("crossing", 11, None, None, who, cohort=back)
    assert trial.traits.walk_speed == who.walk_speed


@pytest.mark.parametrize(
    "text,where,says",
    [
        ("cohort: x\ntraits:\n  walking: {uniform: [1, 2]}\n", ":3: traits.walking", "unknown key 'walking'"),
        ("cohort: x\ntraits:\n  gap: {beta: [1, 2]}\n", ":3: traits.gap", "{uniform: [low, high]} or {normal"),
        ("cohort: x\ntraits:\n  gap: {uniform: [5, 2]}\n", ":3: traits.gap.uniform", "low <= high, both in [0.5, 30]"),
        ("cohort: x\ntraits:\n  gap: {normal: [3, -1]}\n", ":3: traits.gap.normal", "an SD in [0, 29.5]"),
        ("cohort: x\nwithin: {gap: yes}\n", ":2: within.gap", "an SD in [0, 29.5]"),
        ("cohort: x\nage: 40\n", ":2: age", "allowed keys: cohort, traits, within, answers, demographics, provenance"),
        ("traits: {}\n", "cohort", "expected the cohort's name"),
    ],
)
def test_a_wrong_cohort_file_names_file_line_key_and_what_is_allowed(tmp_path, text, where, says):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_cohort(f)
    assert str(e.value).startswith(str(f)) and where in str(e.value) and says in str(e.value), str(e.value)


def test_a_cohort_mapping_from_a_store_is_checked_too():
    with pytest.raises(ConfigError, match=r"store: traits\.gap\.uniform"):
        cohort_from({"cohort": "x", "traits": {"gap": {"uniform": [1, 99]}}}, Source("store", {}))


def test_the_readmes_cohort_example_is_a_cohort(tmp_path):
    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index("    cohort: slow-walkers")
    block = [ln[4:] for ln in lines[start : start + 5]]
    (tmp_path / "c.yaml").write_text("\n".join(block) + "\n")
    c = load_cohort(tmp_path / "c.yaml")
    assert c.traits["walk_speed"] == Spread("normal", 0.9, 0.15) and c.traits["noise"] == UNIFORM.traits["noise"]
    assert c.within == {**UNIFORM.within, "walk_speed": 0.05, "gap": 0.3}  # what it leaves out: the uniform's


def test_a_cohorts_demographics_give_ages_a_quota_of_women_and_move_walking_speed_and_gap(tmp_path):
    from experiment.core.cohort import Demographics
    from experiment.core.people import draw_demographics

    people = Demographics(Spread("normal", 47.5, 16.9), 0.5, {"walk_speed": -0.005, "gap": 0.01}, {"walk_speed": -0.1})
    aged = Cohort("aged", UNIFORM.traits, UNIFORM.within, demographics=people)
    write_cohort(tmp_path / "aged.yaml", aged, {})
    assert load_cohort(tmp_path / "aged.yaml") == aged
    who = [draw_demographics([5, i], aged) for i in range(600)]
    assert [sum(w["sex"] == "female" for w in who[:n]) for n in (1, 2, 7, 24)] == [0, 1, 3, 12]  # a quota
    ages = np.array([w["age"] for w in who])
    assert abs(ages.mean() - 47.5) < 2 and abs(ages.std() - 16.9) < 2 and ages.min() >= 18
    plain = [draw_participant([5, i], None, UNIFORM) for i in range(600)]
    moved = [draw_participant([5, i], None, aged) for i in range(600)]
    for w, a, b in zip(who, plain, moved):  # the same person, moved by their age and sex only
        shift = -0.005 * (w["age"] - 47.5) - (0.1 if w["sex"] == "female" else 0.0)
        assert b.walk_speed == pytest.approx(min(max(a.walk_speed + shift, 0.3), 3.0))
        assert b.gap == pytest.approx(a.gap + 0.01 * (w["age"] - 47.5)) and b.reaction == a.reaction
    assert draw_demographics([5, 0], UNIFORM) is None
