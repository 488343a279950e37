"""The three example studies (issue 22), each a headless session and a virtual study of
twelve analysed into its tables: the paper's, the speed × distance one and the eHMI ×
yielding gap-acceptance one. Slow (minutes); the default run checks each with fewer participants (tests/analysis,
tests/sim/test_virtual.py, tests/sim/test_gap_acceptance.py)."""

import re

import pandas as pd
import pytest

from tests.conftest import ROOT


@pytest.mark.slow
@pytest.mark.parametrize(
    "example,tables",
    [
        ("varga2026", ["table_delayed_crossing", "table_delayed_remaining", "kruskal", "mannwhitney", "q1", "q2"]),
        ("speed_distance", ["table_crossing-fast-near", "factor_speed", "factor_distance_kruskal", "q1"]),
        ("gap_acceptance", ["table_gaps-with-stops", "factor_ehmi", "factor_yielding_kruskal", "crossings", "q1"]),
    ],
)
def test_a_headless_session_and_a_virtual_study_of_twelve_analysed_into_its_tables(tmp_path, cli, example, tables):
    v, r = tmp_path / "v", tmp_path / "r"
    protocol = ROOT / "protocols" / f"{example}.yaml"
    cli("participant", "new", "--protocol", str(protocol), "--data", str(tmp_path / "h"))
    session = cli("run", "P01", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(tmp_path / "h")).stdout
    assert re.search(r"session complete: (\d+) of \1 trials, all questionnaires answered", session), session[-500:]
    out = cli("simulate-study", "--protocol", str(protocol), "--participants", "12", "--data", str(v), "--workers", "2")
    assert "12 participants" in out.stdout or "12 of 12" in out.stdout, out.stdout
    summary = cli("analyze", str(v), "--out", str(r)).stdout
    assert "12 participants" in summary, summary
    for name in tables:
        assert len(pd.read_csv(r / f"{name}.csv")) > 0 and (r / f"{name}.md").is_file(), name
