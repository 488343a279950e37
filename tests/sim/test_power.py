"""Power by simulation: a table per effect and cohort size, reproducible for a fixed seed, made
of the very participants simulate-study would create."""

import json

import pytest

from experiment.core.cohort import UNIFORM, Cohort, Spread
from experiment.sim.power import TESTS, participant_trials, power
from experiment.sim.virtual import simulate_study
from experiment.study.protocol import load_protocol
from experiment.study.session import active_trials
from experiment.study.store import open_participant
from tests.conftest import ROOT

PILOT = ROOT / "protocols" / "pilot.yaml"  # one objective scenario, 3 objective trials per participant


def test_power_prints_a_table_per_effect_and_cohort_and_is_reproducible(cli, cli_inprocess):
    args = ["power", "--protocol", str(PILOT), "--participants", "3,6", "--runs", "2", "--seed", "5"]
    text = cli(*args).stdout  # the real command, once
    assert "delayed_remaining / T_end" in text and "delayed_crossing" not in text
    assert all(t in text for t in TESTS) and text.splitlines()[3].split()[-2:] == ["3", "6"]
    printed, effect = {}, None  # (scenario / metric, test) -> the probabilities the table printed
    for line in text.splitlines()[4:]:
        if not line.strip():
            break
        if not line.startswith(" "):
            effect = line.split("  ")[0]
        test = next(t for t in TESTS if t in line)
        printed[effect, test] = line.split()[-2:]
    again = json.loads(cli_inprocess(*args, "--json").stdout)  # a second run, same seed: the same numbers
    assert {(p["participants"], p["test"]) for p in again["power"]} == {(n, t) for n in (3, 6) for t in TESTS}
    assert all(0.0 <= p["probability"] <= 1.0 for p in again["power"])
    ran = {}
    for p in again["power"]:
        ran.setdefault((f"{p['scenario']} / {p['metric']}", p["test"]), []).append(f"{p['probability']:.2f}")
    assert ran == printed and len(printed) == 3 * len(TESTS)


SLOW = Cohort("slow", {**UNIFORM.traits, "walk_speed": Spread("normal", 0.7, 0.1)}, UNIFORM.within)


@pytest.mark.parametrize("cohort", [UNIFORM, SLOW], ids=["uniform", "slow"])
def test_a_virtual_participant_of_power_is_the_one_simulate_study_creates(tmp_path, cohort):
    simulate_study(PILOT, 2, tmp_path, workers=1, seed=11, cohort=cohort)
    protocol = load_protocol(PILOT)
    for index, pid in enumerate(("P01", "P02")):
        with open_participant(tmp_path, pid, readonly=True) as st:
            key = st.color_key()
            stored = sorted(
                (t["scenario"], key[t["color"]], t["T_end"], t["TTC_avg"])
                for t in active_trials(st)
                if t["scenario"] == "delayed_remaining"
            )
        rows = participant_trials(protocol, 11, index, cohort)
        assert sorted((r["scenario"], r["algorithm"], r["T_end"], r["TTC_avg"]) for r in rows) == stored


def test_bad_cohorts_are_clear_errors(cli_inprocess):
    r = cli_inprocess("power", "--protocol", str(PILOT), "--participants", "12,x", check=False)
    assert r.returncode == 2 and "expected cohort sizes like 12,18,24,30" in r.stderr and "Traceback" not in r.stderr
    with pytest.raises(ValueError, match="at least 2 participants"):
        power(PILOT, [1], runs=1)
