"""Cohort files: who the simulated participants of a virtual study, a power analysis or a
demo are (core.cohort), as YAML with its provenance. ``--cohort FILE`` reads one; without it,
the uniform cohort (protocols/cohorts/uniform.yaml states it) draws them as always."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import yaml

from ..analysis.report import write_atomic
from ..core.cohort import UNIFORM, Cohort, cohort_from, cohort_mapping
from ..core.params import Source
from ..wire.yamlfile import load_yaml


def load_cohort(path: Path | str | None) -> Cohort:
    """The cohort of a cohort file (None: the uniform cohort); errors name file, line and key."""
    if path is None:
        return UNIFORM
    data, lines = load_yaml(Path(path))
    return cohort_from(data, Source(str(path), lines))


def digest(c: Cohort) -> str:
    """The cohort's identity: a virtual study records it, so that two cohorts are never mixed in one."""
    return hashlib.sha256(json.dumps(cohort_mapping(c), sort_keys=True).encode()).hexdigest()


def write_cohort(path: Path, c: Cohort, provenance: dict[str, Any]) -> None:
    """The cohort as a file ``load_cohort`` reads back to the same cohort, its provenance beside."""
    text = "# A cohort of simulated participants (experiment simulate-study / power / demo --cohort FILE)\n"
    text += yaml.safe_dump(
        {**cohort_mapping(c), "provenance": provenance},
        sort_keys=False,
        allow_unicode=True,
        default_flow_style=None,
        width=100,
    )
    write_atomic(Path(path), text)
