import itertools
from collections import Counter
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from experiment.study.plan import make_plan
from experiment.study.protocol import load_protocol

ROOT = Path(__file__).resolve().parents[2]
P = load_protocol(ROOT / "protocols" / "varga2026.yaml")


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 2**31))
def test_each_algorithm_three_times_per_scenario_and_the_plan_is_reproducible(index, seed):
    trials, key = make_plan(P, index, seed)
    assert len(trials) == 36 and [t.index for t in trials] == list(range(36))
    assert sorted(key.values()) == ["iampdm", "nia", "rbdm"]
    for scenario in P.scenarios:
        algs = Counter(key[t.color] for t in trials if t.scenario == scenario)
        assert algs == {"iampdm": 3, "rbdm": 3, "nia": 3}
        assert len({t.block for t in trials if t.scenario == scenario}) == 1
    assert [t.block for t in trials] == sorted(t.block for t in trials)
    assert make_plan(P, index, seed) == (trials, key)


def test_counterbalancing_over_24_participants():
    keys, orders, per_key = Counter(), {1: Counter(), 2: Counter()}, {}
    for i in range(24):
        trials, key = make_plan(P, i, 2026)
        k = tuple(key[c] for c in P.colors)
        keys[k] += 1
        combo = []
        for b in (1, 2):
            order = tuple(dict.fromkeys(t.scenario for t in trials if t.block == b))
            orders[b][order] += 1
            combo.append(order)
        per_key.setdefault(k, Counter())[tuple(combo)] += 1
    assert len(keys) == 6 and set(keys.values()) == {4}  # each of the 6 color keys 4 times
    assert all(set(c.values()) == {12} and len(c) == 2 for c in orders.values())  # each block order 12 times
    assert all(len(c) == 4 for c in per_key.values())  # within a key, all four combinations of orders


def test_randomised_order_within_a_scenario_differs_between_participants():
    seqs = {tuple(t.color for t in make_plan(P, i, 2026)[0][:9]) for i in range(12)}
    assert len(seqs) > 6
    assert make_plan(P, 3, 1)[0] != make_plan(P, 3, 2)[0]
    perms = set(itertools.permutations(["iampdm", "nia", "rbdm"]))
    assert {tuple(make_plan(P, i, 0)[1][c] for c in P.colors) for i in range(6)} == perms
