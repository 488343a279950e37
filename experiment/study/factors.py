"""A protocol's factors besides the algorithm (issue 22): each level changes every scenario
(its vehicle, street, eHMI or simulated person), and a participant meets either every level
(within, crossed with the block's scenarios) or one (between, by their index, balanced).

A condition is a scenario at one level of every factor, named ``<scenario>-<level>...`` in
the factors' order (``crossing-on-fast``; study.scenario makes them); the plan, the store and
the analysis treat a condition as a scenario, so nothing changes for a protocol without factors.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..core.params import REQUIRED, Source, build, checked, declared, param, walk
from ..core.scene import Geometry
from ..core.script import Script
from .scenario import Vehicle

LEVEL_NAME = re.compile(r"^[A-Za-z0-9_]{1,16}\Z")
CHANGES = (
    "vehicle",
    "geometry",
    "ehmi",
    "person",
    "traffic",
    "companions",
)  # what a level may change in a scenario (traffic and companions: replace them)


def _levels(value, key: str, source: Source, ctx: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """level name -> the scenario keys it changes, each checked where the file gives it."""
    if not isinstance(value, dict) or len(value) < 2:
        source.fail(key, "expected a mapping of at least two level names to what each changes")
    levels = {}
    for name, change in value.items():
        k = f"{key}.{name}"
        if not isinstance(name, str) or not LEVEL_NAME.match(name):
            source.fail(k, "a level's name is 1-16 letters, digits or _")
        change = {} if change is None else change
        if not isinstance(change, dict):
            source.fail(k, f"expected a mapping with some of the keys {', '.join(CHANGES)}")
        source.unknown(k, change, list(CHANGES))
        if "vehicle" in change:
            build(Vehicle, change["vehicle"], f"{k}.vehicle", source.lines, source.name)
        if "geometry" in change:
            checked(Geometry, change["geometry"], f"{k}.geometry", source.lines, source.name)
        if "person" in change:
            checked(Script, change["person"], f"{k}.person", source.lines, source.name)
        if "traffic" in change and not isinstance(change["traffic"], list):
            source.fail(f"{k}.traffic", "expected a list of platoons (the scenario's traffic, replaced)")
        if "ehmi" in change and not isinstance(change["ehmi"], bool):
            source.fail(f"{k}.ehmi", f"{change['ehmi']!r} is not allowed; expected true or false")
        levels[name] = change
    return levels


@dataclass(frozen=True, kw_only=True)
class Factor:
    """A condition besides the algorithm, and how participants meet its levels."""

    assign: str = param(
        "within",
        choices=("within", "between"),
        doc="within: every participant meets every level, crossed with the block's scenarios; "
        "between: each participant one level, by their index, balanced",
    )
    levels: dict = param(
        REQUIRED, read=_levels, doc="level name -> what it changes in every scenario: vehicle, geometry, ehmi, person"
    )


def read_factors(value, key: str, source: Source, ctx: Mapping[str, Any]) -> dict[str, Factor]:
    """factor name -> Factor (none: the algorithm is the only factor)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        source.fail(key, "expected a mapping of factor names to {assign, levels}")
    factors = {}
    for name, spec in value.items():
        k = f"{key}.{name}"
        if not isinstance(name, str) or not LEVEL_NAME.match(name) or name in ("algorithm", "scenario"):
            source.fail(k, "a factor's name is 1-16 letters, digits or _ (not algorithm or scenario: they are given)")
        if not isinstance(spec, dict):
            source.fail(k, "expected {assign: within or between, levels: {...}}")
        source.unknown(k, spec, [f.name for f in declared(Factor)])
        factors[name] = Factor(**walk(Factor, spec, k, source))
    return factors
