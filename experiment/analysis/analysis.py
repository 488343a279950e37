"""Statistics of the paper (SPEC §11): IQR outlier removal, mean/SD, Kruskal–Wallis, Mann–Whitney.

The statistics (``remove_outliers``, ``compare``) are pure: values in, dicts out. The CSV
readers (``ratings``, ``trials``) validate a file and hand plain lists to ``compare``; the
``format_*`` functions turn the dicts into terminal tables.

Reading of SPEC §11 used here: outliers are removed first and *everything* — mean, SD,
Kruskal–Wallis and Mann–Whitney — is computed on the kept values. This is the only reading
that reproduces all of the paper's published Q2 numbers (Appendix B, participant 21
excluded): kept values give IAMPDM 10.00 (SD 2.690, the two scores of 1 removed), RBDM
11.04 (3.665), NIA 7.04 (3.629), H = 14.56, Mann–Whitney p = 0.154. Testing on all values
instead gives H = 13.44 and p = 0.070, and means of all values give IAMPDM 9.25 (SD 3.615).
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from ..core.metrics import METRICS as METRICS  # where the other parts have found it

ALGORITHMS = ("iampdm", "rbdm", "nia")
SCENARIOS = ("crossing", "remaining", "delayed_crossing", "delayed_remaining")
MIN_N = 3  # fewer kept values than this: a group is reported but not tested
ALPHA = 0.01
# The paper compares H with the rounded χ²(df=2, α=0.01) = 9.21; rounding the exact
# 9.2103… the same way keeps the decision identical to the paper's for H in [9.21, 9.2103).
CRITICAL_H = round(float(stats.chi2.ppf(1 - ALPHA, len(ALGORITHMS) - 1)), 2)
NAN = float("nan")


class AnalysisError(ValueError):
    """An input file or sample cannot be analysed; the message names file, row and column."""


def iqr_fences(values: ArrayLike) -> tuple[float, float]:
    """(Q1 − 1.5·IQR, Q3 + 1.5·IQR) with numpy's default (linear) percentiles."""
    q1, q3 = np.percentile(np.asarray(values, dtype=float), [25, 75])
    iqr = q3 - q1
    return float(q1 - 1.5 * iqr), float(q3 + 1.5 * iqr)


def remove_outliers(values: Iterable[float]) -> tuple[list[float], list[float]]:
    """Split values into (kept, removed) by the IQR rule; both keep the input order.

    Values on a fence are kept (the interval is closed)."""
    values = [float(v) for v in values]
    if not values:
        return [], []
    lo, hi = iqr_fences(values)
    kept = [v for v in values if lo <= v <= hi]
    removed = [v for v in values if not lo <= v <= hi]
    return kept, removed


def _summary(kept: list[float], removed: list[float]) -> dict:
    n = len(kept)
    group = {
        "n": n,
        "mean": float(np.mean(kept)) if n >= 1 else NAN,
        "std": float(np.std(kept, ddof=1)) if n >= 2 else NAN,
        "removed": removed,
    }
    if n < MIN_N:
        group["warning"] = f"only {n} value(s) after outlier removal (need {MIN_N} for the tests)"
    return group


def describe(values) -> dict:
    """One group's summary as :func:`compare` gives it: mean, SD and n after IQR outlier removal."""
    return _summary(*remove_outliers([float(v) for v in values]))


