"""protocols/gap_acceptance.yaml, the eHMI × yielding gap-acceptance example: a headless
session, a virtual study analysed by factor, and each trial's gap-acceptance metrics."""

import pandas as pd

from experiment.study.store import open_participant
from tests.conftest import ROOT

PROTOCOL = ROOT / "protocols" / "gap_acceptance.yaml"
CONDITIONS = ("gaps-without-none", "gaps-without-stops", "gaps-with-none", "gaps-with-stops")


def test_a_headless_session_waits_for_gaps_in_the_stream_and_exports_what_it_accepted(tmp_path, cli):
    data = str(tmp_path / "d")
    cli("participant", "new", "--protocol", str(PROTOCOL), "--data", data)
    out = cli("run", "P01", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", data).stdout
    assert "session complete: 12 of 12 trials" in out
    cli("export", "P01", "--data", data, "--out", str(tmp_path / "x"))
    crossings = pd.read_csv(tmp_path / "x" / "crossings.csv")
    trials = pd.read_csv(tmp_path / "x" / "trials.csv").set_index("trial_id")
    assert len(crossings) == 12 and set(trials.scenario) == set(CONDITIONS)
    crossed = crossings[crossings.crossing_start.notna()]
    assert len(crossed) >= 2 and (crossed.accepted_gap > 2.0).all()  # they step only into a gap they accept
    assert not trials["flags"].astype(str).str.contains("traffic_conflict").any()  # they watch the far lane too
    assert (crossings.button_held > 0).all()
    with open_participant(tmp_path / "d", "P01", readonly=True) as st:
        stops = [t for t in st.trials() if t["scenario"].endswith("-stops")]
        assert all(st.request(t["trial_id"])["traffic"][2]["yields"] for t in stops)


def test_a_virtual_study_is_analysed_by_ehmi_and_yielding(tmp_path, cli, n=2):  # of 12: tests/sim/test_examples.py
    v, r = str(tmp_path / "v"), str(tmp_path / "r")
    cli("simulate-study", "--protocol", str(PROTOCOL), "--participants", str(n), "--data", v, "--workers", "2")
    cli("analyze", v, "--out", r)
    kruskal = (tmp_path / "r" / "kruskal.csv").read_text()
    for name in CONDITIONS:
        assert kruskal.count(f"\n{name},") == 3 and (tmp_path / "r" / f"table_{name}.md").is_file()
    for factor, levels in (("ehmi", ("without", "with")), ("yielding", ("none", "stops"))):
        by = pd.read_csv(tmp_path / "r" / f"factor_{factor}_kruskal.csv")
        assert list(by["level"].unique()) == list(levels) and n <= by["n_NIA"].max() <= 2 * n  # outliers left out
    crossings = pd.read_csv(tmp_path / "r" / "crossings.csv")  # gap acceptance per condition and algorithm
    assert set(crossings.scenario) == set(CONDITIONS) and set(crossings.algorithm) == {"IAMPDM", "RBDM", "NIA"}
    assert (crossings.trials == n).all() and crossings.crossed.sum() > 0 and (crossings.conflicts == 0).all()
    assert (crossings.accepted_gap_mean.dropna() > 2.0).all() and (crossings.button_held_mean > 0).all()
    assert "Gap acceptance: crossings among other road users" in (tmp_path / "r" / "report.html").read_text()
