"""Within-subject statistics beside the paper's (which stay as published, in ``analysis``).

Every participant meets all three algorithms, so the unit of analysis here is the
participant: one mean per participant × algorithm (of their trials in a scenario, or
their Q2 score). On those:

- Friedman test over the three algorithms, effect size Kendall's W = χ²_F / (n·(k − 1));
- Wilcoxon signed-rank tests of each pair (two-sided, scipy's default method), effect
  sizes: the mean paired difference with its t interval [metric units], and the
  matched-pairs rank-biserial correlation r = (R⁺ − R⁻)/(R⁺ + R⁻) (zero differences
  dropped, as the test drops them);
- Holm's correction over every test of the analysis (one family), at α = 0.05.

Confidence intervals are 95 %; those of W and r are percentile bootstraps over
participants (seeded, so a report is reproducible). Only participants with data for all
three algorithms enter a comparison (complete cases); how many were left out is reported.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike
from scipy import stats

from .analysis import ALGORITHMS, METRICS

ALPHA = 0.05
PAIRS = (("iampdm", "rbdm"), ("iampdm", "nia"), ("rbdm", "nia"))
MIN_PARTICIPANTS = 3
BOOTSTRAP = 2000
NAN = float("nan")


def holm(pvalues: ArrayLike) -> list[float]:
    """Holm–Bonferroni adjusted p-values, in the input order; NaN stays NaN and is not counted."""
    p = np.asarray(pvalues, dtype=float)
    ok = np.flatnonzero(np.isfinite(p))
    out = np.full(p.shape, NAN)
    order = ok[np.argsort(p[ok], kind="stable")]
    m, running = len(order), 0.0
    for i, j in enumerate(order):
        running = max(running, min(1.0, (m - i) * p[j]))
        out[j] = running
    return out.tolist()


def participant_means(trials: pd.DataFrame, scenario: str, metric: str) -> pd.DataFrame:
    """participant × algorithm: each participant's mean of ``metric`` over their trials of the
    scenario with T_end and the metric defined; complete cases only."""
    sel = trials[(trials["scenario"] == scenario)]
    sel = sel[np.isfinite(sel["T_end"].to_numpy(float)) & np.isfinite(sel[metric].to_numpy(float))]
    return _wide(sel, metric)


def _wide(rows: pd.DataFrame, column: str) -> pd.DataFrame:
    if rows.empty:
        return pd.DataFrame(columns=list(ALGORITHMS), dtype=float)
    wide = rows.pivot_table(index="participant", columns="algorithm", values=column, aggfunc="mean")
    return wide.reindex(columns=list(ALGORITHMS)).astype(float)


def kendall_w(table: np.ndarray) -> float:
    """Kendall's W of an n × k table from the Friedman statistic (scipy's, tie-corrected)."""
    n, k = table.shape
    if n < 2 or np.all(table == table[:, :1]):
        return NAN
    return float(stats.friedmanchisquare(*table.T).statistic) / (n * (k - 1))


def rank_biserial(a: np.ndarray, b: np.ndarray) -> float:
    """Matched-pairs rank-biserial correlation of a − b, zero differences dropped."""
    d = np.asarray(a, float) - np.asarray(b, float)
    d = d[d != 0]
    if d.size == 0:
        return NAN
    r = stats.rankdata(np.abs(d))
    plus, minus = r[d > 0].sum(), r[d < 0].sum()
    return float((plus - minus) / (plus + minus))


def _w_many(tables: np.ndarray) -> np.ndarray:
    """Kendall's W of many n × 3 tables at once (B, n, 3), tie-corrected as scipy's Friedman."""
    _, n, k = tables.shape
    ranks = stats.rankdata(tables, axis=2)
    chi = 12.0 / (n * k * (k + 1)) * np.sum(ranks.sum(axis=1) ** 2, axis=1) - 3 * n * (k + 1)
    a, b, c = tables[..., 0], tables[..., 1], tables[..., 2]
    pairs = (a == b).astype(int) + (a == c) + (b == c)  # k = 3: 1 equal pair is a tie of 2, 3 of all 3
    ties = np.sum(np.where(pairs == 3, 24.0, np.where(pairs == 1, 6.0, 0.0)), axis=1)
    corr = 1.0 - ties / (n * k * (k * k - 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(corr > 0, chi / corr, np.nan) / (n * (k - 1))


def _r_many(pairs: np.ndarray) -> np.ndarray:
    """Rank-biserial r of many n × 2 tables (B, n, 2): zeros take the lowest ranks, so the
    ranks among the non-zero differences are the overall ranks less the count of zeros."""
    d = pairs[..., 0] - pairs[..., 1]
    r = stats.rankdata(np.abs(d), axis=1) - np.sum(d == 0, axis=1, keepdims=True)
    plus, minus = np.sum(np.where(d > 0, r, 0), axis=1), np.sum(np.where(d < 0, r, 0), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (plus - minus) / (plus + minus)


def _bootstrap(
    many: Callable[[np.ndarray], np.ndarray], table: np.ndarray, rng: np.random.Generator, n_boot: int
) -> list[float]:
    """Percentile interval of a statistic over participants resampled with replacement."""
    n = table.shape[0]
    values = many(table[rng.integers(0, n, (n_boot, n))])
    values = values[np.isfinite(values)]
    if values.size < n_boot / 2:
        return [NAN, NAN]
    return [float(np.percentile(values, 2.5)), float(np.percentile(values, 97.5))]


def compare_within(wide: pd.DataFrame, seed: int = 0, n_boot: int = BOOTSTRAP) -> dict:
    """Friedman and the pairwise Wilcoxon tests on one participant × algorithm table.

    ``n_boot=0`` skips the bootstrap intervals (the power analysis needs only p-values)."""
    full = wide.dropna()
    table = full[list(ALGORITHMS)].to_numpy(float)
    n = table.shape[0]
    out: dict = {
        "n": n,
        "left_out": int(len(wide) - n),
        "means": {a: float(full[a].mean()) if n else NAN for a in ALGORITHMS},
        "sds": {a: float(full[a].std(ddof=1)) if n > 1 else NAN for a in ALGORITHMS},
    }
    rng = np.random.default_rng(seed)
    fr = {"test": "Friedman", "statistic": NAN, "p": NAN, "effect": "Kendall's W", "value": NAN, "ci": [NAN, NAN]}
    if n < MIN_PARTICIPANTS:
        fr["reason"] = f"fewer than {MIN_PARTICIPANTS} participants with all three algorithms"
    elif np.all(table == table[:, :1]):
        fr["reason"] = "every participant has the same value for all three algorithms"
    else:
        res = stats.friedmanchisquare(*table.T)
        fr.update(statistic=float(res.statistic), p=float(res.pvalue), value=kendall_w(table))
        if n_boot:
            fr["ci"] = _bootstrap(_w_many, table, rng, n_boot)
    out["friedman"] = fr
    out["pairs"] = []
    col = {a: i for i, a in enumerate(ALGORITHMS)}
    for a, b in PAIRS:
        x, y = table[:, col[a]], table[:, col[b]]
        w = {"a": a, "b": b, "test": "Wilcoxon", "statistic": NAN, "p": NAN, "effect": "rank-biserial r"}
        w.update(value=NAN, ci=[NAN, NAN], mean_diff=NAN, mean_diff_ci=[NAN, NAN])
        d = x - y
        if n < MIN_PARTICIPANTS:
            w["reason"] = f"fewer than {MIN_PARTICIPANTS} participants with both algorithms"
        elif np.all(d == 0):
            w["reason"] = "all paired differences are zero"
        else:
            res = stats.wilcoxon(x, y)
            half = float(stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / math.sqrt(n))
            w.update(statistic=float(res.statistic), p=float(res.pvalue), value=rank_biserial(x, y))
            w.update(mean_diff=float(d.mean()), mean_diff_ci=[float(d.mean() - half), float(d.mean() + half)])
            if n_boot:
                w["ci"] = _bootstrap(_r_many, np.c_[x, y], rng, n_boot)
        out["pairs"].append(w)
    return out


def q2_table(answers: pd.DataFrame, included: set[str], questionnaire: str = "final", item: str = "q2") -> pd.DataFrame:
    """participant × algorithm Q2 scores of the included participants."""
    sel = answers[
        (answers["questionnaire"] == questionnaire)
        & (answers["item"] == item)
        & answers["participant"].isin(included)
        & (answers["algorithm"] != "")
    ]
    scale = sel["value"].map(lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)).astype(bool)
    sel = sel[scale]  # a bool mask even when empty: an empty object mask would select columns
    return _wide(sel.astype({"value": float}), "value")


def analyze(
    trials: pd.DataFrame,
    answers: pd.DataFrame | None,
    included: set[str],
    scenarios: Iterable[str],
    seed: int = 0,
    n_boot: int = BOOTSTRAP,
) -> dict:
    """Every within-subject comparison of a study (Q2 too, given answers), Holm-corrected as one family."""
    comparisons = {}
    for sc in scenarios:
        for m in METRICS:
            comparisons[f"{sc} / {m}"] = compare_within(participant_means(trials, sc, m), seed, n_boot)
    if answers is not None:
        comparisons["Q2"] = compare_within(q2_table(answers, included), seed, n_boot)
    tests = [(c, r["friedman"]) for c, r in comparisons.items()] + [
        (c, w) for c, r in comparisons.items() for w in r["pairs"]
    ]
    for (_, t), p in zip(tests, holm([t["p"] for _, t in tests])):
        t["p_holm"] = p
        t["reject"] = None if math.isnan(p) else bool(p < ALPHA)
    return {"alpha": ALPHA, "correction": "Holm", "tests": len(tests), "comparisons": comparisons}


UNIT = {"T_end": "s", "TTC_avg": "s", "DST_avg": "m/s²", "Q2": "points (0–15)"}

COLUMNS = {
    "comparison": "scenario / metric (participant means of their trials), or Q2 (one score per participant)",
    "test": "Friedman over the three algorithms, or Wilcoxon signed-rank of the pair (two-sided)",
    "n": "participants with data for all three algorithms",
    "statistic": "Friedman χ² (df = 2), or Wilcoxon W = the smaller of the signed-rank sums",
    "p": "p-value of the test, uncorrected",
    "p (Holm)": f"p-value after Holm's correction over every test in this table; significant below α = {ALPHA}",
    "significant": f"p (Holm) < {ALPHA}",
    "effect size": "Kendall's W (0: no agreement, 1: every participant ranks the algorithms alike), "
    "or rank-biserial r (−1..1; > 0: the first algorithm higher)",
    "95% CI": "bootstrap percentile interval of the effect size over participants",
    "mean difference": "mean over participants of first − second algorithm, in the comparison's unit",
    "mean difference 95% CI": "t interval of that mean difference",
}


def table(result: dict) -> pd.DataFrame:
    """One row per test, columns as COLUMNS describes them."""
    rows = []
    for c, r in result["comparisons"].items():
        unit = UNIT[c.split(" / ")[-1]]
        for t in (r["friedman"], *r["pairs"]):
            pair = f" {t['a'].upper()} vs {t['b'].upper()}" if "a" in t else ""
            md, mci = t.get("mean_diff", NAN), t.get("mean_diff_ci", [NAN, NAN])
            rows.append(
                {
                    "comparison": c,
                    "test": t["test"] + pair,
                    "n": r["n"],
                    "statistic": t["statistic"],
                    "p": t["p"],
                    "p (Holm)": t["p_holm"],
                    "significant": t["reject"],
                    "effect size": f"{t['effect']} = {_num(t['value'])}",
                    "95% CI": _interval(t["ci"]),
                    "mean difference": "" if "a" not in t else f"{_num(md)} {unit}",
                    "mean difference 95% CI": "" if "a" not in t else _interval(mci),
                }
            )
    return pd.DataFrame(rows, columns=list(COLUMNS))


def means_table(result: dict) -> pd.DataFrame:
    """Mean and SD over participants of their per-participant means, per comparison and algorithm."""
    rows = []
    for c, r in result["comparisons"].items():
        row = {"comparison": c, "unit": UNIT[c.split(" / ")[-1]], "n": r["n"], "left out": r["left_out"]}
        for a in ("nia", "rbdm", "iampdm"):
            row[f"μ {a.upper()}"], row[f"σ {a.upper()}"] = r["means"][a], r["sds"][a]
        rows.append(row)
    return pd.DataFrame(rows)


def _num(v: float | None) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.3g}"


def _interval(ci: Sequence[float]) -> str:
    return "–" if not all(math.isfinite(v) for v in ci) else f"[{ci[0]:.3g}, {ci[1]:.3g}]"


MEANS_NOTE = (
    "Beside the paper's analysis, which treats every trial as an independent observation: here each "
    "participant counts once, with the mean of their trials per algorithm (Q2: their score). μ and σ are "
    "the mean and SD over participants (ddof = 1); n counts participants with data for all three algorithms, "
    "'left out' those without. No outliers are removed."
)
TESTS_NOTE = (
    f"Friedman and Wilcoxon signed-rank tests on the participant means, {BOOTSTRAP} bootstrap resamples for "
    f"the effect sizes' intervals, Holm's correction over every test in the table (α = {ALPHA}). "
    "The columns:"
)


def legend(name: str) -> str:
    """What the columns of the within-subject tables mean, for their Markdown files."""
    if name == "within":
        return "\n" + TESTS_NOTE + "\n\n" + "".join(f"- **{k}**: {v}\n" for k, v in COLUMNS.items())
    if name == "within_means":
        return "\n" + MEANS_NOTE + "\n"
    return ""
