"""Simulated groups (issue 25): the first pedestrian and their companions, each a simulated
person of their own (core/people.py), drawn from the group script of core/script.py ``GROUPS``."""

from __future__ import annotations

from dataclasses import replace

from .cohort import UNIFORM, Cohort
from .people import Person, make_person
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
