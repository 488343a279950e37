"""Who the simulated participants are (issue 24): the distribution each trait is drawn from
between people, and how much each varies within a person from trial to trial.

A cohort is data: ``experiment calibrate-cohort`` is to fit one to a study's published
results, a cohort file (study.cohort) carries it, and :data:`UNIFORM` is the cohort every
simulated person was drawn from before cohorts were data — drawn exactly as then, so that
every golden recording and virtual study stays as it was.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from .params import Source

SPREADS = ("uniform", "normal")

# Each trait drawn per person, in drawing order (the order fixes the random stream), with the
# bounds any cohort's draw is clipped to and what it means. ``wait_y`` is drawn as the distance
# beyond the kerb; the others as they are.
TRAITS: Mapping[str, tuple[float, float, str]] = MappingProxyType(
    {
        "walk_speed": (0.3, 3.0, "m/s: their walking speed"),
        "gap": (0.5, 30.0, "s: the TTC (eq. 2) they accept to cross first"),
        "wait_y": (0.0, 1.5, "m: where they wait, beyond the kerb"),
        "start_distance": (0.0, 1000.0, "m: the vehicle's distance at which they walk to the kerb"),
        "reaction": (0.0, 10.0, "s: hesitation, from a decision to the first step"),
        "delay": (0.0, 1000.0, "s at the kerb (or m, or s of TTC, as the script says): when a change of mind comes"),
        "step_back": (0.0, 3.0, "m: how far a change of mind to 'after' steps back"),
        "yield_speed": (0.0, 15.0, "m/s: a car this slow that visibly brakes to a stop is yielding"),
        "press": (0.5, 1.0, "the trigger's value while pressed"),
        "noise": (0.0, 0.05, "m: the tracker's noise (std)"),
        "lateral": (-1.5, 1.5, "m: where along the crosswalk they walk"),
    }
)


# How a person answers the questionnaires (SPEC §10), drawn per person as a trait is: a color's
# rating is 15 + leniency − time_cost·(its mean T_end − 8 s) + caution·ln(its mean TTC_avg / 8 s),
# on a 0–15 scale; each answer adds noise of SD rating_noise; the preferred color (Q1) is the best
# rating after noise of SD choice_noise. Drawn from a stream of its own (core.answers.draw_rater).
RATING: Mapping[str, tuple[float, float, str]] = MappingProxyType(
    {
        "leniency": (-15.0, 15.0, "points: added to every rating"),
        "time_cost": (0.0, 5.0, "points per s: what each second of a color's mean T_end above 8 s costs it"),
        "caution": (-20.0, 20.0, "points per e-fold of a color's mean TTC_avg above 8 s: what a cautious car earns"),
        "rating_noise": (0.0, 10.0, "points: the SD of each answer about the rating"),
        "choice_noise": (0.0, 10.0, "points: the SD of the ratings' noise when choosing the preferred color"),
    }
)


@dataclass(frozen=True)
class Spread:
    """A trait's distribution between people: uniform on [a, b], or normal with mean a and
    standard deviation b; either clipped to the trait's bounds (:data:`TRAITS`)."""

    kind: str
    a: float
    b: float

    def draw(self, rng: np.random.Generator, lo: float, hi: float) -> float:
        v = rng.uniform(self.a, self.b) if self.kind == "uniform" else rng.normal(self.a, self.b)
        return float(min(max(v, lo), hi))

    def moments(self) -> tuple[float, float]:
        """Its mean and SD before clipping (a uniform one's: (a + b)/2 and (b − a)/√12)."""
        return (
            ((self.a + self.b) / 2, (self.b - self.a) / math.sqrt(12.0)) if self.kind == "uniform" else (self.a, self.b)
        )


def _uniform(**ranges: tuple[float, float]) -> dict[str, Spread]:
    return {k: Spread("uniform", lo, hi) for k, (lo, hi) in ranges.items()}


# The answers of every simulated person before cohorts were data: the same rating for everyone.
SAME_RATING = MappingProxyType(
    {"leniency": 0.0, "time_cost": 0.6, "caution": 0.0, "rating_noise": 1.5, "choice_noise": 0.5}
)
SAME_RATINGS = MappingProxyType({k: Spread("normal", v, 0.0) for k, v in SAME_RATING.items()})


