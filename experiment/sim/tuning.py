"""The paper's tuning loop (eq. 11–12, Algorithm 2; SPEC §9): θ* = argmin J_glob in closed
loop with simulated pedestrians.

The experimenter sets k1..k4; ``tune`` minimises the mean J_glob of θ over the chosen
scenarios with a population-based optimiser — CMA-ES (``cmaes``) by default, particle
swarm as the paper's predecessor used as a baseline — in the unit cube of θ's search
box (log scale for weights and rates). Each generation draws new simulated pedestrians,
the same for every candidate of the generation (common random numbers, so candidates are
compared on equal terms). A trial in which vehicle and pedestrian share the collision
zone makes a candidate infeasible (a penalty far above any J_glob). At the end the
final CMA-ES mean, the best candidates seen and the starting θ are re-evaluated on fresh
"selection" pedestrians; the best feasible one is the result, and it is compared with
the starting θ on held-out pedestrians no decision was taken on.

Every generation is appended to a JSON-lines journal beside the output; a re-run replays
it into the optimiser (asking the same candidates, telling the recorded values) and goes
on from there, so an interrupted tuning loses at most one generation.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Mapping
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from ..core.algorithms import PARAMS, parameters
from ..core.params import ConfigError
from ..core.script import PAPER_SCENARIOS as SCENARIOS
from .engine import Progress, executor, run_jobs
from .jglob import TERMS, evaluate
from .search import OPTIMIZERS, SPACE, Space, optimizer, space

INFEASIBLE = 1e6  # added per trial with vehicle and pedestrian in the collision zone at once


def person_seed(seed: int, phase: int, *index: int) -> int:
    """The simulated pedestrian of a phase (1 training, 2 selection, 3 held-out) and index."""
    return int(np.random.SeedSequence([seed, phase, *index]).generate_state(1)[0])


def score(results: list[dict]) -> float:
    """A candidate's objective: mean J_glob over its trials, plus the penalty of conflicts."""
    return float(np.mean([r["J"] for r in results])) + INFEASIBLE * sum(r["conflict_ticks"] > 0 for r in results)


def summary(results: list[dict]) -> dict:
    """Mean J_glob, terms and metrics, per scenario and overall, with safety counts."""

    def block(rs: list[dict]) -> dict:
        out: dict[str, Any] = {k: float(np.mean([r[k] for r in rs])) for k in ("J", *TERMS)}
        for m in ("T_end", "TTC_avg", "DST_avg"):
            ok = [r[m] for r in rs if math.isfinite(r[m])]
            out[m] = float(np.mean(ok)) if ok else math.nan
        out.update(trials=len(rs), conflicts=sum(r["conflict_ticks"] > 0 for r in rs))
        out.update(unresolved=sum(r["unresolved"] for r in rs), fallbacks=sum(r["fallbacks"] for r in rs))
        return out

    scen = sorted({r["scenario"] for r in results}, key=SCENARIOS.index)
    return {"all": block(results), **{s: block([r for r in results if r["scenario"] == s]) for s in scen}}


def read_journal(path: Path, setup: dict) -> list[dict]:
    """The generations recorded for this very setup; a different setup is refused, naming the key."""
    if not path.is_file():
        path.write_text(json.dumps({"setup": setup}) + "\n")
        return []
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    have = lines[0].get("setup", {}) if lines else {}
    for key in sorted(set(have) | set(setup)):
        if have.get(key) != setup.get(key):
            raise ConfigError(
                f"{path}: the checkpoint was made with {key} = {have.get(key)!r}, not {setup.get(key)!r}; "
                "run with the same settings to continue it, or add --restart (or choose another --out) to start anew"
            )
    return [x for x in lines[1:] if "generation" in x]


def _write_params(out: Path, algorithm: str, theta: dict, bases: dict, header: list[str]) -> None:
    doc = {name: dict(values) for name, values in bases.items()}
    doc[algorithm] = {**bases[algorithm], **theta}
    text = "".join(f"# {h}\n" for h in header) + yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(text)
    tmp.replace(out)


