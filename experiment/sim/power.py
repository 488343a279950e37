"""Power by simulation: how likely a study of N participants detects each effect of the paper.

R virtual studies are drawn; in study r, participant i is exactly the one ``simulate-study
--seed S+r`` creates at index i (same plan, same traits, same trials), with only the
objective scenarios run. The cohorts are nested — the study of 12 is the first 12 of the
study of 30, as a study that stopped early — so every cohort size sees the same people.
On each study and cohort the paper's procedure runs as ``analyze`` runs it (trials as the
unit, IQR outliers removed, Kruskal–Wallis rejecting at H ≥ 9.21, Mann–Whitney IAMPDM vs
RBDM at α = 0.01), and so does the within-subject analysis (participant means, Friedman and
Wilcoxon, Holm over its family at α = 0.05). The detection probability of an effect is the
share of studies in which its test rejects; its Monte-Carlo standard error is √(p(1−p)/R).
Everything is seeded: the same command prints the same table.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import IO

import numpy as np
import pandas as pd

from ..analysis import within
from ..analysis.analysis import ALPHA, METRICS, compare
from ..core.cohort import UNIFORM, Cohort
from .engine import Progress, executor, run_jobs

DELAYED = ("delayed_crossing", "delayed_remaining")  # the objective scenarios (SPEC §8)
TESTS = ("Kruskal–Wallis", "Mann–Whitney IAMPDM vs RBDM", "Friedman (Holm)", "Wilcoxon IAMPDM vs RBDM (Holm)")


def participant_trials(
    protocol,
    seed: int,
    index: int,
    cohort: Cohort = UNIFORM,
    scenarios: tuple[str, ...] | None = DELAYED,
    readings: bool = False,
) -> list[dict]:
    """The trials of ``scenarios`` (None: every one) of virtual participant ``index`` of ``cohort``
    in the study seeded ``seed``, as their session runs them: each one's metrics, and its color,
    block and status (what the participant answers questionnaires from); with ``readings``, its
    DST_avg in each of core.metrics.DST_READINGS too (as ``DST_avg:<reading>``) and whether the
    pedestrian crossed first."""
    from ..core.metrics import TICK_COLUMNS, dst_readings, pedestrian_first
    from ..study.plan import make_plan
    from ..study.trials import simulate_trial

    plan, key = make_plan(protocol, index, seed)
    rows = []
    for pt in plan:
        if scenarios is not None and pt.scenario not in scenarios:
            continue
        t = {"trial_id": f"v{index}-{pt.index}", "idx": pt.index, "attempt": 1, "scenario": pt.scenario}
        records, result = simulate_trial(protocol, key, {**t, "color": pt.color}, seed, index, cohort)
        rows.append(
            {"participant": index, "scenario": pt.scenario, "algorithm": key[pt.color], "color": pt.color}
            | {"block": pt.block, "status": result.status, **result.metrics}
        )
        if readings:
            c = [[getattr(r, f) for r in records] for f in TICK_COLUMNS]
            street = protocol.street(pt.scenario)[0]
            read = dst_readings(c[0], c[1], c[2], c[3], c[4], street)
            rows[-1] |= {f"DST_avg:{k}": value for k, value in read.items()}
            rows[-1]["pedestrian_first"] = pedestrian_first(c[1], c[3], street)
    return rows


def detections(trials: pd.DataFrame, scenarios) -> dict[tuple[str, str, str], bool]:
    """Which tests of one virtual study reject, per (scenario, metric, test)."""
    from ..analysis.report import objective_values

    out = {}
    for sc in scenarios:
        for m in METRICS:
            r = compare(objective_values(trials, sc, m))
            out[sc, m, TESTS[0]] = bool(r["kruskal"]["reject"])
            p = r["mannwhitney"]["p"]
            out[sc, m, TESTS[1]] = p is not None and math.isfinite(p) and p < ALPHA
    ws = within.analyze(trials.astype({"participant": str}), None, set(), scenarios, n_boot=0)
    for name, r in ws["comparisons"].items():
        sc, m = name.split(" / ")
        out[sc, m, TESTS[2]] = bool(r["friedman"]["reject"])
        pair = next(w for w in r["pairs"] if (w["a"], w["b"]) == ("iampdm", "rbdm"))
        out[sc, m, TESTS[3]] = bool(pair["reject"])
    return out


def effect_sizes(trials: pd.DataFrame, scenarios) -> dict[tuple[str, str], dict]:
    """The simulated effect IAMPDM − RBDM over every simulated participant: mean paired
    difference of participant means and Cohen's d_z (mean / SD of the differences)."""
    out = {}
    for sc in scenarios:
        for m in METRICS:
            wide = within.participant_means(trials.astype({"participant": str}), sc, m).dropna()
            d = wide["iampdm"] - wide["rbdm"]
            sd = float(d.std(ddof=1)) if len(d) > 1 else math.nan
            out[sc, m] = {"mean_diff": float(d.mean()), "dz": float(d.mean() / sd) if sd > 0 else math.nan}
    return out


