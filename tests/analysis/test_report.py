"""`experiment analyze DATA_DIR --out DIR`: the paper's tables, plots and report from real sessions.

The data directory is built the way an experimenter builds it: participants created and
run headless through the CLI (simulated participant, simulated clock), one excluded.
"""

from __future__ import annotations

import io
import json
import shutil
import time
from pathlib import Path

import pandas as pd
import pytest

from experiment.analysis import analysis, report
from experiment.study.store import open_participant
from tests.analysis.conftest import PROTOCOL, REASON, build
from tests.conftest import run_main

ROOT = Path(__file__).resolve().parents[2]
TABLES = ["table_delayed_crossing", "table_delayed_remaining", "kruskal", "mannwhitney", "q1", "q2", "intermediate"]
TABLES += ["within", "within_means"]
PLOTS = [f"box_{s}_{m}.png" for s in report.DELAYED for m in analysis.METRICS] + ["box_q2.png"]
PROMISED = (
    [f"{t}.{ext}" for t in TABLES for ext in ("csv", "md")]
    + PLOTS
    + ["table_delayed_crossing.tex", "table_delayed_remaining.tex", "summary.json", "report.html"]
)
HEADINGS = [
    "Delayed Crossing: mean and SD of the objective metrics",
    "Delayed Remaining: mean and SD of the objective metrics",
    "Kruskal–Wallis per scenario and metric",
    "Mann–Whitney p-values, IAMPDM vs RBDM",
    "Q1: preferences of the test subjects",
    "Q2: mean values and standard deviations",
    "Intermediate questionnaire",
    "Within-subject analysis: means over participants",
    "Within-subject analysis: tests",
]


@pytest.fixture(scope="module")
def data(paper_study) -> Path:
    return paper_study / "participants"


@pytest.fixture(scope="module")
def analyzed(paper_study) -> Path:
    return paper_study / "out"


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_every_promised_file_is_written(analyzed):
    missing = [f for f in PROMISED if not (analyzed / f).is_file() or (analyzed / f).stat().st_size == 0]
    assert not missing
    assert not [f.name for f in analyzed.iterdir() if f.name.endswith(".tmp")]  # atomic: no leftovers


def test_summary_objective_subjective_and_exclusion(analyzed):
    s = summary(analyzed)
    assert s["participants"] == 6 and s["excluded"] == 1
    assert s["exclusions"] == [{"id": "P03", "reason": REASON}]
    objective = s["objective"]["scenarios"]
    assert set(objective) == {"delayed_crossing", "delayed_remaining"}
    assert all(set(ms) == set(analysis.METRICS) for ms in objective.values())
    for ms in objective.values():  # 6 participants × 3 trials per algorithm, less the outliers
        for r in ms.values():
            assert all(0 < g["n"] + len(g["removed"]) <= 18 for g in r["groups"].values())
            assert r["kruskal"]["H"] is not None
    q2 = s["subjective"]["q2"]["groups"]
    assert all(q2[a]["n"] + len(q2[a]["removed"]) == 5 for a in analysis.ALGORITHMS)  # P03 left out
    assert sum(s["subjective"]["q1"]["counts"].values()) == 5
    assert set(s["subjective"]["intermediate"]) == {"intermediate block 1", "intermediate block 2"}
    assert all(set(v) == {"appropriate", "safe"} for v in s["subjective"]["intermediate"].values())
    # The exclusion is subjective only: P03's trials still count.
    p03 = next(p for p in s["participant_details"] if p["id"] == "P03")
    assert p03["excluded"] and p03["reason"] == REASON and p03["objective_trials"] == 18
    assert "NaN" not in (analyzed / "summary.json").read_text()


def test_latex_tables_have_the_papers_form(analyzed):
    for sc in report.DELAYED:
        tex = (analyzed / f"table_{sc}.tex").read_text()
        assert r"\begin{tabular}{|c|c|c|c|}" in tex and r"\end{tabular}" in tex
        for alg in ("NIA", "RBDM", "IAMPDM"):
            assert f"$\\mu_{{\\mathrm{{{alg}}}}}$ & " in tex and f"$\\sigma_{{\\mathrm{{{alg}}}}}$ & " in tex
    table = pd.read_csv(analyzed / "table_delayed_crossing.csv")
    assert list(table["row"]) == ["μ NIA", "σ NIA", "μ RBDM", "σ RBDM", "μ IAMPDM", "σ IAMPDM"]
    assert list(table.columns[1:]) == list(analysis.METRICS)


def test_a_cell_matches_an_independent_computation(data, analyzed, tmp_path):
    """Mean T_end of RBDM in Delayed Crossing and IAMPDM's Q2 mean, from the exported CSVs."""
    trials, answers = [], []
    for pid in [f"P{k:02d}" for k in range(1, 7)]:
        run_main("export", pid, "--format", "csv", "--out", tmp_path / pid, "--unblind", "--data", data)
        trials.append(pd.read_csv(tmp_path / pid / "trials.csv"))
        answers.append(pd.read_csv(tmp_path / pid / "answers.csv"))
    t = pd.concat(trials)
    t = t[t["status"] != "invalid"].sort_values("attempt").groupby(["participant", "plan_index"]).tail(1)
    sel = t[(t["status"] == "complete") & (t["scenario"] == "delayed_crossing") & (t["algorithm"] == "rbdm")]
    kept, _ = analysis.remove_outliers(sel["T_end"].dropna())
    s = summary(analyzed)
    assert s["objective"]["scenarios"]["delayed_crossing"]["T_end"]["groups"]["rbdm"]["mean"] == pytest.approx(
        sum(kept) / len(kept), rel=1e-12
    )
    table = pd.read_csv(analyzed / "table_delayed_crossing.csv").set_index("row")
    assert table.loc["μ RBDM", "T_end"] == pytest.approx(sum(kept) / len(kept), rel=1e-12)

    a = pd.concat(answers)
    q2 = a[(a["item"] == "q2") & (a["participant"] != "P03") & (a["algorithm"] == "iampdm")]
    kept, _ = analysis.remove_outliers(q2["value_number"])
    assert s["subjective"]["q2"]["groups"]["iampdm"]["mean"] == pytest.approx(sum(kept) / len(kept))


