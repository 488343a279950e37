"""How a simulated participant answers the questionnaires (SPEC §10): from the trials they
experienced, as their rating (core.cohort.RATING, drawn per person) weighs them; seeded, so
that a session's answers are reproducible."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .cohort import SAME_RATING, UNIFORM, Cohort, own_stream
from .scene import COLORS


class Question(Protocol):
    """What a simulated participant reads of a questionnaire item (a study protocol's ``Item``)."""

    @property
    def id(self) -> str: ...
    @property
    def type(self) -> str: ...
    @property
    def min(self) -> int: ...
    @property
    def max(self) -> int: ...
    @property
    def options(self) -> tuple[str, ...]: ...


@dataclass(frozen=True)
class Rater:
    """How one simulated participant answers (core.cohort.RATING)."""

    leniency: float
    time_cost: float
    caution: float
    rating_noise: float
    choice_noise: float


SAME_RATER = Rater(**SAME_RATING)  # as every simulated person answered before cohorts were data
RATER_STREAM = 24  # the rater's own random stream beside the participant's: their traits stay as they were


def draw_rater(seed: int | list[int], cohort: Cohort = UNIFORM) -> Rater:
    """How the simulated participant ``seed`` (as :func:`draw_participant`'s) of ``cohort`` answers."""
    return Rater(**cohort.draw_rating(np.random.default_rng(own_stream(seed, RATER_STREAM))))


def questionnaire_answer(
    item: Question,
    color: str,
    block: int,
    trials: Sequence[Mapping[str, Any]],
    seed: int,
    rater: Rater = SAME_RATER,
) -> int | str:
    """What a simulated participant answers, from the trials they experienced: colors
    whose trials ended sooner rate higher, and, for a cautious rater, colors that kept
    a larger TTC (SPEC §10; the rating: core.cohort.RATING); seeded, so reproducible."""
    rng = np.random.default_rng([seed, block, sum(map(ord, item.id)), sum(map(ord, color))])
    seen = [t for t in trials if t["status"] == "complete" and (block == 0 or t["block"] == block)]

    def score(c: str) -> float:
        te = [t["T_end"] for t in seen if t["color"] == c and t["T_end"] is not None]
        mean = float(np.mean(te)) if te else 15.0
        rating = 15.0 + rater.leniency - rater.time_cost * (mean - 8.0)
        ttc = [t["TTC_avg"] for t in seen if t["color"] == c and _finite(t.get("TTC_avg"))]
        if rater.caution and ttc:
            rating += rater.caution * math.log(max(float(np.mean(ttc)), 0.1) / 8.0)
        return min(max(rating, 0.0), 15.0)

    if item.type == "scale":
        lo, hi = item.min, item.max
        noise = rng.normal(0, rater.rating_noise)
        return int(min(max(round(lo + (hi - lo) * score(color) / 15.0 + noise), lo), hi))
    if item.type == "choice":
        if set(item.options) <= set(COLORS):
            return max(item.options, key=lambda c: score(c) + rng.normal(0, rater.choice_noise))
        return str(rng.choice(list(item.options)))
    te = [t["T_end"] for t in seen if t["color"] == color and t["T_end"] is not None]
    return f"It let me cross after about {np.mean(te):.0f} s on average." if te else "No opinion."


def _finite(v: object) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)
