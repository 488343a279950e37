"""``experiment calibrate-cohort`` (issue 24): a cohort of simulated participants fitted to a
study's published results — the mean and SD of each objective metric per scenario and
algorithm (protocols/targets/varga2026.yaml: the paper's Tables 3–4).

Each fitted trait spreads normally between people; CMA-ES (sim.search, as ``tune``) searches
every fitted trait's mean and SD. A candidate is scored on a virtual study of training
participants — the very participants ``power`` and ``simulate-study`` simulate — by the
squared distance of its means from the target's, in target SDs, plus the squared log-ratio
of its SDs to the target's, over every cell (metrics, scenarios and algorithms of the
target). Every generation is journalled beside the output, and a re-run continues it. The
best candidate is reported on held-out participants (another study seed) beside the
target and the uniform cohort, and written as a cohort file with its provenance.

With a target's ``final`` (Q1 counts, Q2 means and SDs), the fitted behaviour's training
participants then run their whole sessions once, and the rating's spread between people is
fitted to those answers (sim.answers); the held-out report shows them beside the target's.

The candidates' people are of the target's ages and sexes (its ``demographics``), which move
their walking speed and accepted gap by priors (:data:`PER_YEAR`, :data:`FEMALE`), not fitted.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np
import pandas as pd

from ..analysis.analysis import ALGORITHMS, describe
from ..core.cohort import UNIFORM, Cohort, Demographics, Spread
from ..core.metrics import DST_READINGS, METRICS
from ..core.params import ConfigError, Source
from ..wire.yamlfile import load_yaml
from .answers import Session, answer_cells, answer_loss, asks_final, final_answers, fit_answers
from .cohort import write_cohort
from .engine import Progress, executor, run_jobs
from .power import DELAYED, participant_trials
from .search import Space, optimizer
from .tuning import read_journal

# the fitted traits: the box of each one's mean, and its SD's upper bound (from 0)
FIT: dict[str, tuple[float, float, float]] = {
    "walk_speed": (0.8, 1.8, 0.4),
    "gap": (1.0, 10.0, 4.0),
    "reaction": (0.1, 3.0, 1.5),
    "delay": (0.5, 25.0, 10.0),
    "step_back": (0.1, 1.5, 0.6),
    "yield_speed": (0.5, 8.0, 3.0),
}
# What age and sex do to walking speed and the accepted gap: priors, not fitted (no target
# breaks its results down by age or sex). Walking speed: −0.005 m/s a year, the size of
# Knoblauch et al. (1996)'s younger against older pedestrians' crossing speeds (1.51 against
# 1.27 m/s some 45 years apart); women 0.05 m/s slower; older people accept 0.01 s more gap a year.
PER_YEAR = {"walk_speed": -0.005, "gap": 0.01}
FEMALE = {"walk_speed": -0.05, "gap": 0.0}
HELD_OUT_SEED = 1000  # held-out participants are of the study seeded seed + this: other plans, other people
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


def space() -> Space:
    """The search box: each fitted trait's mean, then its SD."""
    names = tuple(f"{t}.{p}" for t in FIT for p in ("mean", "sd"))
    lo = tuple(v for t in FIT for v in (FIT[t][0], 0.0))
    hi = tuple(v for t in FIT for v in (FIT[t][1], FIT[t][2]))
    return Space(names, lo, hi, (False,) * len(names))


def cohort_of(values: dict[str, float], name: str, people: Demographics | None = None) -> Cohort:
    """The cohort of a candidate: each fitted trait normal, the others as the uniform cohort
    spreads them; its people of the target's ages and sexes."""
    fitted = {t: Spread("normal", values[f"{t}.mean"], values[f"{t}.sd"]) for t in FIT}  # FIT's boxes: in bounds
    return Cohort(name, {**UNIFORM.traits, **fitted}, dict(UNIFORM.within), demographics=people)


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


@dataclass(frozen=True)
class Calibration:
    """The settings of one calibration (``experiment calibrate-cohort``'s options)."""

    protocol: Path
    target: Path
    out: Path
    participants: int = 12  # training participants per candidate
    held_out: int = 24  # participants of the final report
    budget: int = 40  # candidates evaluated, rounded up to whole generations
    seed: int = 0
    workers: int = 2
    popsize: int | None = None
    restart: bool = False


def _studies(pool, protocol, cohorts, seed: int, n: int, tick, every=False, readings=False) -> list[list[dict]]:
    """The objective trials (``every``: all trials) of ``n`` participants of each cohort (study
    seed ``seed``), all at once; with ``readings``, each DST reading's too."""
    jobs = [(protocol, seed, i, cohort, None if every else DELAYED, readings) for cohort in cohorts for i in range(n)]
    parts = run_jobs(pool, participant_trials, jobs, on_done=tick)
    return [[r for part in parts[k * n : (k + 1) * n] for r in part] for k in range(len(cohorts))]


def _sessions(rows: list[dict]) -> list[Session]:
    return [(i, [r for r in rows if r["participant"] == i]) for i in sorted({r["participant"] for r in rows})]


