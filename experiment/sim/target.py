"""What a study published, as a target a virtual study is scored against (issue 24): the mean and
SD of each objective metric per scenario and algorithm (protocols/targets/varga2026.yaml: the
paper's Tables 3–4), its final questions, and its participants' ages and sexes; and how close a
virtual study comes: its cells as ``analyze`` computes them, the calibration's loss, and the
issue's counts (:func:`agreement`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import pandas as pd

from ..analysis.analysis import ALGORITHMS
from ..core.cohort import Demographics, Spread
from ..core.metrics import METRICS
from ..core.params import Source
from ..wire.yamlfile import load_yaml
from .power import DELAYED

# What age and sex do to walking speed and the accepted gap: priors, not fitted (no target
# breaks its results down by age or sex). Walking speed: −0.005 m/s a year, the size of
# Knoblauch et al. (1996)'s younger against older pedestrians' crossing speeds (1.51 against
# 1.27 m/s some 45 years apart); women 0.05 m/s slower; older people accept 0.01 s more gap a year.
PER_YEAR = {"walk_speed": -0.005, "gap": 0.01}
FEMALE = {"walk_speed": -0.05, "gap": 0.0}
BAD_CELL = 100.0  # a cell the candidate cannot fill (fewer than 2 values after outlier removal)
AGREEMENT_METRICS = ("T_end", "TTC_avg")  # the cells issue 24 counts (DST_avg: its own sensitivity analysis)


class Target(NamedTuple):
    """A target file: its name (``target``, else the file's stem); its ``objective``:
    (scenario, algorithm, metric) -> (mean, SD); its ``final``: q1 {algorithm: count}, q2
    {algorithm: (mean, SD)} (empty without one); its participants' demographics (or None)."""

    name: str
    objective: dict[tuple[str, str, str], tuple[float, float]]
    final: dict
    people: Demographics | None


def load_target(path: Path) -> Target:
    """A target file, checked: errors name its line and key."""
    data, lines = load_yaml(Path(path))
    src = Source(str(path), lines)
    if not isinstance(data, dict):
        src.fail("objective", "expected a mapping with target, participants, objective (and final)")
    src.unknown("", data, ("target", "participants", "demographics", "objective", "final"))
    objective = data.get("objective")
    if not isinstance(objective, dict) or not objective:
        src.fail("objective", "expected a mapping of scenarios to algorithms to metrics: [mean, sd]")
    src.unknown("objective", objective, DELAYED)
    out = {}
    for sc, algs in objective.items():
        src.unknown(f"objective.{sc}", algs if isinstance(algs, dict) else {}, ALGORITHMS)
        for alg, metrics in (algs or {}).items():
            src.unknown(f"objective.{sc}.{alg}", metrics if isinstance(metrics, dict) else {}, METRICS)
            for m, ms in (metrics or {}).items():
                ok = isinstance(ms, list) and len(ms) == 2 and all(isinstance(v, (int, float)) for v in ms)
                if not ok or not ms[1] > 0:
                    src.fail(f"objective.{sc}.{alg}.{m}", f"{ms!r} is not allowed; expected [mean, sd] with sd > 0")
                out[sc, alg, m] = (float(ms[0]), float(ms[1]))
    people = _people(data["demographics"], src) if data.get("demographics") is not None else None
    return Target(str(data.get("target") or Path(path).stem), out, _final(data.get("final") or {}, src), people)


def _people(d: object, src: Source) -> Demographics:
    """The target's participants by age ([mean, sd], years) and sex (counts), as a cohort's
    demographics with the priors' effects."""
    if not isinstance(d, dict):
        src.fail("demographics", "expected {age: [mean, sd], female: count, male: count}")
    src.unknown("demographics", d, ("age", "female", "male"))
    age = d.get("age")
    if not (isinstance(age, list) and len(age) == 2 and all(isinstance(v, (int, float)) for v in age) and age[1] >= 0):
        src.fail("demographics.age", f"{age!r} is not allowed; expected [mean, sd] in years")
    counts = [d.get(k, 0) for k in ("female", "male")]
    if not all(isinstance(k, int) and k >= 0 for k in counts) or sum(counts) < 1:
        src.fail("demographics", f"female {counts[0]!r}, male {counts[1]!r}: expected counts of participants")
    return Demographics(Spread("normal", float(age[0]), float(age[1])), counts[0] / sum(counts), PER_YEAR, FEMALE)


def _final(final: object, src: Source) -> dict:
    """A target's final questions: q1's count of participants preferring each algorithm, q2's [mean, sd]."""
    if not isinstance(final, dict):
        src.fail("final", "expected a mapping with q1 {algorithm: count} and q2 {algorithm: [mean, sd]}")
    src.unknown("final", final, ("q1", "q2"))
    out: dict = {}
    for alg, k in (final.get("q1") or {}).items():
        src.unknown("final.q1", {alg: k}, ALGORITHMS)
        if not isinstance(k, int) or isinstance(k, bool) or k < 0:
            src.fail(f"final.q1.{alg}", f"{k!r} is not allowed; expected a count of participants")
        out.setdefault("q1", {})[alg] = k
    for alg, ms in (final.get("q2") or {}).items():
        src.unknown("final.q2", {alg: ms}, ALGORITHMS)
        if not (isinstance(ms, list) and len(ms) == 2 and all(isinstance(v, (int, float)) for v in ms) and ms[1] > 0):
            src.fail(f"final.q2.{alg}", f"{ms!r} is not allowed; expected [mean, sd] with sd > 0")
        out.setdefault("q2", {})[alg] = (float(ms[0]), float(ms[1]))
    if "q1" in out and sum(out["q1"].values()) < 1:
        src.fail("final.q1", "expected at least one participant's preference")
    return out


def cells(rows: list[dict], keys) -> dict[tuple[str, str, str], tuple[float, float, int]]:
    """(mean, SD, n) of each target cell after IQR outlier removal, as ``analyze`` computes Tables 3–4."""
    from ..analysis.analysis import compare
    from ..analysis.report import objective_values

    trials = pd.DataFrame(rows)
    out = {}
    for sc, m in sorted({(sc, m) for sc, _, m in keys}):
        groups = compare(objective_values(trials, sc, m))["groups"]
        for alg in ALGORITHMS:
            g = groups[alg]
            out[sc, alg, m] = (g["mean"], g["std"], g["n"])
    return out


def loss(fit: dict, target: dict) -> float:
    """Σ over the target's cells of ((mean − target mean)/target SD)² + ln(SD/target SD)²."""
    total = 0.0
    for key, (mu, sd) in target.items():
        m, s, n = fit[key]
        if n < 2 or not (math.isfinite(m) and math.isfinite(s)) or s <= 0:
            total += BAD_CELL
            continue
        total += ((m - mu) / sd) ** 2 + math.log(s / sd) ** 2
    return total


def agreement(fit: dict, target: dict, final_fit: dict | None = None, final: dict | None = None) -> dict[str, int]:
    """Issue 24's counts over the T_end and TTC_avg cells: the virtual mean within one target SD,
    the virtual SD within a factor of 2 of the target's; and the Q2 means within 1.5 points."""
    keys = [k for k in target if k[2] in AGREEMENT_METRICS]
    out = {
        "cells": len(keys),
        "means": sum(abs(fit[k][0] - target[k][0]) <= target[k][1] for k in keys),
        "sds": sum(0.5 <= fit[k][1] / target[k][1] <= 2.0 for k in keys if fit[k][1] > 0),
    }
    if final_fit and final and "q2" in final:
        q2 = final["q2"]
        out |= {"q2": len(q2), "q2_means": sum(abs(final_fit["q2"][a][0] - q2[a][0]) <= 1.5 for a in q2)}
    return out
