import hashlib
import itertools
import stat
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from experiment.study.plan import make_plan
from experiment.study.protocol import load_protocol
from experiment.study.registry import SECRET_FILE, create_participant, study_secret
from experiment.study.store import open_participant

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


@pytest.mark.parametrize("secret", [None, b"a study's secret", hashlib.sha256(b"another").digest()])
def test_counterbalancing_over_24_participants(secret):
    keys, orders, per_key = Counter(), {1: Counter(), 2: Counter()}, {}
    for i in range(24):
        trials, key = make_plan(P, i, 2026, secret)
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


def _attack(seen: list[tuple[str, str]], n_indices: int = 600) -> dict[str, str] | None:
    """The key an attacker reads off the public plans: the first index whose first trials
    match what the participant saw (protocol and seed are in the repository)."""
    for i in range(n_indices):
        trials, key = make_plan(P, i, P.seed)
        if [(t.scenario, t.color) for t in trials[: len(seen)]] == seen:
            return key
    return None


def test_the_key_attack_recovers_no_key_better_than_chance_with_a_secret():
    """From the scenario and color of the first 12 trials, try every index: without the
    secret the attack pins every key down; with 20 secrets over 60 participants each, it is
    right about one time in six (1200 keys: 200 expected, ±3 standard errors = ±39)."""
    right = {None: 0, "secret": 0}
    for r in range(20):
        secret = hashlib.sha256(f"secret {r}".encode()).digest()
        for i in range(60):
            for name, s in (("secret", secret), (None, None)):
                if name is None and r:
                    continue  # the public plans do not depend on r
                trials, key = make_plan(P, i, P.seed, s)
                right[name] += _attack([(t.scenario, t.color) for t in trials[:12]]) == key
    assert right[None] == 60  # the attack works on public keys
    assert 161 <= right["secret"] <= 239, right


def test_a_data_directory_draws_keys_from_its_own_secret_and_never_gives_an_index_twice(tmp_path):
    data = tmp_path / "participants"
    ids = [create_participant(data, P) for _ in range(60)]
    secret_file = data / SECRET_FILE
    assert stat.S_IMODE(secret_file.stat().st_mode) == 0o600
    secret, right, keys = study_secret(data), 0, Counter()
    for i, pid in enumerate(ids):
        with open_participant(data, pid, readonly=True) as st:
            plan, key = st.meta("plan"), st.color_key()
            assert st.meta("participant")["index"] == i
        assert key == make_plan(P, i, P.seed, secret)[1]
        keys[tuple(key[c] for c in P.colors)] += 1
        right += _attack([(t["scenario"], t["color"]) for t in plan[:12]]) == key
    assert set(keys.values()) == {10}  # balanced: each of the six keys once per six participants
    assert right <= 30, right  # chance is 10 ± 3.2; the public keys gave 60 of 60
    other = tmp_path / "another-study"
    create_participant(other, P)
    assert study_secret(other) != secret  # a secret of its own per data directory


def test_ids_and_indices_stay_taken_after_a_folder_is_moved_out_and_index_refuses_a_taken_one(tmp_path, cli_inprocess):
    data = tmp_path / "participants"
    for _ in range(3):
        create_participant(data, P)
    (data / "P03").rename(tmp_path / "P03-withdrawn")
    pid = create_participant(data, P)
    with open_participant(data, pid, readonly=True) as st:
        assert (pid, st.meta("participant")["index"]) == ("P04", 3)  # neither P03's id nor its index 2
    r = cli_inprocess("participant", "new", "--protocol", str(P.path), "--data", str(data), "--index", "0", check=False)
    assert (
        r.returncode != 0
        and "--index 0 was given to another participant" in r.stderr
        and "next free one is 4" in r.stderr
    )
    assert "Traceback" not in r.stderr
    r = cli_inprocess("participant", "new", "--protocol", str(P.path), "--data", str(data), "--id", "P03", check=False)
    assert r.returncode != 0 and "ids are never reused" in r.stderr
    r = cli_inprocess("participant", "new", "--protocol", str(P.path), "--data", str(data), "--index", "7")
    assert r.returncode == 0 and "index 7" in r.stdout, r.stderr