def calibrate(c: Calibration, progress: IO[str] | None = None) -> dict:
    """Fit a cohort to ``c.target``; write it to ``c.out``; report the fit on held-out participants."""
    from ..study.protocol import load_protocol

    if c.participants < 2 or c.held_out < 2 or c.budget < 1:
        raise ConfigError("--participants and --held-out must be at least 2, --budget at least 1")
    protocol, (name, target, final, people) = load_protocol(Path(c.protocol)), load_target(Path(c.target))
    final = final if asks_final(protocol) else {}  # no final Q1 or Q2 asked: the answers are not fitted
    missing = sorted({sc for sc, _, _ in target} - set(protocol.scenarios))
    if missing:
        raise ConfigError(f"{c.target}: scenario {missing[0]} is not in {c.protocol}; its scenarios can be fitted")
    sp = space()
    start = {f"{t}.{p}": v for t in FIT for p, v in zip(("mean", "sd"), UNIFORM.traits[t].moments())}
    opt = optimizer("cmaes", sp.encode(start), c.popsize, c.seed)
    pop, generations = opt.population_size, max(1, math.ceil(c.budget / opt.population_size))
    journal = Path(c.out).with_name(Path(c.out).name + ".calibration.jsonl")
    if c.restart:
        journal.unlink(missing_ok=True)
    setup = {"protocol": protocol.sha256, "target": str(c.target), "participants": c.participants}
    setup |= {"seed": c.seed, "population": pop, "space": list(sp.names)}  # not the budget: a larger one continues
    recorded = read_journal(journal, setup)
    answers = (c.participants if final else 0) + 2 * c.held_out
    bar = Progress(generations * pop * c.participants + answers, "calibrate-cohort", progress, "participants")
    history: list[tuple[float, dict[str, float]]] = []
    t0, done = time.perf_counter(), [len(recorded[:generations]) * pop * c.participants]
    note = [""]

    def tick(i: int, _: Any) -> None:
        done[0] += 1
        bar.update(done[0], note[0])

    with executor(c.workers) as pool:
        for g in range(generations):
            xs = [opt.ask() for _ in range(pop)]
            candidates = [sp.decode(x) for x in xs]
            if g < len(recorded):
                if not np.allclose(np.array(recorded[g]["x"]), np.array(xs), rtol=0, atol=1e-12):
                    raise ConfigError(f"{journal}: generation {g} does not replay (another cmaes version?)")
                scores = recorded[g]["loss"]
            else:
                best = f" · best loss {min(h[0] for h in history):.1f}" if history else ""
                note[0] = f"generation {g + 1}/{generations}{best}"
                cohorts = [cohort_of(v, "candidate", people) for v in candidates]
                studies = _studies(pool, protocol, cohorts, c.seed, c.participants, tick)
                scores = [loss(cells(rows, target), target) for rows in studies]
                with journal.open("a") as f:
                    f.write(json.dumps({"generation": g, "x": [x.tolist() for x in xs], "loss": scores}) + "\n")
            history += list(zip(scores, candidates))
            opt.tell(list(zip(xs, scores)))
        fitted = cohort_of(min(history, key=lambda h: h[0])[1], f"fitted to {name}", people)
        if final:  # the answers, on the training participants' whole sessions with the fitted behaviour
            note[0] = "answers: the training participants' sessions"
            (rows,) = _studies(pool, protocol, [fitted], c.seed, c.participants, tick, every=True)
            fitted, _ = fit_answers(protocol, _sessions(rows), fitted, c.seed, final, search_seed=c.seed)
        held = c.seed + HELD_OUT_SEED
        note[0] = "held-out participants"
        studies = _studies(pool, protocol, [UNIFORM, fitted], held, c.held_out, tick, bool(final), readings=True)
    bar.close()
    report = _report(c, protocol, target, final, studies, fitted, generations * pop)
    report["seconds"] = time.perf_counter() - t0
    return report


