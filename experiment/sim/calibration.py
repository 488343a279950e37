"""``experiment calibrate-cohort`` (issue 24): a cohort of simulated participants fitted to a
study's published results — the mean and SD of each objective metric per scenario and
algorithm (protocols/targets/varga2026.yaml: the paper's Tables 3–4).

Each fitted trait spreads normally between people; CMA-ES (sim.search, as ``tune``) searches
every fitted trait's mean and SD. A candidate is scored on a virtual study of training
participants — the very participants ``power`` and ``simulate-study`` simulate — by the
squared distance of its means from the target's, in target SDs, plus the squared log-ratio
of its SDs to the target's, over every cell of the fitted metrics (``metrics``, default all
the target's; sim.target). Every generation is journalled beside the output, and a re-run continues it. The
best candidate is reported on held-out participants (another study seed) beside the
target and the uniform cohort, and written as a cohort file with its provenance; beside it,
the paper's DST and RBDM read each other way (sim.readings).

With a target's ``final`` (Q1 counts, Q2 means and SDs), the fitted behaviour's training
participants then run their whole sessions once, and the rating's spread between people is
fitted to those answers (sim.answers); the held-out report shows them beside the target's.

The candidates' people are of the target's ages and sexes (its ``demographics``), which move
their walking speed and accepted gap by priors (sim.target's ``PER_YEAR``, ``FEMALE``), not fitted.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from ..core.cohort import UNIFORM, Cohort, Demographics, Spread
from ..core.metrics import METRICS
from ..core.params import ConfigError
from .answers import Session, answer_cells, answer_loss, asks_final, final_answers, fit_answers
from .cohort import write_cohort
from .engine import Progress, executor, run_jobs
from .power import DELAYED, participant_trials
from .readings import RBDM_READINGS, dst_readings_cells, format_readings, rbdm_readings, with_rbdm_rules
from .search import Space, optimizer
from .target import agreement, cells, load_target, loss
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
HELD_OUT_SEED = 1000  # held-out participants are of the study seeded seed + this: other plans, other people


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
    metrics: tuple[str, ...] | None = None  # the metrics fitted (None: all the target's); every one reported


def _studies(pool, protocol, cohorts, seed: int, n: int, tick, every=False, readings=False) -> list[list[dict]]:
    """The objective trials (``every``: all trials) of ``n`` participants of each cohort (study
    seed ``seed``), all at once; with ``readings``, each DST reading's and who crossed first too."""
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
    unknown = sorted(set(c.metrics or ()) - {m for _, _, m in target})
    if unknown:
        raise ConfigError(f"--metrics: {unknown[0]} is not in {c.target}; it has {sorted({m for *_, m in target})}")
    fit = {k: v for k, v in target.items() if k[2] in (c.metrics or METRICS)}  # the cells the loss counts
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
    setup |= {
        "seed": c.seed,
        "population": pop,
        "space": list(sp.names),
        "metrics": sorted({m for *_, m in fit}),
    }  # not the budget: a larger one continues
    recorded = read_journal(journal, setup)
    rules = protocol.algorithms["rbdm"].rules if any(k[1] == "rbdm" for k in target) else None
    others = [r for r in RBDM_READINGS if rules and r != rules]  # RBDM's other readings, run on the fitted cohort
    answers = (c.participants if final else 0) + (2 + len(others)) * c.held_out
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
                scores = [loss(cells(rows, fit), fit) for rows in studies]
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
        read = {rules: studies[1]} if rules else {}
        for r in others:
            note[0] = f"held-out participants, rbdm.rules: {r}"
            (read[r],) = _studies(
                pool, with_rbdm_rules(protocol, r), [fitted], held, c.held_out, tick, bool(final), True
            )
    bar.close()
    report = _report(c, protocol, target, fit, final, studies, fitted, generations * pop)
    report["rbdm_readings"] = rbdm_readings(read, target, fit) if read else {}
    report["seconds"] = time.perf_counter() - t0
    return report


def _report(c: Calibration, protocol, target, fit, final: dict, studies, fitted: Cohort, evaluations: int) -> dict:
    """The fit on the held-out participants (``studies``: the uniform cohort's, the fitted
    one's) beside the target (``fit``: its cells the loss counts); the fitted cohort written
    with its provenance."""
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
        "loss": {"uniform": loss(before, fit), "fitted": loss(after, fit)},
        "metrics": sorted({m for *_, m in fit}),
        "final": {"target": final, "uniform": said[0], "fitted": said[1]} if final else None,
        "answer_loss": {"uniform": answer_loss(said[0], final), "fitted": answer_loss(said[1], final)}
        if final
        else None,
        "agreement": {
            k: agreement(cells_of, target, said[i] if final else None, final)
            for i, (k, cells_of) in enumerate((("uniform", before), ("fitted", after)))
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
        "metrics": report["metrics"],
        "answers": "Q2 as the cells; Q1: sum of ((share - target share)/its SE)^2; fitted on the training sessions"
        if final
        else "not fitted (the target or the protocol has no final Q1/Q2)",
        "training": {"seed": c.seed, "participants": c.participants},
        "held_out": {"seed": held, "participants": c.held_out, "loss": report["loss"]["fitted"]},
        "evaluations": evaluations,
    }
    write_cohort(Path(c.out), fitted, provenance)
    return report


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
    lost = f"uniform {r['loss']['uniform']:.1f}, fitted {r['loss']['fitted']:.1f}"
    out.append(f"loss ({', '.join(r['metrics'])}) on held-out participants: {lost}")
    if r["answer_loss"]:
        a = r["answer_loss"]
        out.append(f"answers' loss on them: uniform {a['uniform']:.1f}, fitted {a['fitted']:.1f}")
    for k, a in r.get("agreement", {}).items():
        q2 = f"; Q2 means within 1.5 points: {a['q2_means']} of {a['q2']}" if "q2" in a else ""
        out.append(
            f"{k}: T_end and TTC_avg means within one target SD in {a['means']} of {a['cells']}, "
            f"SDs within a factor of 2 in {a['sds']} of {a['cells']}{q2}"
        )
    out += format_readings(r)
    out.append(f"{r['evaluations']} candidates in {r['seconds']:.0f} s; cohort written to {r['out']}")
    return "\n".join(out)
