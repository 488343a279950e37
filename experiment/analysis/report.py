"""The paper's results (SPEC §11) from a directory of participant stores.

``analyze_store`` reads every participant, unblinds the colors with each one's key,
collects plain rows (one per objective trial, one per answer), runs
``analysis.compare`` on them and writes the paper's tables (CSV, Markdown, LaTeX),
box plots (PNG), ``summary.json`` and one self-contained ``report.html``.
Statistics live in ``analysis``; this module only gathers, arranges and writes.
"""

from __future__ import annotations

import io
import json
import os
import time
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..wire.messages import json_safe
from . import within
from .analysis import ALGORITHMS, METRICS, compare, remove_outliers
from .crossings import crossing_tables
from .factors import DELAYED, by_factor, factor_tables, objective_scenarios, study_factors
from .page import page, reading
from .pedestrians import PEDESTRIANS, pedestrian_tables
from .tables import (
    LABEL,
    ORDER,
    TITLE,
    UNIT,
    intermediate_table,
    kruskal_table,
    latex,
    mannwhitney_table,
    markdown,
    q1_table,
    scenario_table,
    score_table,
)

# The final questionnaire of protocols/varga2026.yaml (the session records it as block 0) and
# its items Q1 (a color) and Q2 (a score per color); other scale items count as "intermediate".
FINAL, FINAL_BLOCK, Q1, Q2 = "final", 0, "q1", "q2"


class ReportError(ValueError):
    """The data directory cannot be analysed; the message says why and names participants."""


# ---- reading ---------------------------------------------------------------------------


def collect(
    data_dir: Path, say=lambda msg: None, skipped: list[str] | None = None
) -> tuple[list[dict], pd.DataFrame, pd.DataFrame]:
    """(participants, objective trial rows, answer rows), colors already unblinded. A store
    that cannot be read is skipped and named in ``skipped`` (without it, it is an error)."""
    from ..study.store import STORE_FILE, StoreError, participants

    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise ReportError(f"data directory {data_dir} does not exist")
    ids = participants(data_dir)
    if not ids:
        raise ReportError(f"no participants in {data_dir} (expected sub-directories with a {STORE_FILE})")
    people: list[dict] = []
    trials: list[dict] = []
    answers: list[dict] = []
    for n, pid in enumerate(ids, 1):
        say(f"reading {pid} ({n}/{len(ids)})")
        n_trials, n_answers = len(trials), len(answers)
        try:
            people.append(_read(data_dir, pid, trials, answers))
        except StoreError as e:
            if skipped is None:
                raise
            del trials[n_trials:], answers[n_answers:]  # nothing of a store read half-way
            skipped.append(f"{pid}: {e}")
            say(f"skipped {pid}: {e}")
    if not people:
        raise ReportError(f"no readable participant in {data_dir}: " + "; ".join(skipped or []))
    studies: dict = {}
    for p in people:
        studies.setdefault(p["study"], []).append(p["id"])
    if len(studies) > 1:  # pooling two studies would mix different protocols into one test
        raise ReportError(
            "participants of different studies in "
            + str(data_dir)
            + ": "
            + "; ".join(f"{s}: {', '.join(who)}" for s, who in studies.items())
        )
    cols = ["participant", "questionnaire", "block", "item", "value", "algorithm"]
    return (
        people,
        pd.DataFrame(trials, columns=["participant", "scenario", "algorithm", *METRICS]),
        pd.DataFrame(answers, columns=cols),
    )