def power(
    protocol_path: Path,
    cohorts: list[int],
    runs: int = 100,
    seed: int | None = None,
    workers: int = 2,
    engine: str = "local",
    scheduler: str | None = None,
    progress: IO[str] | None = None,
    cohort: Cohort = UNIFORM,
) -> dict:
    """Detection probability of each effect at each cohort size, from ``runs`` virtual studies
    of participants drawn from ``cohort``."""
    from ..core.params import ConfigError
    from ..study.protocol import load_protocol

    if runs < 1 or not cohorts or min(cohorts) < 2:
        raise ConfigError("power: --runs must be at least 1 and every cohort at least 2 participants")
    protocol = load_protocol(Path(protocol_path))
    scenarios = [s for s in DELAYED if s in protocol.scenarios]
    if not scenarios:
        raise ConfigError(f"{protocol_path}: the protocol has none of the objective scenarios {', '.join(DELAYED)}")
    seed = protocol.seed if seed is None else seed
    largest = max(cohorts)
    jobs = [(protocol, seed + r, i, cohort) for r in range(runs) for i in range(largest)]
    bar = Progress(len(jobs), "power", progress, "virtual participants")
    done = [0]

    def on_done(i, res):
        done[0] += 1
        bar.update(done[0])

    t0 = time.perf_counter()
    with executor(workers, engine, scheduler) as pool:
        results = run_jobs(pool, participant_trials, jobs, on_done=on_done)
    bar.close()
    hits: dict[tuple, list[bool]] = {}
    all_rows = []
    for r in range(runs):
        study = [row for part in results[r * largest : (r + 1) * largest] for row in part]
        all_rows += [{**row, "participant": f"{r}:{row['participant']}"} for row in study]
        frame = pd.DataFrame(study)
        for n in sorted(cohorts):
            for key, hit in detections(frame[frame["participant"] < n], scenarios).items():
                hits.setdefault((*key, n), []).append(hit)
    table = {key: float(np.mean(v)) for key, v in hits.items()}
    return {
        "protocol": str(protocol.path),
        "study": protocol.study,
        "seed": seed,
        "cohort": cohort.name,
        "runs": runs,
        "cohorts": sorted(cohorts),
        "scenarios": scenarios,
        "power": table,
        "effects": effect_sizes(pd.DataFrame(all_rows), scenarios),
        "trials_per_participant": len(results[0]),
        "seconds": time.perf_counter() - t0,
    }


UNIT = {"T_end": "s", "TTC_avg": "s", "DST_avg": "m/s²"}


def format_power(r: dict) -> str:
    """The table of detection probabilities, one row per effect, one column per cohort size."""
    cohorts = r["cohorts"]
    se = max(math.sqrt(p * (1 - p) / r["runs"]) for p in r["power"].values())
    lines = [
        f"Power by simulation: {r['runs']} virtual studies of {r['study']} (seed {r['seed']}), "
        f"{r['trials_per_participant']} objective trials per participant; {r['seconds']:.0f} s",
        "probability that the test detects the effect, per cohort size (participants)",
        "",
        f"{'scenario / metric':28s} {'IAMPDM−RBDM':>14s} {'d_z':>6s}  {'test':32s}"
        + "".join(f"{n:>7d}" for n in cohorts),
    ]
    for sc in r["scenarios"]:
        for m in METRICS:
            e = r["effects"][sc, m]
            for i, test in enumerate(TESTS):
                lead = (
                    f"{sc + ' / ' + m:28s} {e['mean_diff']:>9.3g} {UNIT[m]:<5s}{e['dz']:>6.2f}" if i == 0 else " " * 50
                )
                lines.append(f"{lead}  {test:32s}" + "".join(f"{r['power'][sc, m, test, n]:>7.2f}" for n in cohorts))
    lines += [
        "",
        "Kruskal–Wallis: the paper's test of the three algorithms, trials as the unit, H ≥ 9.21 (α = 0.01);",
        "Mann–Whitney: the paper's IAMPDM vs RBDM, p < 0.01; Friedman / Wilcoxon: the within-subject tests on",
        "participant means, Holm-corrected over their family, p < 0.05. IAMPDM−RBDM and d_z: the simulated",
        f"effect over all {r['runs'] * max(cohorts)} virtual participants. Monte-Carlo standard error ≤ {se:.3f}.",
    ]
    return "\n".join(lines)