def own_stream(seed: int | list[int], stream: int) -> list[int]:
    """The entropy of a person's own random stream ``stream`` beside the one their traits are
    drawn from (``seed``: an int or [study seed, index])."""
    return [*seed, stream] if isinstance(seed, list) else [seed, stream]


AGES = (18.0, 90.0)  # [years] the bounds an age is clipped to
COVARIATES = ("walk_speed", "gap")  # the traits age and sex move


@dataclass(frozen=True)
class Demographics:
    """A cohort's ages and sexes, and what they do to two traits: each person's walking speed
    and accepted gap, as drawn, move by ``per_year`` for each year of age above ``age``'s mean
    and by ``female`` for a woman (then clipped to the trait's bounds). Sex is a quota, as a
    study recruits: participant i is a woman when ⌊(i + 1)·share⌋ > ⌊i·share⌋, so that any first
    n participants hold ⌊n·share⌋ women."""

    age: Spread
    share_female: float = 0.5
    per_year: Mapping[str, float] = field(default_factory=dict)
    female: Mapping[str, float] = field(default_factory=dict)

    def draw(self, rng: np.random.Generator, index: int) -> dict[str, Any]:
        """Participant ``index``'s age and sex."""
        woman = math.floor((index + 1) * self.share_female) > math.floor(index * self.share_female)
        return {"age": round(self.age.draw(rng, *AGES), 1), "sex": "female" if woman else "male"}

    def shift(self, who: Mapping[str, Any]) -> dict[str, float]:
        """How far each covariate trait of a person of this age and sex moves."""
        years = float(who["age"]) - self.age.moments()[0]
        woman = who["sex"] == "female"
        return {t: self.per_year.get(t, 0.0) * years + (self.female.get(t, 0.0) if woman else 0.0) for t in COVARIATES}


@dataclass(frozen=True)
class Cohort:
    """The between-person distribution of every trait, each trait's SD within a person, and
    how the people's answers spread (:data:`RATING`)."""

    name: str
    traits: Mapping[str, Spread]
    within: Mapping[str, float] = field(default_factory=dict)
    answers: Mapping[str, Spread] = field(default_factory=lambda: dict(SAME_RATINGS))
    demographics: Demographics | None = None  # None: people without age or sex, the traits as drawn

    def draw(self, rng: np.random.Generator, kerb: float) -> dict[str, float]:
        """One person's traits, in :data:`TRAITS`' order (``kerb``: the street's y of the kerb)."""
        out = {k: self.traits[k].draw(rng, lo, hi) for k, (lo, hi, _) in TRAITS.items()}
        out["wait_y"] += kerb
        return out

    def draw_rating(self, rng: np.random.Generator) -> dict[str, float]:
        """How one person answers, in :data:`RATING`'s order."""
        return {k: self.answers[k].draw(rng, lo, hi) for k, (lo, hi, _) in RATING.items()}


UNIFORM = Cohort(
    "uniform",
    _uniform(
        walk_speed=(1.1, 1.6),
        gap=(2.5, 4.5),
        wait_y=(0.2, 0.6),
        start_distance=(40.0, 60.0),
        reaction=(0.3, 0.8),
        delay=(1.5, 4.0),
        step_back=(0.4, 0.8),
        yield_speed=(2.0, 5.0),
        press=(0.9, 1.0),
        noise=(0.002, 0.005),
        lateral=(-0.8, 0.8),
    ),
    {"walk_speed": 0.05, "gap": 0.3, "reaction": 0.08, "yield_speed": 0.3, "press": 0.01},
)


def cohort_mapping(c: Cohort) -> dict[str, Any]:
    """The cohort as a cohort file's mapping (and a participant store's record of it)."""
    return {
        "cohort": c.name,
        "traits": {k: {s.kind: [s.a, s.b]} for k, s in c.traits.items()},
        "within": dict(c.within),
        "answers": {k: {s.kind: [s.a, s.b]} for k, s in c.answers.items()},
    } | ({"demographics": _demographics_mapping(c.demographics)} if c.demographics else {})


def _demographics_mapping(d: Demographics) -> dict[str, Any]:
    return {
        "age": {d.age.kind: [d.age.a, d.age.b]},
        "share_female": d.share_female,
        "per_year": dict(d.per_year),
        "female": dict(d.female),
    }