def _read(data_dir: Path, pid: str, trials: list, answers: list) -> dict:
    """One participant's record; their trial and answer rows are appended to ``trials``, ``answers``."""
    from ..study.session import active_trials
    from ..study.store import open_participant

    with open_participant(data_dir, pid, readonly=True) as st:
        key, protocol = st.color_key(), st.meta("protocol") or {}
        exclusion = st.meta("exclusion")
        planned = sorted({t["scenario"] for t in st.meta("plan") or []})
        done: list[Mapping[str, Any]] = [t for t in active_trials(st) if t["status"] == "complete"]  # METRICS by name
        objective = objective_scenarios(planned)
        for t in done:
            if t["scenario"] in objective:
                trials.append(
                    {
                        "participant": pid,
                        "scenario": t["scenario"],
                        "algorithm": _unblind(key, t["color"], pid),
                        **{m: float("nan") if t[m] is None else t[m] for m in METRICS},
                    }
                )
        for a in st.answers():
            alg = _unblind(key, a["color"], pid) if a["color"] else ""
            if a["item"] == Q1 and a["questionnaire"] == FINAL:  # the answer is a color: unblind it
                alg = _unblind(key, a["value"], pid)
            answers.append(
                {
                    "participant": pid,
                    **{k: a[k] for k in ("questionnaire", "block", "item", "value")},
                    "algorithm": alg,
                }
            )
    return {
        "id": pid,
        "study": protocol.get("study"),
        "sha256": protocol.get("sha256"),
        "complete_trials": len(done),
        "objective_trials": sum(t["scenario"] in objective for t in done),
        "excluded": bool(exclusion),
        "reason": (exclusion or {}).get("reason"),
        "scenarios": planned,
        "protocol": protocol.get("path"),
    }


def _unblind(key: dict, color: str, pid: str) -> str:
    if color not in key:
        raise ReportError(f"{pid}: color {color!r} is not in the participant's color key {sorted(key)}")
    return key[color]


def _finite(col: pd.Series) -> pd.Series:
    # A bool mask even when empty: an empty object-typed mask would select columns, not rows.
    return pd.Series(np.isfinite(col.to_numpy(dtype=float)), index=col.index, dtype=bool)


def _is_scale(col: pd.Series) -> pd.Series:
    """Scale answers are numbers; choice and text answers are strings."""
    return col.map(lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)).astype(bool)


# ---- statistics (pure: rows in, dicts out) --------------------------------------------


def objective_values(trials: pd.DataFrame, scenario: str, metric: str) -> dict[str, list[float]]:
    """One scenario × metric's values per algorithm: trials with this metric and T_end defined
    (no T_end means the trial never resolved, SPEC §7, so none of its metrics compare)."""
    sel = trials[(trials["scenario"] == scenario) & _finite(trials["T_end"]) & _finite(trials[metric])]
    return {a: sel.loc[sel["algorithm"] == a, metric].tolist() for a in ALGORITHMS}


def objective(trials: pd.DataFrame, scenarios=DELAYED) -> tuple[dict, dict]:
    """compare() per delayed scenario × metric, the unit being the trial; plus what was left out."""
    results, left_out = {}, {}
    for sc in scenarios:
        rows = trials[trials["scenario"] == sc]
        resolved = rows[_finite(rows["T_end"])]
        left_out[sc] = {
            "no_T_end": int(len(rows) - len(resolved)),
            **{f"no_{m}": int((~_finite(resolved[m])).sum()) for m in METRICS[1:]},
        }
        results[sc] = {m: compare(objective_values(trials, sc, m)) for m in METRICS}
    return results, left_out


def scale_groups(answers: pd.DataFrame, questionnaire: str, block: int, item: str) -> dict[str, list[float]]:
    """One scale item's scores per algorithm (one per participant and color)."""
    sel = answers[
        (answers["questionnaire"] == questionnaire)
        & (answers["block"] == block)
        & (answers["item"] == item)
        & _is_scale(answers["value"])
        & (answers["algorithm"] != "")
    ]
    return {a: [float(v) for v in sel.loc[sel["algorithm"] == a, "value"]] for a in ALGORITHMS}


def subjective(answers: pd.DataFrame, included: set[str]) -> dict:
    """Q1 counts, Q2 compare() and each intermediate scale item's compare(), of the included only."""
    a = answers[answers["participant"].isin(included)]
    q1 = a[(a["questionnaire"] == FINAL) & (a["item"] == Q1)]
    counts = Counter(q1["algorithm"])
    inter: dict[str, dict] = {}
    items = a[(a["questionnaire"] != FINAL) & _is_scale(a["value"])][["questionnaire", "block", "item"]]
    for qid, block, item in sorted(set(items.itertuples(index=False, name=None))):
        inter.setdefault(f"{qid} block {block}", {})[item] = compare(scale_groups(a, qid, block, item))
    return {
        "participants": len(included),
        "q1": {"counts": {alg: int(counts.get(alg, 0)) for alg in ALGORITHMS}, "n": len(q1)},
        "q2": compare(scale_groups(a, FINAL, FINAL_BLOCK, Q2)),
        "intermediate": inter,
    }


