"""Statistics of SPEC §11: the paper's Appendix B numbers, hand-checked cases, bad input, the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from experiment.analysis.analysis import (
    AnalysisError,
    compare,
    format_ratings,
    format_trials,
    ratings,
    remove_outliers,
    trials,
)
from tests.conftest import run_main

ROOT = Path(__file__).resolve().parents[2]
Q2 = ROOT / "tests" / "data" / "analysis_appendix_b_q2.csv"


def check_paper_q2(result: dict) -> None:
    """The paper's Table of Q2 means/SDs, H_subj and p_subj, at the printed precision."""
    g = result["groups"]
    assert (round(g["nia"]["mean"], 2), round(g["nia"]["std"], 3)) == (7.04, 3.629)
    assert (round(g["rbdm"]["mean"], 2), round(g["rbdm"]["std"], 3)) == (11.04, 3.665)
    assert (round(g["iampdm"]["mean"], 2), round(g["iampdm"]["std"], 3)) == (10.00, 2.690)
    assert round(result["kruskal"]["H"], 2) == 14.56
    assert round(result["mannwhitney"]["p"], 3) == 0.154


# ---- the paper's Appendix B ------------------------------------------------------------


def test_appendix_b_q2_reproduces_the_paper_through_the_library():
    result = ratings(Q2)
    check_paper_q2(result)
    # Only IAMPDM loses values to the IQR rule: participants 2 and 25 gave it 1.
    assert result["groups"]["iampdm"]["removed"] == [1.0, 1.0]
    assert [result["groups"][a]["n"] for a in ("iampdm", "rbdm", "nia")] == [22, 24, 24]
    assert result["kruskal"]["df"] == 2 and result["kruskal"]["reject"] is True
    assert result["mannwhitney"]["a"] == "iampdm" and result["mannwhitney"]["b"] == "rbdm"
    assert result["warnings"] == []


def test_appendix_b_q2_reproduces_the_paper_through_the_cli():
    r = run_main("analyze", "ratings", Q2, "--json", check=False)
    assert r.returncode == 0, r.stderr
    check_paper_q2(json.loads(r.stdout))

    r = run_main("analyze", "ratings", Q2, check=False)
    assert r.returncode == 0, r.stderr
    for text in ("10.00", "11.04", "7.04", "2.690", "3.665", "3.629", "14.56", "0.154", "reject H0"):
        assert text in r.stdout


# ---- hand-checkable cases --------------------------------------------------------------


def test_iqr_removes_the_known_outlier():
    # Q1 = 3.25, Q3 = 7.75 (linear percentiles), IQR = 4.5: fences -3.5 and 14.5.
    kept, removed = remove_outliers([1, 2, 3, 4, 100, 5, 6, 7, 8, 9])
    assert removed == [100.0]
    assert kept == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]


def test_iqr_keeps_a_value_on_the_fence():
    # Q1 = 0, Q3 = 1, IQR = 1: the upper fence is 2.5, and the interval is closed.
    assert remove_outliers([0, 0, 0, 0, 1, 1, 1, 1, 2.5]) == ([0.0] * 4 + [1.0] * 4 + [2.5], [])
    assert remove_outliers([0, 0, 0, 0, 1, 1, 1, 1, 2.6])[1] == [2.6]


def test_compare_hand_checked():
    result = compare({"iampdm": [1, 2, 3], "rbdm": [4, 5, 6], "nia": [7, 8, 9]})
    assert result["groups"]["rbdm"] == {"n": 3, "mean": 5.0, "std": 1.0, "removed": []}
    # Separated ranks 1–3, 4–6, 7–9: H = 12/(9·10)·3·(2² + 5² + 8²) − 3·10 = 7.2.
    assert result["kruskal"]["H"] == pytest.approx(7.2)
    assert result["kruskal"]["reject"] is False
    # U of IAMPDM is 0; exact two-sided p = 2 / C(6, 3) = 0.1.
    assert result["mannwhitney"]["U"] == 0 and result["mannwhitney"]["p"] == pytest.approx(0.1)


def test_small_group_is_reported_not_crashed():
    result = compare({"iampdm": [5, 6], "rbdm": [1, 2, 3, 4], "nia": [7, 8, 9]})
    g = result["groups"]["iampdm"]
    assert g["n"] == 2 and g["mean"] == 5.5 and g["std"] == pytest.approx(math.sqrt(0.5))
    assert "warning" in g and "warning" not in result["groups"]["rbdm"]
    for test in ("kruskal", "mannwhitney"):
        assert "iampdm" in result[test]["reason"]
        assert all(math.isnan(result[test][k]) for k in ("p", "H" if test == "kruskal" else "U"))
    assert result["kruskal"]["reject"] is None
    assert len(result["warnings"]) == 3


