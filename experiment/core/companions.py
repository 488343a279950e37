"""Simulated groups (issue 25): the first pedestrian and their companions, each a simulated
person of their own (core/people.py), drawn from the group script of core/script.py ``GROUPS``."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace
from typing import Any

from .cohort import UNIFORM, Cohort
from .metrics import group_metrics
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


def group_ticks(ticks: Iterable[LoopTick]) -> dict[str, list[Any]]:
    """The columns of a group's trial, tick by tick: the vehicle's, and each pedestrian's y_ped
    and v_ped as the loop estimated them (``y_peds[0]`` the first pedestrian's: its records')."""
    cols: dict[str, list[Any]] = {"t": [], "x_veh": [], "v_veh": [], "y_peds": [], "v_peds": []}
    for tick in ticks:
        r, others = tick.record, tick.world.others
        if not cols["y_peds"]:
            cols["y_peds"], cols["v_peds"] = [[] for _ in range(1 + len(others))], [[] for _ in range(1 + len(others))]
        cols["t"].append(r.t)
        cols["x_veh"].append(r.x_veh)
        cols["v_veh"].append(r.v_veh)
        for k, (y, v) in enumerate(
            [(r.y_ped, r.v_ped), *((c.estimate.y, c.estimate.v) if c.estimate else (math.nan, 0.0) for c in others)]
        ):
            cols["y_peds"][k].append(y)
            cols["v_peds"][k].append(v)
    return cols


def metrics_of_group(ticks: Iterable[LoopTick], g: Geometry | None = None) -> dict[str, Any]:
    """:func:`~experiment.core.metrics.group_metrics` of a group's closed-loop ticks."""
    c = group_ticks(ticks)
    return group_metrics(c["t"], c["x_veh"], c["v_veh"], c["y_peds"], c["v_peds"], g)