@dataclass(frozen=True)
class Tuning:
    """The settings of one tuning (``experiment tune``'s options): θ of which algorithm, the
    experimenter's k1..k4, the output file, the scenarios, and how hard and where to search."""

    algorithm: str
    k: tuple[float, float, float, float]
    out: Path
    scenarios: tuple[str, ...] = SCENARIOS
    budget: int = 200  # candidates evaluated, rounded up to whole generations
    workers: int = 2
    seed: int = 0
    method: str = "cmaes"  # an optimiser of search.OPTIMIZERS
    people: int = 2  # simulated pedestrians per scenario and candidate (4 × as many in selection)
    held_out: int = 10  # simulated pedestrians per scenario of the final comparison
    base_file: Path | None = None  # the starting θ (its defaults without it)
    ranges: Mapping[str, str] | None = None  # parameter -> "LO:HI", narrowing θ's search box
    popsize: int | None = None  # the optimiser's own without it
    restart: bool = False  # forget the journal of an earlier run
    engine: str = "local"
    scheduler: str | None = None  # a Dask scheduler's address


class _Trials:
    """The trials a tuning evaluates, and the progress bar they advance as they finish."""

    def __init__(self, t: Tuning, base: dict, bar: Progress):
        self.t, self.base, self.bar, self.done = t, base, bar, bar.done

    def jobs(self, values: dict, phase: int, n: int, tag: int = 0) -> list[tuple]:
        """θ ``values`` over the scenarios with ``n`` pedestrians each of ``phase`` (person_seed)."""
        t = self.t
        return [
            (t.algorithm, {**self.base, **values}, sc, person_seed(t.seed, phase, tag, si, j), tuple(t.k))
            for si, sc in enumerate(t.scenarios)
            for j in range(n)
        ]

    def tick(self, note: str):
        def on_done(i, r):
            self.done += 1
            self.bar.update(self.done, note)

        return on_done


def tune(t: Tuning, progress: IO[str] | None = None) -> dict:
    """Minimise J_glob over θ of ``t.algorithm``; write the parameter file ``t.out``; report
    J_glob and the metrics of the start and the result on held-out pedestrians."""
    from ..study.protocol import load_parameter_file

    _check(t)
    bases = {
        name: dataclasses.asdict(
            load_parameter_file(t.base_file, name, required=False) if t.base_file else parameters(name)
        )
        for name in PARAMS
    }
    base = bases[t.algorithm]
    sp = space(t.algorithm, t.ranges)
    opt = optimizer(t.method, sp.encode(base), t.popsize, t.seed)
    pop = opt.population_size
    generations = max(1, math.ceil(t.budget / pop))
    out = Path(t.out)
    journal_path = out.with_name(out.name + ".tuning.jsonl")
    if t.restart:
        journal_path.unlink(missing_ok=True)
    recorded = read_journal(journal_path, _setup(t, sp, pop, base))
    per_gen = pop * len(t.scenarios) * t.people
    n_select = 2 * t.people * len(t.scenarios)
    total = generations * per_gen + 4 * n_select + 2 * t.held_out * len(t.scenarios)
    bar = Progress(total, f"tune {t.algorithm}", progress, "trials", done=min(len(recorded), generations) * per_gen)
    t0 = time.perf_counter()
    run = _Trials(t, base, bar)
    with executor(t.workers, t.engine, t.scheduler) as pool:
        history = _search(pool, run, opt, sp, generations, recorded, journal_path)
        chosen, theta, sel_scores = _select(pool, run, opt, sp, history)
        m = t.held_out * len(t.scenarios)
        test = run_jobs(
            pool,
            evaluate,
            run.jobs(base, 3, t.held_out) + run.jobs(theta, 3, t.held_out),
            on_done=run.tick("held-out test"),
        )
    bar.update(total)
    bar.close()
    before, after = summary(test[:m]), summary(test[m:])
    report = {
        "algorithm": t.algorithm,
        "k": list(t.k),
        "optimizer": t.method,
        "generations": generations,
        "evaluations": generations * pop,
        "population": pop,
        "seconds": time.perf_counter() - t0,
        "chosen": chosen,
        "selection": sel_scores,
        "start": {n: base[n] for n in sp.names},
        "theta": theta,
        "before": before,
        "after": after,
        "held_out": m,
        "journal": str(journal_path),
        "out": str(out),
    }
    if after["all"]["conflicts"]:
        raise RuntimeError(
            f"the tuned θ let vehicle and pedestrian share the collision zone in {after['all']['conflicts']} of {m} "
            f"held-out trials; {out} not written (journal kept: {journal_path})"
        )
    _write_params(out, t.algorithm, theta, bases, _header(t, report))
    return report