def test_empty_and_single_groups_give_nan_not_errors():
    result = compare({"iampdm": [3.0], "rbdm": [1, 2, 3]})  # nia absent altogether
    assert math.isnan(result["groups"]["iampdm"]["std"]) and result["groups"]["iampdm"]["mean"] == 3
    assert result["groups"]["nia"]["n"] == 0 and math.isnan(result["groups"]["nia"]["mean"])
    assert "warning" in result["groups"]["nia"]


def test_identical_values_give_a_reason_not_a_nan_without_one():
    result = compare({a: [4, 4, 4] for a in ("iampdm", "rbdm", "nia")})
    assert math.isnan(result["kruskal"]["H"]) and "identical" in result["kruskal"]["reason"]


def test_small_group_through_the_cli(tmp_path):
    f = tmp_path / "small.csv"
    f.write_text(
        "participant,algorithm,score\n1,iampdm,5\n2,iampdm,6\n"
        + "".join(f"{p},{a},{p + k}\n" for p in (1, 2, 3) for k, a in ((0, "rbdm"), (5, "nia")))
    )
    r = run_main("analyze", "ratings", f, "--json", check=False)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["groups"]["iampdm"]["n"] == 2 and "warning" in out["groups"]["iampdm"]
    assert out["kruskal"]["H"] is None and out["kruskal"]["reason"]
    assert out["warnings"]
    r = run_main("analyze", "ratings", f, check=False)
    assert r.returncode == 0 and "warning" in r.stdout and "not tested" in r.stdout


# ---- bad CSV files ---------------------------------------------------------------------

GOOD = ["1,iampdm,5", "1,rbdm,6", "1,nia,7", "2,iampdm,4", "2,rbdm,5"]


def write(tmp_path, lines, header="participant,algorithm,score") -> Path:
    f = tmp_path / "ratings.csv"
    f.write_text("\n".join([header, *lines]) + "\n")
    return f


def error_of(path: Path, reader=ratings) -> str:
    with pytest.raises(AnalysisError) as e:
        reader(path)
    assert str(path) in str(e.value)
    return str(e.value)


def test_missing_column(tmp_path):
    msg = error_of(write(tmp_path, ["1,iampdm,5"], header="participant,algorithm,points"))
    assert "score" in msg and "points" in msg  # what is missing, and what the file has


@pytest.mark.parametrize(
    "cell, words", [("abc", ["'abc'", "not a number"]), ("", ["empty"]), ("inf", ["finite"]), ("nan", ["finite"])]
)
def test_bad_score_names_row_and_column(tmp_path, cell, words):
    lines = [*GOOD[:3], f"2,iampdm,{cell}", *GOOD[4:]]  # the 4th data row, line 5 of the file
    msg = error_of(write(tmp_path, lines))
    assert "row 4 " in msg and "line 5" in msg and "'score'" in msg
    assert all(w in msg for w in words)


def test_unknown_algorithm(tmp_path):
    msg = error_of(write(tmp_path, [*GOOD[:2], "1,mpc,7"]))
    assert "row 3 " in msg and "'algorithm'" in msg and "'mpc'" in msg
    assert "iampdm, rbdm, nia" in msg


def test_duplicate_rating_and_no_rows(tmp_path):
    msg = error_of(write(tmp_path, [*GOOD, "1,rbdm,3"]))
    assert "row 6 " in msg and "already rated rbdm in row 2" in msg
    assert "no data rows" in error_of(write(tmp_path, []))


def test_bad_csv_through_the_cli(tmp_path):
    f = write(tmp_path, [*GOOD[:3], "2,iampdm,abc"])
    r = run_main("analyze", "ratings", f, "--json", check=False)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("experiment: error: ")
    assert "row 4 " in r.stderr and "'score'" in r.stderr and "abc" in r.stderr


# ---- trials ----------------------------------------------------------------------------

TRIAL_HEADER = "participant,scenario,algorithm,T_end,TTC_avg,DST_avg"
BASE = {"iampdm": 10, "rbdm": 30, "nia": 50}


def trial_file(tmp_path) -> Path:
    """3 participants × 2 trials per scenario × algorithm, T_end = base + 10k + 4i + 2j.

    Per trial, IAMPDM in delayed_crossing has 10, 12, …, 20 (mean 15, SD √14); per
    participant its means are 11, 15, 19 (mean 15, SD 4). The groups never overlap."""
    lines = [TRIAL_HEADER]
    for k, scenario in enumerate(("delayed_crossing", "delayed_remaining")):
        for alg, base in BASE.items():
            for i in range(3):
                for j in range(2):
                    t = base + 10 * k + 4 * i + 2 * j
                    lines.append(f"P{i},{scenario},{alg},{t},{t / 2},{t / 10}")
    f = tmp_path / "trials.csv"
    f.write_text("\n".join(lines) + "\n")
    return f


