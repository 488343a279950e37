"""YAML → frozen, validated configuration, with errors that name file, line and key.

This module holds the loaders the decision core needs (geometry, parameter
files); the full study protocol builds on :func:`load_yaml` and
:func:`experiment.config.build`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .algorithms import NAMES, parameters
from .config import ConfigError, build
from .scene import Geometry


def load_yaml(path: Path) -> tuple[Any, dict[str, int]]:
    """The YAML document and the line (1-based) of every key path, e.g. ``geometry.lane_width``."""
    try:
        text = path.read_text(encoding="utf-8")
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except FileNotFoundError:
        raise
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}{line}: not valid YAML: {getattr(e, 'problem', e)}") from e
    lines: dict[str, int] = {}

    def walk(n, prefix: str) -> None:
        if isinstance(n, yaml.MappingNode):
            for k, v in n.value:
                key = f"{prefix}.{k.value}" if prefix else str(k.value)
                lines[key] = k.start_mark.line + 1
                walk(v, key)
        elif isinstance(n, yaml.SequenceNode):
            for i, v in enumerate(n.value):
                key = f"{prefix}[{i}]"
                lines[key] = v.start_mark.line + 1
                walk(v, key)

    if node is not None:
        walk(node, "")
    return data, lines


def load_geometry(path: Path) -> Geometry:
    """The ``geometry`` section of a protocol file (SPEC defaults for what it omits)."""
    data, lines = load_yaml(path)
    if data is not None and not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return build(Geometry, (data or {}).get("geometry"), "geometry", lines, str(path))


def load_parameter_file(path: Path, algorithm: str) -> Any:
    """An algorithm's parameter set from YAML: either its keys at the top level, or a
    mapping ``{algorithm: {...}}`` of which this algorithm's entry is taken."""
    data, lines = load_yaml(path)
    data = data or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    if any(k in NAMES for k in data):
        unknown = [k for k in data if k not in NAMES]
        if unknown:
            raise ConfigError(f"{path}:{lines.get(unknown[0])}: unknown algorithm '{unknown[0]}'; "
                              f"allowed: {', '.join(NAMES)}")
        return parameters(algorithm, data.get(algorithm), algorithm, lines, str(path))
    return parameters(algorithm, data, "", lines, str(path))