def test_progress_lines_and_rerun_replaces_files(data, tmp_path):
    out = tmp_path / "out"
    buf = io.StringIO()
    t0 = time.perf_counter()
    result = report.analyze_store(data, out, progress=buf)
    print(f"\nanalyze_store, 6 participants: {time.perf_counter() - t0:.2f} s (in process)")
    lines = buf.getvalue().splitlines()
    assert "reading P03 (3/6)" in lines and "plots 7/7" in lines and lines[-1] == "writing report.html"
    assert result["participants"] == 6 and result["excluded"] == 1
    report.analyze_store(data, out)  # a second run over the same out replaces, and leaves no temporaries
    assert sorted(f.name for f in out.iterdir()) == sorted(PROMISED)


@pytest.mark.parametrize("kind", ["missing", "empty"])
def test_missing_or_empty_data_dir_is_a_clear_error(kind, tmp_path):
    d = tmp_path / "nothing"
    if kind == "empty":
        d.mkdir()
    p = run_main("analyze", d, "--out", tmp_path / "out", check=False)
    assert p.returncode == 2
    assert ("does not exist" if kind == "missing" else "no participants in") in p.stderr and str(d) in p.stderr
    with pytest.raises(ValueError, match=str(d)):
        report.analyze_store(d, tmp_path / "out")


def test_participants_of_different_studies_are_named(tmp_path):
    d = tmp_path / "mixed"
    run_main("participant", "new", "--protocol", PROTOCOL, "--data", d)
    run_main("participant", "new", "--protocol", ROOT / "protocols" / "pilot.yaml", "--data", d)
    with pytest.raises(report.ReportError, match=r"different studies.*varga2026: P01; pilot: P02"):
        report.analyze_store(d, tmp_path / "out")


def test_participant_without_trials_is_listed_and_small_groups_warned(data, tmp_path):
    d = tmp_path / "copy"
    shutil.copytree(data, d)
    run_main("participant", "new", "--protocol", PROTOCOL, "--data", d)  # P07: never run
    with open_participant(d, "P01") as st:  # one unresolved trial: T_end undefined (SPEC §7)
        rbdm = next(c for c, a in st.color_key().items() if a == "rbdm")
        t = next(t for t in st.trials() if t["scenario"] == "delayed_crossing" and t["color"] == rbdm)
        st.set_trial(t["trial_id"], "complete", T_end=None)
    s = report.analyze_store(d, tmp_path / "out")
    p07 = next(p for p in s["participant_details"] if p["id"] == "P07")
    assert p07["complete_trials"] == 0 and "P07: no complete trials" in s["warnings"]
    assert s["subjective"]["participants"] == 6  # P07 is included but has no answers
    assert s["objective"]["left_out"]["delayed_crossing"]["no_T_end"] == 1
    assert "Delayed Crossing: 1 trial(s) with T_end undefined left out" in s["warnings"]
    for m in analysis.METRICS:  # the whole trial is left out, not just its T_end
        g = s["objective"]["scenarios"]["delayed_crossing"][m]["groups"]["rbdm"]
        assert g["n"] + len(g["removed"]) == 17

    lone = tmp_path / "lone"  # only never-run participants: every group is empty, still a report
    run_main("participant", "new", "--protocol", PROTOCOL, "--data", lone)
    s = report.analyze_store(lone, tmp_path / "lone-out")
    assert s["objective"]["scenarios"]["delayed_crossing"]["T_end"]["kruskal"]["H"] is None
    page = (tmp_path / "lone-out" / "report.html").read_text()
    assert "only 0 value(s) after outlier removal" in page and "Kruskal–Wallis not computed" in page


def test_report_html_is_self_contained(analyzed):
    page = (analyzed / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == len(PLOTS)
    assert "http://" not in page and "https://" not in page and "<link" not in page and "<script" not in page
    assert REASON in page and "P03" in page and "6 participants" in page


def test_report_opens_in_chromium_with_every_figure(analyzed):
    chromium = Path("/usr/bin/chromium")
    if not chromium.exists():
        pytest.skip("/usr/bin/chromium is not installed (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("the playwright Python package is not installed (pip install playwright)")
    from experiment.bench.view import FLAGS as args

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(chromium), headless=True, args=args)
        try:
            page = browser.new_page(viewport={"width": 800, "height": 600})
            page.goto((analyzed / "report.html").as_uri())
            page.wait_for_load_state("load")
            images = page.eval_on_selector_all("img", "els => els.map(e => [e.complete, e.naturalWidth])")
            headings = page.eval_on_selector_all("h2", "els => els.map(e => e.textContent)")
        finally:
            browser.close()
    assert len(images) == len(PLOTS) and all(done and width > 0 for done, width in images)
    assert all(h in headings for h in HEADINGS)


@pytest.mark.slow
def test_analyze_24_participants_within_10_s(tmp_path):
    d = tmp_path / "participants"
    build(d, 24)
    t0 = time.perf_counter()
    s = report.analyze_store(d, tmp_path / "out")
    elapsed = time.perf_counter() - t0
    print(f"\nanalyze_store, 24 participants: {elapsed:.2f} s")
    assert s["participants"] == 24 and s["excluded"] == 1
    assert elapsed <= 10.0
