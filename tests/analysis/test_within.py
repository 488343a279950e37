"""The within-subject analysis beside the paper's: agrees with scipy and statsmodels run
directly on the same data, and leaves the paper's procedure (Appendix B) untouched."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from statsmodels.stats.multitest import multipletests

from experiment.analysis import report, within
from experiment.analysis.analysis import ALGORITHMS, METRICS
from experiment.sim.virtual import simulate_study
from tests.analysis.conftest import PARTICIPANTS
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def study(paper_study):
    """The analysis tests' study (tests/analysis/conftest.py): six participants of the paper's
    protocol, P03 excluded from the subjective analysis; its data and analyze's summary."""
    return paper_study, json.loads((paper_study / "out" / "summary.json").read_text())


def test_holm_is_statsmodels_holm():
    p = [0.01, 0.04, 0.03, 0.2, float("nan"), 0.005, 0.5]
    ours = within.holm(p)
    assert math.isnan(ours[4])  # an untested comparison is not counted in the family
    del p[4], ours[4]
    assert ours == pytest.approx(list(multipletests(p, method="holm")[1]))


def test_within_subject_tests_agree_with_scipy_and_statsmodels_on_the_same_data(study):
    d, summary = study
    _, trials, answers = report.collect(d / "participants")
    ws = summary["within_subject"]
    family = []
    for sc in report.DELAYED:
        for m in METRICS:
            # participant means computed here independently, straight from the trial rows
            ok = trials[(trials["scenario"] == sc) & np.isfinite(trials["T_end"]) & np.isfinite(trials[m])]
            means = ok.groupby(["participant", "algorithm"])[m].mean().unstack()[list(ALGORITHMS)].dropna()
            r = ws["comparisons"][f"{sc} / {m}"]
            assert r["n"] == len(means) == PARTICIPANTS
            fr = stats.friedmanchisquare(*(means[a] for a in ALGORITHMS))
            assert r["friedman"]["statistic"] == pytest.approx(fr.statistic)
            assert r["friedman"]["p"] == pytest.approx(fr.pvalue)
            assert r["friedman"]["value"] == pytest.approx(fr.statistic / (len(means) * 2))  # Kendall's W
            family.append(r["friedman"])
            for w in r["pairs"]:
                res = stats.wilcoxon(means[w["a"]], means[w["b"]])
                assert (w["statistic"], w["p"]) == (pytest.approx(res.statistic), pytest.approx(res.pvalue))
                diff = means[w["a"]] - means[w["b"]]
                lo, hi = stats.t.interval(0.95, len(diff) - 1, loc=diff.mean(), scale=stats.sem(diff))
                assert w["mean_diff_ci"] == [pytest.approx(lo), pytest.approx(hi)]
                family.append(w)
    q2 = answers[(answers["questionnaire"] == "final") & (answers["item"] == "q2") & (answers["participant"] != "P03")]
    q2 = q2.pivot(index="participant", columns="algorithm", values="value").astype(float)[list(ALGORITHMS)]
    r = ws["comparisons"]["Q2"]
    assert r["friedman"]["p"] == pytest.approx(stats.friedmanchisquare(*(q2[a] for a in ALGORITHMS)).pvalue)
    family += [r["friedman"], *r["pairs"]]
    tested = [t for t in family if t["p"] is not None and not math.isnan(t["p"])]
    holm = multipletests([t["p"] for t in tested], method="holm")[1]
    assert [t["p_holm"] for t in tested] == pytest.approx(list(holm))
    assert ws["tests"] == len(family)


def test_the_tables_say_what_each_column_is_with_units(study):
    d, _ = study
    tests = pd.read_csv(d / "out" / "within.csv")
    assert list(tests.columns) == list(within.COLUMNS)
    md = (d / "out" / "within.md").read_text()
    assert all(f"**{c}**" in md for c in within.COLUMNS)
    assert tests["mean difference"].dropna().str.endswith((" s", " m/s²", " points (0–15)")).all()
    means = pd.read_csv(d / "out" / "within_means.csv")
    assert set(means["unit"]) == {"s", "m/s²", "points (0–15)"}
    page = (d / "out" / "report.html").read_text()
    assert "Within-subject analysis: tests" in page and "Holm" in page


def test_the_papers_procedure_is_unchanged_beside_it(study):
    d, summary = study
    _, trials, _ = report.collect(d / "participants")
    obj, _ = report.objective(trials)
    assert json_equal(summary["objective"]["scenarios"], obj)


def json_equal(a, b) -> bool:
    from experiment.wire.messages import json_safe

    return json_safe(a) == json_safe(b)


def test_a_scenario_the_protocol_lacks_is_left_out_with_a_sentence(tmp_path):
    simulate_study(ROOT / "protocols" / "pilot.yaml", 2, tmp_path / "data", workers=1)
    s = report.analyze_store(tmp_path / "data", tmp_path / "out")
    assert s["absent"] == ["Delayed Crossing is not in the protocol, so it is left out."]
    assert list(s["objective"]["scenarios"]) == ["delayed_remaining"]
    assert not list((tmp_path / "out").glob("*delayed_crossing*"))
    page = (tmp_path / "out" / "report.html").read_text()
    assert "Delayed Crossing is not in the protocol" in page and "Delayed Crossing:" not in page
    assert "delayed_crossing" not in str(s["within_subject"]["comparisons"])


def test_the_bootstrap_statistics_are_the_point_statistics_vectorised():
    rng = np.random.default_rng(0)
    tables = rng.integers(0, 4, (50, 7, 3)).astype(float)  # small integers: many ties and zero differences
    for t, w in zip(tables, within._w_many(tables)):
        expected = within.kendall_w(t)
        assert (math.isnan(w) and math.isnan(expected)) or w == pytest.approx(expected)
    for t, r in zip(tables, within._r_many(tables[..., :2])):
        expected = within.rank_biserial(t[:, 0], t[:, 1])
        assert (math.isnan(r) and math.isnan(expected)) or r == pytest.approx(expected)
