"""The simulated participants' final answers, fitted (issue 24): Q1 (the preferred color) and
Q2 (each color's 0–15 rating) as a cohort's people answer them (core.answers.questionnaire_answer,
their rating drawn by core.answers.draw_rater, as in a virtual session), scored against a
target's published ones, and the rating's spread between people (core.cohort.RATING) fitted by
CMA-ES. The answers do not change what happens in a trial, so the fit re-answers trials
simulated once: no trial is run again.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

from ..analysis.analysis import ALGORITHMS, describe
from ..core.answers import draw_rater, questionnaire_answer
from ..core.cohort import Cohort, Spread
from .search import Space, optimizer
from .target import BAD_CELL, loss

Q1, Q2 = "q1", "q2"
# the fitted rating terms: the box of each one's mean, and its SD's upper bound (from 0; None: no spread)
FIT: dict[str, tuple[float, float, float | None]] = {
    "leniency": (-10.0, 10.0, 6.0),
    "time_cost": (0.0, 2.0, 1.0),
    "caution": (-5.0, 10.0, 8.0),
    "rating_noise": (0.0, 5.0, None),
    "choice_noise": (0.0, 5.0, None),
}
Session = tuple[int, list[dict]]  # a virtual participant's index and every trial of their session


def asks_final(protocol) -> bool:
    """Whether the protocol's final questionnaire asks Q1 or Q2."""
    final = protocol.questionnaires.get(protocol.final_questionnaire) if protocol.final_questionnaire else None
    return final is not None and any(it.id in (Q1, Q2) for it in final.items)


def final_answers(protocol, sessions: list[Session], cohort: Cohort, seed: int) -> list[dict]:
    """Each participant's Q1 and Q2 answers, as a virtual session of study seed ``seed`` stores
    them: {participant, item, algorithm, value}; a session's trials carry color, algorithm,
    block, status, T_end and TTC_avg."""
    final = protocol.questionnaires[protocol.final_questionnaire]
    items = [it for it in final.items if it.id in (Q1, Q2)]
    out = []
    for index, trials in sessions:
        rater = draw_rater([seed, index], cohort)
        key = {t["color"]: t["algorithm"] for t in trials}
        for item in items:
            for color, _ in item.texts(protocol.colors):
                value = questionnaire_answer(item, color, 0, trials, seed + index, rater)
                alg = key.get(str(value)) if item.id == Q1 else key.get(color)
                out.append({"participant": index, "item": item.id, "algorithm": alg, "value": value})
    return out


def answer_cells(answers: list[dict]) -> dict:
    """Q1's share per algorithm and Q2's (mean, SD, n) per algorithm after IQR outlier removal
    (as ``analyze`` computes Table 6)."""
    q1 = Counter(a["algorithm"] for a in answers if a["item"] == Q1)
    n = sum(q1.values())
    groups = {
        alg: describe(a["value"] for a in answers if a["item"] == Q2 and a["algorithm"] == alg) for alg in ALGORITHMS
    }
    return {
        Q1: {alg: q1.get(alg, 0) / n if n else math.nan for alg in ALGORITHMS},
        Q2: {alg: (groups[alg]["mean"], groups[alg]["std"], groups[alg]["n"]) for alg in ALGORITHMS},
    }


def answer_loss(cells: dict, final: dict) -> float:
    """Q2 as the objective cells are scored (sim.target.loss), plus Q1's shares off the
    target's in the target's own sampling SE: Σ ((p − P) / √(P(1 − P)/N))²."""
    total = loss(cells[Q2], final.get(Q2, {}))
    counts = final.get(Q1, {})
    people = sum(counts.values())
    for alg, k in counts.items():
        share = min(max(k / people, 0.5 / people), 1 - 0.5 / people)  # a count of 0 still has an SE
        p = cells[Q1][alg]
        total += ((p - share) / math.sqrt(share * (1 - share) / people)) ** 2 if math.isfinite(p) else BAD_CELL
    return total


def space() -> Space:
    names = tuple(f"{t}.{p}" for t, (_, _, sd) in FIT.items() for p in (("mean", "sd") if sd else ("mean",)))
    lo = tuple(v for t, (a, _, sd) in FIT.items() for v in ((a, 0.0) if sd else (a,)))
    hi = tuple(v for t, (_, b, sd) in FIT.items() for v in ((b, sd) if sd else (b,)))
    return Space(names, lo, hi, (False,) * len(names))


def with_answers(cohort: Cohort, values: dict[str, float]) -> Cohort:
    """``cohort`` whose people answer as ``values`` (a point of :func:`space`) spreads them."""
    spread = {t: Spread("normal", values[f"{t}.mean"], values.get(f"{t}.sd", 0.0)) for t in FIT}
    return replace(cohort, answers={**cohort.answers, **spread})


def fit_answers(
    protocol, sessions: list[Session], cohort: Cohort, seed: int, final: dict, budget: int = 600, search_seed: int = 0
) -> tuple[Cohort, float]:
    """``cohort`` with the rating spread that best matches ``final`` on these sessions' trials,
    and its loss: CMA-ES over :func:`space`, from the cohort's own rating."""
    sp = space()
    start = {f"{t}.{p}": v for t in FIT for p, v in zip(("mean", "sd"), cohort.answers[t].moments())}
    opt = optimizer("cmaes", sp.encode({k: start[k] for k in sp.names}), None, search_seed)
    best: tuple[float, Cohort] = (math.inf, cohort)
    for _ in range(max(1, budget // opt.population_size)):
        xs = [opt.ask() for _ in range(opt.population_size)]
        scored = []
        for x in xs:
            c = with_answers(cohort, sp.decode(x))
            score = answer_loss(answer_cells(final_answers(protocol, sessions, c, seed)), final)
            scored.append((x, score))
            best = min(best, (score, c), key=lambda b: b[0])
        opt.tell(scored)
    return best[1], best[0]