def compare(groups: dict) -> dict:
    """SPEC §11 steps 1–4 for one comparison of the three algorithms.

    ``groups`` maps algorithm name to its values (a missing algorithm counts as empty).
    Every step uses the values left after IQR outlier removal (see the module docstring
    for why). Kruskal–Wallis is scipy's tie-corrected H with df = 2, H0 rejected when
    H ≥ 9.21; Mann–Whitney is scipy's two-sided test of IAMPDM vs RBDM with its default
    method (normal approximation with tie and continuity correction once there are ties
    or more than 8 values per group, which gives the paper's p = 0.154). A test runs only
    when each group it involves keeps at least 3 values. Undefined numbers are NaN, with
    a ``reason`` on the test and messages in ``warnings``.
    """
    unknown = sorted(set(groups) - set(ALGORITHMS))
    if unknown:
        raise AnalysisError(f"unknown algorithm(s) {unknown}; expected {list(ALGORITHMS)}")
    split = {}
    for a in ALGORITHMS:
        values = [float(v) for v in groups.get(a, ())]
        if not all(math.isfinite(v) for v in values):
            raise AnalysisError(f"non-finite value in group {a!r}")
        split[a] = remove_outliers(values)
    kept = {a: split[a][0] for a in ALGORITHMS}
    summaries = {a: _summary(*split[a]) for a in ALGORITHMS}
    warnings = [f"{a}: {g['warning']}" for a, g in summaries.items() if "warning" in g]

    def too_small(names) -> str | None:
        small = [a for a in names if len(kept[a]) < MIN_N]
        return f"fewer than {MIN_N} values after outlier removal in: {', '.join(small)}" if small else None

    kw: dict[str, float | bool | str | None] = {
        "H": NAN,
        "p": NAN,
        "df": len(ALGORITHMS) - 1,
        "critical": CRITICAL_H,
        "reject": None,
    }
    reason = too_small(ALGORITHMS)
    if not reason:
        with np.errstate(invalid="ignore"):  # scipy divides 0/0 when every value ties
            h, p = stats.kruskal(*(kept[a] for a in ALGORITHMS))
        if math.isfinite(h):
            kw.update(H=float(h), p=float(p), reject=bool(h >= CRITICAL_H))
        else:
            reason = "all values are identical (H undefined)"
    if reason:
        kw["reason"] = reason
        warnings.append(f"Kruskal–Wallis not computed: {reason}")

    mw = {"a": "iampdm", "b": "rbdm", "U": NAN, "p": NAN}
    reason = too_small(("iampdm", "rbdm"))
    if reason:
        mw["reason"] = reason
        warnings.append(f"Mann–Whitney not computed: {reason}")
    else:
        u, p = stats.mannwhitneyu(kept["iampdm"], kept["rbdm"], alternative="two-sided")
        mw.update(U=float(u), p=float(p))
    return {"groups": summaries, "kruskal": kw, "mannwhitney": mw, "warnings": warnings}


# ---- CSV reading -----------------------------------------------------------------------

Row = dict[str, str]  # a data row: column -> stripped cell


def _rows(path: Path, required: tuple[str, ...]) -> Iterator[tuple[int, int, Row]]:
    """Yield (row number, line number, {column: stripped cell}) for each non-blank data row.

    Row numbers count data rows from 1 below the header, as a user counts them in a
    spreadsheet; the file line number is given too, since editors show that one."""
    # utf-8-sig: a spreadsheet's byte-order mark would otherwise glue onto the first header.
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        try:
            yield from _read_rows(path, reader, required)
        except csv.Error as e:  # e.g. a cell over 128 kB, a NUL byte
            raise AnalysisError(f"{path}: line {reader.line_num}: not readable as CSV ({e})") from None
        except UnicodeDecodeError as e:
            raise AnalysisError(f"{path}: not UTF-8 text (near line {reader.line_num + 1}, {e.reason})") from None


def _read_rows(path: Path, reader, required: tuple[str, ...]) -> Iterator[tuple[int, int, Row]]:
    header = [h.strip() for h in next(reader, [])]
    missing = [c for c in required if c not in header]
    if missing:
        raise AnalysisError(
            f"{path}: missing column(s) {missing}; the file has columns {header}, needs {list(required)}"
        )
    for row_no, cells in enumerate(reader, start=1):
        if not any(c.strip() for c in cells):
            continue  # blank line: counted as a row, but carries no data
        cells = [c.strip() for c in cells] + [""] * (len(header) - len(cells))
        yield row_no, reader.line_num, dict(zip(header, cells))


def _where(path: Path, row_no: int, line_no: int, column: str) -> str:
    return f"{path}: row {row_no} (data rows counted from 1 below the header; file line {line_no}), column {column!r}"


def _name(path: Path, row_no: int, line_no: int, row: Row, column: str, allowed: tuple[str, ...]) -> str:
    value = row[column].lower()  # the paper writes IAMPDM; accept any case
    if value not in allowed:
        raise AnalysisError(
            f"{_where(path, row_no, line_no, column)}: unknown value {row[column]!r}; allowed: {', '.join(allowed)}"
        )
    return value


def _number(path: Path, row_no: int, line_no: int, row: Row, column: str) -> float:
    text = row[column]
    where = _where(path, row_no, line_no, column)
    if text == "":
        raise AnalysisError(f"{where}: empty cell, a number is needed")
    try:
        value = float(text)
    except ValueError:
        raise AnalysisError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise AnalysisError(
            f"{where}: {text!r} is not a finite number (leave trials with an undefined metric out of the file)"
        )
    return value


def _participant(path: Path, row_no: int, line_no: int, row: Row) -> str:
    if row["participant"] == "":
        raise AnalysisError(f"{_where(path, row_no, line_no, 'participant')}: empty cell")
    return row["participant"]


