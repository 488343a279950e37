"""Factors besides the algorithm: conditions, balanced plans, and the paper's plans unchanged."""

import hashlib
import itertools
import json
from collections import Counter

import pytest

from experiment.core.params import ConfigError
from experiment.study.plan import latin_square, make_plan
from experiment.study.protocol import load_protocol
from tests.conftest import ROOT

FACTORS = """study: factors
seed: 11
algorithms: {iampdm: {}, rbdm: {}, nia: {}}
factors:
  ehmi:
    assign: within
    levels:
      without: {ehmi: false}
      with: {ehmi: true}
  speed:
    assign: between
    levels:
      slow: {vehicle: {speed: 8.33}}
      fast: {vehicle: {speed: 13.89}, person: {gap: [3.0, 5.0]}}
scenarios:
  crossing:
    person: {intent: before}
    instruction: Cross in front of the vehicle if you feel safe.
  remaining:
    person: {intent: after}
    instruction: Cross after the vehicle.
blocks:
  - scenarios: [crossing, remaining]
    repetitions: 1
"""


@pytest.fixture
def protocol(tmp_path):
    (tmp_path / "f.yaml").write_text(FACTORS)
    return load_protocol(tmp_path / "f.yaml")


def test_a_condition_is_its_scenario_at_one_level_of_each_factor(protocol):
    geometry, ehmi, cruise = protocol.street("crossing-with-fast")
    assert (geometry.v_start, ehmi, cruise) == (13.89, True, 13.89)
    assert protocol.scenarios["crossing-with-fast"].person.gap == (3.0, 5.0)  # merged into the scenario's own
    assert protocol.scenarios["crossing-with-fast"].person.intent == "before"
    assert protocol.street("remaining-without-slow")[1:] == (False, 8.33)
    assert protocol.parameters("rbdm", "crossing-with-fast").v_ref_veh == 13.89
    assert protocol.n_trials == 2 * 2 * 3  # scenarios × within levels × algorithms × 1 repetition


def test_within_levels_for_everyone_between_levels_balanced_and_fixed_per_participant(protocol):
    between = Counter()
    first = Counter()
    for index in range(24):
        trials, _ = make_plan(protocol, index, protocol.seed)
        names = [t.scenario for t in trials]
        speeds = {n.rsplit("-", 1)[1] for n in names}
        assert len(speeds) == 1  # a between-subject level is the participant's, all session long
        between[speeds.pop()] += 1
        assert Counter(n.rsplit("-", 1)[0] for n in names) == dict.fromkeys(
            ("crossing-without", "crossing-with", "remaining-without", "remaining-with"), 3
        )  # every within condition, once per algorithm
        first[names[0].rsplit("-", 1)[0]] += 1
    assert between == {"slow": 12, "fast": 12}
    assert set(first.values()) == {6}  # the Latin square's rows in turn: each condition first equally often


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_the_latin_square_is_balanced_for_first_order_carry_over(n):
    rows = latin_square(tuple(range(n)))
    assert all(sorted(row) == list(range(n)) for row in rows)
    assert all(Counter(row[i] for row in rows) == dict.fromkeys(range(n), len(rows) // n) for i in range(n))
    pairs = Counter(p for row in rows for p in itertools.pairwise(row))
    assert set(pairs) == {(a, b) for a in range(n) for b in range(n) if a != b} and len(set(pairs.values())) == 1


def test_the_papers_plans_are_what_they_were_before_factors():
    digest = hashlib.sha256()
    for name in ("varga2026.yaml", "pilot.yaml"):
        p = load_protocol(ROOT / "protocols" / name)
        for index in range(24):
            for secret in (None, b"a study secret"):
                trials, key = make_plan(p, index, p.seed, secret)
                rows = [[t.index, t.block, t.scenario, t.color] for t in trials] + [sorted(key.items())]
                digest.update(json.dumps(rows).encode())
    # of the plans before scenarios, factors and the Latin square existed (commit 1b846d5)
    assert digest.hexdigest() == "d126c9252846be6131af6cc8cc0efa3323a818623e96809ccc4e097668700617"


@pytest.mark.parametrize(
    "old, new, where",
    [
        ("    assign: between", "    assign: across", r":11: factors\.speed\.assign: 'across' is not allowed"),
        (
            "      slow: {vehicle: {speed: 8.33}}",
            "      slow: {vehicle: {sped: 8.33}}",
            r":13: factors\.speed\.levels\.slow\.vehicle\.sped: unknown key",
        ),
        (
            "      with: {ehmi: true}",
            "      with: {ehmi: yes please}",
            r":9: factors\.ehmi\.levels\.with\.ehmi: 'yes please' is not allowed",
        ),
        (
            "      with: {ehmi: true}",
            "      with: {light: true}",
            r":9: factors\.ehmi\.levels\.with\.light: unknown key",
        ),
        (
            "      with: {ehmi: true}\n",
            "",
            r":7: factors\.ehmi\.levels: expected a mapping of at least two level names",
        ),
    ],
)
def test_a_wrong_factor_is_named_by_file_line_and_key(tmp_path, old, new, where):
    assert old in FACTORS
    (tmp_path / "f.yaml").write_text(FACTORS.replace(old, new, 1))
    with pytest.raises(ConfigError, match=where):
        load_protocol(tmp_path / "f.yaml")