def _check(t: Tuning) -> None:
    """The settings an experimenter can get wrong, named by their options."""
    if t.algorithm not in SPACE:
        raise ConfigError(f"--algorithm {t.algorithm!r}: allowed: {', '.join(SPACE)}")
    if t.method not in OPTIMIZERS:
        raise ConfigError(f"--optimizer {t.method!r}: allowed: {', '.join(OPTIMIZERS)}")
    if t.budget < 1 or t.people < 1 or t.held_out < 1:
        raise ConfigError("--budget, --people and --held-out must be at least 1")
    bad = [s for s in t.scenarios if s not in SCENARIOS]
    if bad or not t.scenarios:
        raise ConfigError(f"--scenarios {','.join(t.scenarios)}: allowed: {', '.join(SCENARIOS)}")


def _setup(t: Tuning, sp: Space, pop: int, base: dict) -> dict:
    """What a journal is valid for: a re-run with another setup cannot continue it."""
    return {
        "algorithm": t.algorithm,
        "k": list(t.k),
        "scenarios": list(t.scenarios),
        "budget": t.budget,
        "seed": t.seed,
        "optimizer": t.method,
        "population": pop,
        "people": t.people,
        "space": {n: [lo, hi, "log" if lg else "lin"] for n, lo, hi, lg in zip(sp.names, sp.lo, sp.hi, sp.log)},
        "start": base,
    }


def _search(
    pool: Executor, run: _Trials, opt: Any, sp: Space, generations: int, recorded: list[dict], journal_path: Path
) -> list[tuple[float, list[float]]]:
    """The optimiser's generations, the recorded ones replayed from the journal and the rest
    evaluated (and journalled); every candidate seen with its score."""
    t, pop = run.t, opt.population_size
    history: list[tuple[float, list[float]]] = []
    for g in range(generations):
        xs = [opt.ask() for _ in range(pop)]
        if g < len(recorded):
            rec = recorded[g]
            if not np.allclose(np.array(rec["x"]), np.array(xs), rtol=0, atol=1e-12):
                raise ConfigError(f"{journal_path}: generation {g} does not replay (another cmaes version?)")
            scores = rec["J"]
        else:
            cands = [sp.decode(x) for x in xs]
            jobs = [job for c in cands for job in run.jobs(c, 1, t.people, g)]
            best = min((s for s, _ in history), default=math.nan)
            res = run_jobs(
                pool, evaluate, jobs, on_done=run.tick(f"generation {g + 1}/{generations} · best J {best:.4g}")
            )
            n = len(t.scenarios) * t.people
            scores = [score(res[i * n : (i + 1) * n]) for i in range(pop)]
            with journal_path.open("a") as f:
                f.write(
                    json.dumps({"generation": g, "x": [x.tolist() for x in xs], "theta": cands, "J": scores}) + "\n"
                )
        history += list(zip(scores, [x.tolist() for x in xs]))
        opt.tell(list(zip(xs, scores)))
    return history


def _select(pool: Executor, run: _Trials, opt: Any, sp: Space, history: list) -> tuple[str, dict, dict[str, float]]:
    """Selection: the start, the optimiser's mean and the two best seen, on fresh pedestrians;
    (the one chosen, its θ, every pick's score)."""
    ranked = [x for _, x in sorted(history)[:2]]
    picks = {"start": dict(run.base)}
    for name, x in (("mean", opt.mean), ("best", ranked[0]), ("second", ranked[-1])):
        theta = sp.decode(x)
        if theta not in picks.values():
            picks[name] = theta
    n_select = 2 * run.t.people * len(run.t.scenarios)
    jobs = [j for v in picks.values() for j in run.jobs(v, 2, 2 * run.t.people)]
    sel = run_jobs(pool, evaluate, jobs, on_done=run.tick("selection"))
    sel_scores = {name: score(sel[i * n_select : (i + 1) * n_select]) for i, name in enumerate(picks)}
    chosen = min(sel_scores, key=sel_scores.__getitem__)
    return chosen, {n: picks[chosen][n] for n in sp.names}, sel_scores


def _header(t: Tuning, r: dict) -> list[str]:
    """The comment lines atop the written parameter file: how it was made, and how it did."""
    stamp = time.strftime("%Y-%m-%d %H:%M")
    return [
        f"{t.algorithm} tuned by `experiment tune` ({t.method}, {r['evaluations']} evaluations, seed {t.seed})"
        f" on {stamp}",
        f"k = {', '.join(f'{v:g}' for v in t.k)}; scenarios: {', '.join(t.scenarios)}; result: {r['chosen']}",
        f"J_glob on {r['held_out']} held-out simulated pedestrians: {r['before']['all']['J']:.4g} before,"
        f" {r['after']['all']['J']:.4g} after",
        f"journal of the run: {Path(r['journal']).name}; the other algorithms keep their starting values",
    ]