def check_trials(per_trial: dict, per_person: dict) -> None:
    assert set(per_trial["scenarios"]) == {"delayed_crossing", "delayed_remaining"}
    t, p = (r["scenarios"]["delayed_crossing"]["T_end"] for r in (per_trial, per_person))
    assert [t["groups"][a]["n"] for a in BASE] == [6, 6, 6]
    assert [p["groups"][a]["n"] for a in BASE] == [3, 3, 3]  # one value per participant
    assert t["groups"]["iampdm"]["mean"] == pytest.approx(15) == p["groups"]["iampdm"]["mean"]
    assert t["groups"]["iampdm"]["std"] == pytest.approx(math.sqrt(14))
    assert p["groups"]["iampdm"]["std"] == pytest.approx(4)
    # Separated ranks: per trial H = 12/(18·19)·(21² + 57² + 93²)/6 − 57 ≈ 15.158 ≥ 9.21,
    # per participant H = 7.2 < 9.21, so only the per-trial analysis rejects H0.
    assert t["kruskal"]["H"] == pytest.approx(12 / 342 * (21**2 + 57**2 + 93**2) / 6 - 57)
    assert t["kruskal"]["reject"] is True
    assert p["kruskal"]["H"] == pytest.approx(7.2) and p["kruskal"]["reject"] is False
    # U = 0 both ways; exact p = 2 / C(12, 6) per trial, 2 / C(6, 3) per participant.
    assert t["mannwhitney"]["p"] == pytest.approx(2 / 924) and p["mannwhitney"]["p"] == pytest.approx(0.1)
    rem = per_person["scenarios"]["delayed_remaining"]["TTC_avg"]["groups"]["nia"]
    assert rem["mean"] == pytest.approx((60 + 5) / 2)  # participant means 61, 65, 69, halved


def test_trials_per_trial_and_per_participant(tmp_path):
    f = trial_file(tmp_path)
    per_trial, per_person = trials(f), trials(f, per_participant=True)
    check_trials(per_trial, per_person)
    text = format_trials(per_person)
    assert "delayed_remaining / DST_avg" in text and "participant" in text


def test_trials_through_the_cli(tmp_path):
    f = trial_file(tmp_path)
    a = run_main("analyze", "trials", f, "--json", check=False)
    b = run_main("analyze", "trials", f, "--json", "--per-participant", check=False)
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    check_trials(json.loads(a.stdout), json.loads(b.stdout))


def test_trials_bad_cells(tmp_path):
    f = tmp_path / "trials.csv"
    f.write_text(f"{TRIAL_HEADER}\nP1,delayed_crossing,nia,20,5,1\nP1,delayed_crossing,nia,,5,1\n")
    msg = error_of(f, trials)
    assert "row 2 " in msg and "'T_end'" in msg and "empty" in msg
    f.write_text(f"{TRIAL_HEADER}\nP1,crossing_late,nia,20,5,1\n")
    msg = error_of(f, trials)
    assert "row 1 " in msg and "'scenario'" in msg and "delayed_remaining" in msg
    f.write_text("participant,scenario,algorithm,T_end\nP1,crossing,nia,20\n")
    msg = error_of(f, trials)
    assert "TTC_avg" in msg and "DST_avg" in msg


def test_format_ratings_of_small_groups_does_not_crash():
    text = format_ratings(compare({"iampdm": [1.0]}))
    assert "n/a" in text and "not tested" in text
    text = format_ratings(compare({"iampdm": [1, 2, 3], "rbdm": [4, 5, 6], "nia": [7, 8, 9]}))
    assert "keep H0 (H < 9.21)" in text


# ---- property --------------------------------------------------------------------------

# Bounded magnitudes: near the float limit, Q3 − Q1 overflows; measured metrics never get there.
samples = st.lists(st.floats(min_value=-1e9, max_value=1e9, allow_nan=False), max_size=40)


@given(samples)
def test_iqr_kept_within_fences_and_partition_is_a_permutation(values):
    kept, removed = remove_outliers(values)
    assert sorted(kept + removed) == sorted(float(v) for v in values)
    if values:
        q1, q3 = np.percentile(values, [25, 75])
        lo, hi = q1 - 1.5 * (q3 - q1), q3 + 1.5 * (q3 - q1)
        assert all(lo <= v <= hi for v in kept)
        assert all(v < lo or v > hi for v in removed)