def ratings(path: Path, scale: tuple[float, float] = (0, 15)) -> dict:
    """Q2 ratings from a long CSV (participant, algorithm, score) through ``compare``; a score
    outside ``scale`` (the questionnaire's range, SPEC: 0–15) is an error, not data."""
    path = Path(path)
    scores: dict[str, list[float]] = {a: [] for a in ALGORITHMS}
    seen: dict[tuple[str, str], int] = {}
    for row_no, line_no, row in _rows(path, ("participant", "algorithm", "score")):
        who = _participant(path, row_no, line_no, row)
        alg = _name(path, row_no, line_no, row, "algorithm", ALGORITHMS)
        score = _number(path, row_no, line_no, row, "score")
        if not scale[0] <= score <= scale[1]:
            raise AnalysisError(
                f"{_where(path, row_no, line_no, 'score')}: {row['score']} is outside the scale "
                f"{scale[0]:g}–{scale[1]:g} (--scale LO:HI if the questionnaire's differs)"
            )
        if (who, alg) in seen:  # a second rating would silently weigh one person double
            raise AnalysisError(
                f"{_where(path, row_no, line_no, 'participant')}: participant {who!r} "
                f"already rated {alg} in row {seen[who, alg]}"
            )
        seen[who, alg] = row_no
        scores[alg].append(score)
    if not seen:
        raise AnalysisError(f"{path}: no data rows")
    return compare(scores)


def trials(path: Path, per_participant: bool = False) -> dict:
    """Objective metrics per scenario and metric through ``compare``.

    The unit of analysis is one trial, or with ``per_participant`` one participant's mean
    over their trials of that scenario × algorithm (so n is at most the participant count).
    """
    path = Path(path)
    # values[scenario][metric][algorithm][participant] -> that participant's trial values
    values: dict[str, dict[str, dict[str, dict[str, list[float]]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    )
    for row_no, line_no, row in _rows(path, ("participant", "scenario", "algorithm", *METRICS)):
        who = _participant(path, row_no, line_no, row)
        scenario = _name(path, row_no, line_no, row, "scenario", SCENARIOS)
        alg = _name(path, row_no, line_no, row, "algorithm", ALGORITHMS)
        for metric in METRICS:
            values[scenario][metric][alg][who].append(_number(path, row_no, line_no, row, metric))
    if not values:
        raise AnalysisError(f"{path}: no data rows")

    def sample(by_participant: dict) -> list[float]:
        if per_participant:
            return [float(np.mean(v)) for v in by_participant.values()]
        return [x for v in by_participant.values() for x in v]

    return {
        "unit": "participant" if per_participant else "trial",
        "scenarios": {
            s: {m: compare({a: sample(values[s][m][a]) for a in values[s][m]}) for m in METRICS}
            for s in SCENARIOS
            if s in values
        },
    }


# ---- terminal tables -------------------------------------------------------------------


def _fmt(x, spec: str) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def _format_compare(result: dict, title: str) -> list[str]:
    lines = [title, f"  {'algorithm':<9} {'n':>4} {'mean':>10} {'SD':>10}  removed"]
    for alg, g in result["groups"].items():
        removed = ", ".join(f"{v:g}" for v in g["removed"]) or "-"
        lines.append(
            f"  {alg.upper():<9} {g['n']:>4} {_fmt(g['mean'], '.2f'):>10} {_fmt(g['std'], '.3f'):>10}  {removed}"
        )
    kw, mw = result["kruskal"], result["mannwhitney"]
    crit = kw["critical"]
    verdict = {True: f"reject H0 (H >= {crit:.2f})", False: f"keep H0 (H < {crit:.2f})", None: "not tested"}[
        kw["reject"]
    ]
    lines.append(
        f"  Kruskal–Wallis  H = {_fmt(kw['H'], '.2f')}  df = {kw['df']}  p = {_fmt(kw['p'], '.3g')}  -> {verdict}"
    )
    lines.append(
        f"  Mann–Whitney {mw['a'].upper()} vs {mw['b'].upper()}  U = {_fmt(mw['U'], 'g')}  p = {_fmt(mw['p'], '.3g')}"
    )
    lines += [f"  warning: {w}" for w in result["warnings"]]
    return lines


def format_ratings(result: dict) -> str:
    """The ratings result as a plain-text table."""
    return "\n".join(_format_compare(result, "Ratings (SPEC §11, outliers removed by the IQR rule)"))


def format_trials(result: dict) -> str:
    """The trials result as plain-text tables, one per scenario × metric."""
    lines = [f"Objective metrics, unit of analysis: {result.get('unit', 'trial')}"]
    for scenario, metrics in result["scenarios"].items():
        for metric, res in metrics.items():
            lines += ["", *_format_compare(res, f"{scenario} / {metric}")]
    return "\n".join(lines)