# ---- plots -----------------------------------------------------------------------------


def box_plot(groups: dict, title: str, ylabel: str) -> bytes:
    """A small PNG box plot of all values; matplotlib's 1.5·IQR whiskers mark the very values
    that analysis.remove_outliers drops, so fliers are exactly the removed outliers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4), dpi=100)
    try:
        ax.boxplot([groups.get(a, []) for a in ORDER])
        labels = []
        for a in ORDER:
            kept, removed = remove_outliers(groups.get(a, []))
            labels.append(f"{LABEL[a]}\nn={len(kept)}" + (f" (+{len(removed)} outliers)" if removed else ""))
        ax.set_xticks(range(1, len(ORDER) + 1), labels, fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        return buf.getvalue()
    finally:
        plt.close(fig)


# ---- writing ---------------------------------------------------------------------------


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write under a temporary name in the same directory, then rename: never a half file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())  # the rename must not land before the bytes do
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def analyze_store(data_dir: Path, out: Path, progress=None) -> dict:
    """Read every participant in data_dir, write the paper's tables, plots and report to out."""

    def say(msg: str) -> None:
        if progress is not None:
            print(msg, file=progress, flush=True)

    data_dir, out = Path(data_dir), Path(out)
    skipped: list[str] = []
    people, trials, answers = collect(data_dir, say, skipped)
    excluded = {p["id"] for p in people if p["excluded"]}
    say("statistics")
    planned = {sc for p in people for sc in p["scenarios"]}
    present = objective_scenarios(planned)
    paper = [sc for sc in DELAYED if sc in present]  # the paper's protocol without one gets a sentence, not a plot
    absent = [f"{TITLE[sc]} is not in the protocol, so it is left out." for sc in DELAYED if sc not in planned]
    absent = absent if paper else []
    obj, left_out = objective(trials, present)
    subj = subjective(answers, {p["id"] for p in people} - excluded)
    ws = within.analyze(trials, answers, {p["id"] for p in people} - excluded, present)
    warnings = _warnings(people, skipped, obj, left_out, subj)
    plots = _plots(trials, answers[~answers["participant"].isin(excluded)], present)
    out.mkdir(parents=True, exist_ok=True)
    figs = {}
    for n, (name, values, title, ylabel) in enumerate(plots, 1):
        say(f"plots {n}/{len(plots)}")
        figs[name] = box_plot(values, title, ylabel)
        write_atomic(out / name, figs[name])
    factors = by_factor(trials, study_factors([p["protocol"] for p in people]), objective)
    more = factor_tables(factors) | crossing_tables(data_dir, people) | pedestrian_tables(data_dir, people)
    tables = _write_tables(out, obj, subj, ws, present, say, more)
    summary = json_safe(
        {
            "data_dir": str(data_dir),
            "study": people[0]["study"],
            "participants": len(people),
            "skipped": skipped,
            "excluded": len(excluded),
            "exclusions": [{"id": p["id"], "reason": p["reason"]} for p in people if p["excluded"]],
            "participant_details": people,
            "objective": {"unit": "trial", "scenarios": obj, "left_out": left_out},
            "subjective": subj,
            "within_subject": ws,
            "absent": absent,
            "reading": reading(obj, subj),
            "warnings": warnings,
            "generated": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
    )
    write_atomic(out / "summary.json", json.dumps(summary, indent=2, ensure_ascii=False) + "\n")
    say("writing report.html")
    sections = _sections(tables, figs, present)
    write_atomic(out / "report.html", page({**summary, "people": people, "sections": sections}))
    return summary


def _warnings(people: list[dict], skipped: list[str], obj: dict, left_out: dict, subj: dict) -> list[str]:
    """What the reader of the report should know: skipped stores, mixed protocols, left-out trials."""
    warnings = [f"skipped {s}" for s in skipped]
    warnings += [f"{p['id']}: no complete trials" for p in people if p["complete_trials"] == 0]
    if len({p["sha256"] for p in people}) > 1:
        warnings.append("participants ran different versions of the protocol file (different sha256)")
    for sc, counts in left_out.items():
        warnings += [f"{TITLE[sc]}: {n} trial(s) with {k[3:]} undefined left out" for k, n in counts.items() if n]
    for sc, ms in obj.items():
        warnings += [f"{TITLE[sc]} {m}: {w}" for m, r in ms.items() for w in r["warnings"]]
    warnings += [f"Q2: {w}" for w in subj["q2"]["warnings"]]
    warnings += [
        f"{q} {item}: {w}"
        for q, items in subj["intermediate"].items()
        for item, r in items.items()
        for w in r["warnings"]
    ]
    if subj["q1"]["n"] < subj["participants"]:
        warnings.append(f"Q1: {subj['participants'] - subj['q1']['n']} included participant(s) did not answer")
    return warnings


def _plots(trials: pd.DataFrame, included: pd.DataFrame, present: list[str]) -> list[tuple[str, dict, str, str]]:
    """(file, values per algorithm, title, y label) of each figure: the values that entered
    compare() before outlier removal (the plot shows the fliers)."""
    plots = [
        (f"box_{sc}_{m}.png", objective_values(trials, sc, m), f"{TITLE[sc]}: {m}", f"{m} [{UNIT[m]}]")
        for sc in present
        for m in METRICS
    ]
    q2 = scale_groups(included, FINAL, FINAL_BLOCK, Q2)
    return [*plots, ("box_q2.png", q2, "Q2: imaginable in real traffic?", "score (0–15)")]


def _write_tables(out: Path, obj: dict, subj: dict, ws: dict, present: list[str], say, more: dict) -> dict:
    """The paper's tables as CSV and Markdown (and the scenario tables as LaTeX) in ``out``; ``more``, by factor."""
    tables = {f"table_{sc}": scenario_table(obj[sc]) for sc in present} | more
    tables |= {
        "kruskal": kruskal_table(obj),
        "mannwhitney": mannwhitney_table(obj),
        "q1": q1_table(subj),
        "q2": score_table(subj["q2"]),
        "intermediate": intermediate_table(subj["intermediate"]),
        "within": within.table(ws),
        "within_means": within.means_table(ws),
    }
    say("writing tables")
    for name, df in tables.items():
        write_atomic(out / f"{name}.csv", df.to_csv(index=False))
        write_atomic(out / f"{name}.md", markdown(df) + within.legend(name))
    for sc in present:
        write_atomic(out / f"table_{sc}.tex", latex(tables[f"table_{sc}"], sc))
    return tables


def _sections(tables: dict, figs: dict, present: list[str]) -> list[tuple]:
    """The report page's sections: heading, table, figures, then any notes (a sentence, or a
    mapping of column → meaning)."""
    sections: list[tuple] = [
        (
            f"{TITLE[sc]}: mean and SD of the objective metrics",
            tables[f"table_{sc}"],
            [(n, figs[n]) for n in figs if n.startswith(f"box_{sc}_")],
        )
        for sc in present
    ]
    sections += [
        ("Kruskal–Wallis per scenario and metric", tables["kruskal"], []),
        ("Mann–Whitney p-values, IAMPDM vs RBDM", tables["mannwhitney"], []),
        ("Q1: preferences of the test subjects", tables["q1"], []),
        ("Q2: mean values and standard deviations", tables["q2"], [("box_q2.png", figs["box_q2.png"])]),
        ("Intermediate questionnaire", tables["intermediate"], []),
        ("Within-subject analysis: means over participants", tables["within_means"], [], within.MEANS_NOTE),
        ("Within-subject analysis: tests", tables["within"], [], within.TESTS_NOTE, within.COLUMNS),
    ]
    by_factor = [n.removeprefix("factor_") for n in tables if n.startswith("factor_") and not n.endswith("_kruskal")]
    sections += [(f"By {f}: the algorithms at each level", tables[f"factor_{f}"], []) for f in by_factor]
    titles = {"crossings": "Gap acceptance: crossings among other road users", "pedestrians": PEDESTRIANS}
    sections += [(title, tables[name], []) for name, title in titles.items() if name in tables]
    return sections + [(f"By {f}: Kruskal–Wallis at each level", tables[f"factor_{f}_kruskal"], []) for f in by_factor]
