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


@dataclass(frozen=True)
class Cohort:
    """The between-person distribution of every trait, and each trait's SD within a person."""

    name: str
    traits: Mapping[str, Spread]
    within: Mapping[str, float] = field(default_factory=dict)

    def draw(self, rng: np.random.Generator, kerb: float) -> dict[str, float]:
        """One person's traits, in :data:`TRAITS`' order (``kerb``: the street's y of the kerb)."""
        out = {k: self.traits[k].draw(rng, lo, hi) for k, (lo, hi, _) in TRAITS.items()}
        out["wait_y"] += kerb
        return out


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
    }


def cohort_from(data: object, source: Source) -> Cohort:
    """A cohort from a cohort file's mapping; a trait (or a within-person SD) it leaves out is
    as :data:`UNIFORM`'s. Errors name the file, line and key, and what is allowed."""
    if not isinstance(data, Mapping):
        source.fail("cohort", "expected a mapping with keys cohort, traits, within (and provenance)")
    source.unknown("", data, ("cohort", "traits", "within", "provenance"))
    name = data.get("cohort")
    if not isinstance(name, str) or not name:
        source.fail("cohort", f"{name!r} is not allowed; expected the cohort's name")
    given = data.get("traits") or {}
    if not isinstance(given, Mapping):
        source.fail("traits", "expected a mapping of traits, each {uniform: [low, high]} or {normal: [mean, sd]}")
    source.unknown("traits", given, TRAITS)
    traits = dict(UNIFORM.traits)
    for k, spec in given.items():
        traits[k] = _spread(spec, k, source)
    within = data.get("within", {})
    if not isinstance(within, Mapping):
        source.fail("within", "expected a mapping of traits to their SD within a person")
    source.unknown("within", within, TRAITS)
    for k, sd in within.items():
        lo, hi, _ = TRAITS[k]
        if not _number(sd) or not 0.0 <= sd <= hi - lo:
            source.fail(f"within.{k}", f"{sd!r} is not allowed; expected an SD in [0, {hi - lo:g}]")
    return Cohort(name, traits, {**UNIFORM.within, **{k: float(v) for k, v in within.items()}})


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _spread(spec: object, trait: str, source: Source) -> Spread:
    lo, hi, _ = TRAITS[trait]
    key = f"traits.{trait}"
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