def cohort_from(data: object, source: Source) -> Cohort:
    """A cohort from a cohort file's mapping; a trait (a within-person SD, an answer's spread)
    it leaves out is as :data:`UNIFORM`'s. Errors name the file, line and key, and what is allowed."""
    if not isinstance(data, Mapping):
        source.fail(
            "cohort", "expected a mapping with keys cohort, traits, within, answers, demographics (and provenance)"
        )
    source.unknown("", data, ("cohort", "traits", "within", "answers", "demographics", "provenance"))
    name = data.get("cohort")
    if not isinstance(name, str) or not name:
        source.fail("cohort", f"{name!r} is not allowed; expected the cohort's name")
    given = data.get("traits") or {}
    if not isinstance(given, Mapping):
        source.fail("traits", "expected a mapping of traits, each {uniform: [low, high]} or {normal: [mean, sd]}")
    source.unknown("traits", given, TRAITS)
    traits = {**UNIFORM.traits, **{k: _spread(spec, f"traits.{k}", TRAITS[k], source) for k, spec in given.items()}}
    rated = data.get("answers") or {}
    if not isinstance(rated, Mapping):
        source.fail("answers", "expected a mapping of rating terms, each {uniform: [lo, hi]} or {normal: [mean, sd]}")
    source.unknown("answers", rated, RATING)
    answers = {**SAME_RATINGS, **{k: _spread(spec, f"answers.{k}", RATING[k], source) for k, spec in rated.items()}}
    within = data.get("within", {})
    if not isinstance(within, Mapping):
        source.fail("within", "expected a mapping of traits to their SD within a person")
    source.unknown("within", within, TRAITS)
    for k, sd in within.items():
        lo, hi, _ = TRAITS[k]
        if not _number(sd) or not 0.0 <= sd <= hi - lo:
            source.fail(f"within.{k}", f"{sd!r} is not allowed; expected an SD in [0, {hi - lo:g}]")
    within = {**UNIFORM.within, **{k: float(v) for k, v in within.items()}}
    people = _demographics(data["demographics"], source) if data.get("demographics") is not None else None
    return Cohort(name, traits, within, answers, people)


def _demographics(d: object, source: Source) -> Demographics:
    if not isinstance(d, Mapping):
        source.fail("demographics", "expected a mapping with age, share_female, per_year, female")
    source.unknown("demographics", d, ("age", "share_female", "per_year", "female"))
    if "age" not in d:
        source.fail("demographics.age", "missing; expected {uniform: [low, high]} or {normal: [mean, sd]} in years")
    age = _spread(d["age"], "demographics.age", (*AGES, "years"), source)
    share = d.get("share_female", 0.5)
    if not _number(share) or not 0.0 <= share <= 1.0:
        source.fail("demographics.share_female", f"{share!r} is not allowed; expected a share in [0, 1]")
    effects = {}
    for k in ("per_year", "female"):
        given = d.get(k) or {}
        if not isinstance(given, Mapping):
            source.fail(f"demographics.{k}", f"expected a mapping of {' and '.join(COVARIATES)} to a change")
        source.unknown(f"demographics.{k}", given, COVARIATES)
        for t, v in given.items():
            if not _number(v):
                source.fail(f"demographics.{k}.{t}", f"{v!r} is not allowed; expected a number ({TRAITS[t][2]})")
        effects[k] = {t: float(v) for t, v in given.items()}
    return Demographics(age, float(share), effects["per_year"], effects["female"])


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _spread(spec: object, key: str, bounds: tuple[float, float, str], source: Source) -> Spread:
    lo, hi, _ = bounds
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in SPREADS:
        source.fail(key, f"{spec!r} is not allowed; expected {{uniform: [low, high]}} or {{normal: [mean, sd]}}")
    kind, ab = next(iter(spec.items()))
    if not (isinstance(ab, list) and len(ab) == 2 and all(map(_number, ab))):
        source.fail(f"{key}.{kind}", f"{ab!r} is not allowed; expected two numbers")
    a, b = float(ab[0]), float(ab[1])
    if kind == "uniform" and not lo <= a <= b <= hi:
        source.fail(f"{key}.{kind}", f"{ab!r} is not allowed; expected low <= high, both in [{lo:g}, {hi:g}]")
    if kind == "normal" and not (lo <= a <= hi and 0.0 <= b <= hi - lo):
        source.fail(
            f"{key}.{kind}", f"{ab!r} is not allowed; expected a mean in [{lo:g}, {hi:g}], an SD in [0, {hi - lo:g}]"
        )
    return Spread(kind, a, b)
