"""The headless demo: every algorithm in every scenario with simulated pedestrians, in
closed loop, summarised as the paper's Tables 3/4 are (mean and SD per algorithm)."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from typing import IO

import numpy as np

from ..core.algorithms import NAMES, make
from ..core.cohort import UNIFORM, Cohort
from ..core.companions import COMPANION_SEED, make_companion, metrics_of_group
from ..core.loop import Trial
from ..core.metrics import METRICS as METRICS  # where the other parts have found it
from ..core.metrics import metrics_of_ticks, pedestrian_first
from ..core.people import closed_loop_ticks, make_person
from ..core.scene import Geometry, pedestrian_in_collision_zone, vehicle_in_collision_zone
from ..core.script import PAPER_SCENARIOS as SCENARIOS
from ..core.script import CompanionScript, Script

# a protocol's scenario: its street, person's script, cruise, and its companions' scripts (a group's)
Situation = tuple[Geometry, Script | None, float, tuple[CompanionScript, ...]]

# the paper's own forms, run beside the defaults: its safety cost (6c) and its RBDM prose read literally
PAPER_FORMS = {"iampdm": {"safety_cost": "paper"}, "rbdm": {"rules": "paper"}}


def label(algorithm: str, form: str) -> str:
    """How the table names an algorithm and its form ("" for its defaults)."""
    return f"{algorithm}/{form}" if form else algorithm


def simulate_one(
    algorithm: str,
    scenario: str,
    seed: int,
    params: dict | None = None,
    form: str = "",
    at: Situation | None = None,
    cohort: Cohort = UNIFORM,
) -> dict:
    """One closed-loop trial and what the demo reports of it (``params``: the algorithm's values,
    ``form``: "paper" for a row of the paper's own form; ``at``: a protocol's scenario, else the
    paper's; the person one of ``cohort``)."""
    g, script, specs = (Geometry(), None, ()) if at is None else (at[0], at[1], at[3])
    params = params if at is None else {**(params or {}), "v_ref_veh": at[2]}
    person = make_person(scenario, seed, g, script=script, cohort=cohort)
    companions = tuple(make_companion(c, seed + COMPANION_SEED * n, person, cohort) for n, c in enumerate(specs, 1))
    trial = Trial(make(algorithm, params, pedestrians=1 + len(specs)), g, companions=tuple(c.side for c in specs))
    ticks = list(closed_loop_ticks(trial, person, companions=companions))
    recs = [t.record for t in ticks]
    x, v, y = (np.array(c) for c in zip(*((r.x_veh, r.v_veh, r.y_ped) for r in recs)))
    ys = [[r.y_ped, *(c.estimate.y for c in t.world.others if c.estimate is not None)] for r, t in zip(recs, ticks)]
    both = sum(
        vehicle_in_collision_zone(a, g) and any(pedestrian_in_collision_zone(b, g) for b in w) for a, w in zip(x, ys)
    )
    metrics = {k: metrics_of_group(ticks, g)[k] for k in METRICS} if specs else metrics_of_ticks(recs, g)
    return {
        "algorithm": algorithm,
        "form": form,
        "scenario": scenario,
        "seed": seed,
        **metrics,
        "pedestrian_first": pedestrian_first(x, y, g),
        "stopped": bool(np.any(v < 0.05)),
        "conflict_ticks": int(both),
        "fallbacks": sum(r.decided and r.fallback for r in recs),
        "end": recs[-1].status,
    }


def _run(job: tuple[str, str, int, dict | None, str, Situation | None, Cohort]) -> dict:
    return simulate_one(*job)


def run_demo(
    runs: int = 30,
    algorithms=None,
    scenarios=None,
    seed: int = 0,
    workers: int | None = None,
    progress: IO[str] | None = None,
    params: dict[str, dict] | None = None,
    paper_forms: bool = True,
    situations: dict[str, Situation] | None = None,
    cohort: Cohort = UNIFORM,
) -> list[dict]:
    """All trials of the demo; runs in ``workers`` processes (each builds its own solver).

    ``params`` maps an algorithm to its parameter values (the defaults for the others);
    ``paper_forms`` adds a row for each of the paper's own forms (PAPER_FORMS); ``situations``,
    a protocol's scenarios by name (their trials instead of the paper's four); the people are
    drawn from ``cohort``."""
    situations = situations or {}
    params = params or {}
    variants = [(a, "", params.get(a)) for a in (algorithms or NAMES)]
    if paper_forms:
        variants += [
            (a, "paper", {**(params.get(a) or {}), **PAPER_FORMS[a]}) for a, _, _ in variants if a in PAPER_FORMS
        ]
    names = scenarios or list(situations) or SCENARIOS
    jobs = [
        (a, s, seed + k, p, form, situations.get(s), cohort)
        for a, form, p in variants
        for s in names
        for k in range(runs)
    ]
    workers = workers or min(2, os.cpu_count() or 1)
    rows = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for i, row in enumerate(pool.map(_run, jobs, chunksize=4), 1):
            rows.append(row)
            if progress is not None and (i % 20 == 0 or i == len(jobs)):
                print(
                    f"\rsimulated {i}/{len(jobs)} trials", end="" if i < len(jobs) else "\n", file=progress, flush=True
                )
    return rows


def demo_table(rows: list[dict]) -> list[dict]:
    """Mean and sample SD of each metric per scenario × algorithm, with safety counts."""
    out = []
    for s in dict.fromkeys(r["scenario"] for r in rows):  # in the order run
        for a, form in [(a, f) for f in ("", "paper") for a in NAMES]:
            sel = [r for r in rows if r["scenario"] == s and r["algorithm"] == a and r.get("form", "") == form]
            if not sel:
                continue
            entry = {"scenario": s, "algorithm": a, "form": form, "n": len(sel)}
            for m in METRICS:
                vals = np.array([r[m] for r in sel], dtype=float)
                ok = vals[np.isfinite(vals)]
                entry[m] = {
                    "mean": float(ok.mean()) if ok.size else float("nan"),
                    "std": float(ok.std(ddof=1)) if ok.size > 1 else float("nan"),
                }
            entry["undefined"] = int(sum(not np.isfinite(r["T_end"]) for r in sel))
            entry["pedestrian_first"] = int(sum(r["pedestrian_first"] for r in sel))
            entry["stopped"] = int(sum(r["stopped"] for r in sel))
            entry["conflict_ticks"] = int(sum(r["conflict_ticks"] for r in sel))
            entry["fallbacks"] = int(sum(r["fallbacks"] for r in sel))
            out.append(entry)
    return out


def format_table(table: list[dict], runs: int) -> str:
    lines = [f"Closed loop, {runs} simulated pedestrians per algorithm × scenario (mean ± SD)", ""]
    head = (
        f"{'scenario':18s} {'algorithm':12s} {'T_end [s]':>14s} {'TTC_avg [s]':>15s} {'DST_avg [m/s²]':>15s}"
        f" {'ped first':>9s} {'stopped':>8s} {'conflicts':>9s}"
    )
    lines += [head, "-" * len(head)]
    for e in table:
        cells = [f"{e[m]['mean']:7.2f} ±{e[m]['std']:6.2f}" for m in METRICS]
        lines.append(
            f"{e['scenario']:18s} {label(e['algorithm'], e['form']):12s}"
            f" {cells[0]:>14s} {cells[1]:>15s} {cells[2]:>15s}"
            f" {e['pedestrian_first']:>9d} {e['stopped']:>8d} {e['conflict_ticks']:>9d}"
        )
    lines += [
        "",
        "ped first: trials where the pedestrian crossed before the vehicle; stopped: the vehicle came to rest;",
        "conflicts: ticks with vehicle and pedestrian in the collision zone at once (must be 0).",
    ]
    if any(e["form"] for e in table):
        lines += [
            "iampdm/paper: the paper's safety cost (6c), one reciprocal over the horizon (safety_cost: paper);",
            "rbdm/paper: the paper's RBDM prose read literally: stop in the safe zone, slow in the near zone",
            "(rules: paper).",
        ]
    return "\n".join(lines)
