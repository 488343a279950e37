"""Simulated groups (issue 25): the first pedestrian and their companions, each a simulated
person of their own (core/people.py), drawn from the group script of core/script.py ``GROUPS``."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import replace
from typing import Any

from .cohort import UNIFORM, Cohort
from .group import CompanionTick, companion_ticks, group_metrics_of
from .people import LoopTick, Person, make_person
from .scene import Geometry
from .script import GROUPS, CompanionScript

COMPANION_SEED = 7919  # a companion's seed: the first person's, offset by this per companion (no overlap)


def make_companion(spec: CompanionScript, seed: int, person: Person, cohort: Cohort = UNIFORM) -> Person:
    """A simulated companion of ``person`` following ``spec``: a person of their own, drawn from
    ``seed``, standing ``spec.offset`` m beside them (mirrored in the room on the opposite kerb)."""
    c = make_person(person.behaviour, seed, person.geometry, person.calibration, script=spec.script, cohort=cohort)
    lateral = person.traits.lateral + spec.offset
    return replace(c, traits=replace(c.traits, lateral=lateral), mirrored=spec.side == "opposite")


def make_group(
    group: str, seed: int, pedestrians: int, geometry: Geometry | None = None, cohort: Cohort = UNIFORM
) -> tuple[Person, tuple[Person, ...], tuple[str, ...]]:
    """The group script ``group`` with ``pedestrians`` people (its first N − 1 companions): the
    first person, the companions, and their kerbs (the trial's ``companions``)."""
    if group not in GROUPS:
        raise ValueError(f"unknown group '{group}'; allowed: {', '.join(GROUPS)}")
    first, specs = GROUPS[group]
    if not 1 <= pedestrians <= len(specs) + 1:
        raise ValueError(f"{pedestrians} pedestrians in group '{group}'; allowed: 1 to {len(specs) + 1}")
    specs = specs[: pedestrians - 1]
    person = make_person(group, seed, geometry, script=first, cohort=cohort)
    companions = tuple(make_companion(s, seed + COMPANION_SEED * (i + 1), person, cohort) for i, s in enumerate(specs))
    return person, companions, tuple(s.side for s in specs)


def companion_rows(ticks: Iterable[LoopTick], g: Geometry) -> list[CompanionTick]:
    """The companions' rows of a group's closed-loop ticks, as a loop node stores them."""
    rows: list[CompanionTick] = []
    for tick in ticks:
        if tick.world.others and tick.inputs is not None:
            rows += companion_ticks(tick.record.tick, tick.world.others, tick.inputs.others, g)
    return rows


def metrics_of_group(ticks: Sequence[LoopTick], g: Geometry | None = None) -> dict[str, Any]:
    """:func:`~experiment.core.group.group_metrics_of` of a group's closed-loop ticks."""
    g = g or Geometry()
    return group_metrics_of([t.record for t in ticks], companion_rows(ticks, g), g)