def _report(c: Calibration, protocol, target: dict, final: dict, studies, fitted: Cohort, evaluations: int) -> dict:
    """The fit on the held-out participants (``studies``: the uniform cohort's, the fitted
    one's) beside the target; the fitted cohort written with its provenance."""
    held = c.seed + HELD_OUT_SEED
    before, after = (cells(rows, target) for rows in studies)
    said = (
        [answer_cells(final_answers(protocol, _sessions(r), k, held)) for r, k in zip(studies, (UNIFORM, fitted))]
        if final
        else []
    )
    report: dict[str, Any] = {
        "target": {f"{sc}/{a}/{m}": v for (sc, a, m), v in target.items()},
        "uniform": {f"{sc}/{a}/{m}": before[sc, a, m] for sc, a, m in target},
        "fitted": {f"{sc}/{a}/{m}": after[sc, a, m] for sc, a, m in target},
        "loss": {"uniform": loss(before, target), "fitted": loss(after, target)},
        "final": {"target": final, "uniform": said[0], "fitted": said[1]} if final else None,
        "answer_loss": {"uniform": answer_loss(said[0], final), "fitted": answer_loss(said[1], final)}
        if final
        else None,
        "agreement": {
            k: agreement(fit, target, said[i] if final else None, final)
            for i, (k, fit) in enumerate((("uniform", before), ("fitted", after)))
        },
        "dst_readings": dst_readings_cells(studies[1], target),
        "evaluations": evaluations,
        "out": str(c.out),
    }
    provenance: dict[str, Any] = {
        "made_by": "experiment calibrate-cohort",
        "date": time.strftime("%Y-%m-%d"),
        "protocol": str(c.protocol),
        "target": str(c.target),
        "objective": "sum over the target's cells of ((mean - target)/target SD)^2 + ln(SD/target SD)^2",
        "answers": "Q2 as the cells; Q1: sum of ((share - target share)/its SE)^2; fitted on the training sessions"
        if final
        else "not fitted (the target or the protocol has no final Q1/Q2)",
        "training": {"seed": c.seed, "participants": c.participants},
        "held_out": {"seed": held, "participants": c.held_out, "loss": report["loss"]["fitted"]},
        "evaluations": evaluations,
    }
    write_cohort(Path(c.out), fitted, provenance)
    return report


def dst_readings_cells(rows: list[dict], target: dict) -> dict[str, dict[str, tuple[float, float, int]]]:
    """The DST_avg cells of the target (mean, SD, n after IQR outlier removal), each DST reading's
    (core.metrics.DST_READINGS): issue 24's sensitivity analysis, on the held-out participants."""
    out: dict[str, dict[str, tuple[float, float, int]]] = {}
    for reading in DST_READINGS:
        for sc, alg, m in target:
            if m != "DST_avg":
                continue
            values = [r[f"DST_avg:{reading}"] for r in rows if r["scenario"] == sc and r["algorithm"] == alg]
            g = describe(v for v in values if math.isfinite(v))
            out.setdefault(reading, {})[f"{sc}/{alg}"] = (g["mean"], g["std"], g["n"])
    return out


def format_calibration(r: dict) -> str:
    """The fit on held-out participants beside the target: one row per cell."""
    out = ["cell                              target            uniform           fitted"]
    for cell, (mu, sd) in r["target"].items():
        u, f = r["uniform"][cell], r["fitted"][cell]
        out.append(f"{cell:32s}  {mu:7.2f} ± {sd:<6.2f}  {u[0]:7.2f} ± {u[1]:<6.2f}  {f[0]:7.2f} ± {f[1]:<6.2f}")
    if r["final"]:
        t, u, f = (r["final"][k] for k in ("target", "uniform", "fitted"))
        for alg, (mu, sd) in t.get("q2", {}).items():
            (um, us, _), (fm, fs, _) = u["q2"][alg], f["q2"][alg]
            out.append(
                f"{'final/' + alg + '/Q2':32s}  {mu:7.2f} ± {sd:<6.2f}  {um:7.2f} ± {us:<6.2f}  {fm:7.2f} ± {fs:<6.2f}"
            )
        people = sum(t.get("q1", {}).values())
        for alg, k in t.get("q1", {}).items():
            shares = f"{k / people:7.2f}{'':11s}{u['q1'][alg]:7.2f}{'':11s}{f['q1'][alg]:7.2f}"
            out.append(f"{'final/' + alg + '/Q1 share':32s}  {shares}")
    out.append(f"loss on held-out participants: uniform {r['loss']['uniform']:.1f}, fitted {r['loss']['fitted']:.1f}")
    if r["answer_loss"]:
        a = r["answer_loss"]
        out.append(f"answers' loss on them: uniform {a['uniform']:.1f}, fitted {a['fitted']:.1f}")
    for k, a in r.get("agreement", {}).items():
        q2 = f"; Q2 means within 1.5 points: {a['q2_means']} of {a['q2']}" if "q2" in a else ""
        out.append(
            f"{k}: T_end and TTC_avg means within one target SD in {a['means']} of {a['cells']}, "
            f"SDs within a factor of 2 in {a['sds']} of {a['cells']}{q2}"
        )
    if r.get("dst_readings"):
        cellnames = list(next(iter(r["dst_readings"].values())))
        out.append(
            "DST_avg of the fitted cohort as each reading of the paper's DST gives it (core.metrics.DST_READINGS):"
        )
        out.append(f"{'cell':32s}  {'target':14s}  " + "  ".join(f"{k:>10s}" for k in r["dst_readings"]))
        for cell in cellnames:
            mu, sd = r["target"][f"{cell}/DST_avg"]
            values = "  ".join(f"{r['dst_readings'][k][cell][0]:10.2f}" for k in r["dst_readings"])
            out.append(f"{cell:32s}  {mu:5.2f} ± {sd:<5.2f}  {values}")
    out.append(f"{r['evaluations']} candidates in {r['seconds']:.0f} s; cohort written to {r['out']}")
    return "\n".join(out)
