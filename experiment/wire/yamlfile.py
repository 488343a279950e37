"""YAML files read bounded and strict: at most 1 MiB and 100 000 values (aliases
expanded), one document, text keys, no key twice; every error names the file and line.

PyYAML's own loaders accept an alias bomb (a few lines that expand to billions of
values: constructing it is quick, walking it is not), take the last of two equal keys
and turn ``on:`` into ``True``. Here the node graph is composed once, walked once
under a budget, and only then constructed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from ..core.params import ConfigError

MAX_BYTES = 1 << 20  # a protocol or parameter file is a few kB
MAX_VALUES = 100_000  # values after expanding aliases
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's when PyYAML has it: 5× faster
_STR = "tag:yaml.org,2002:str"
_MERGE = "tag:yaml.org,2002:merge"


def load_yaml(path: Path) -> tuple[Any, dict[str, int]]:
    """The YAML document and the line (1-based) of every key path, e.g. ``geometry.lane_width``.

    ConfigError (naming file and line) for a file too large, not UTF-8, not YAML, with
    several documents, an alias bomb, a key that is not text, or a key given twice."""
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise ConfigError(f"{path}: {size} bytes; a protocol or parameter file may have at most {MAX_BYTES}")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start})") from e
    loader = None
    try:
        loader = _LOADER(text)  # its reader refuses control characters at once
        node = loader.get_single_node()
        lines = _lines(node, path) if node is not None else {}
        data = loader.construct_document(node) if node is not None else None
    except yaml.reader.ReaderError as e:  # a character YAML does not allow: where, in characters
        ch = f"#x{e.character:04x}" if isinstance(e.character, int) else repr(e.character)
        line = text[: e.position].count("\n") + 1
        raise ConfigError(f"{path}:{line}: not YAML text: character {ch} (only printable text is allowed)") from e
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f":{mark.line + 1}" if mark is not None else ""
        why = ", ".join(filter(None, (getattr(e, "context", None), getattr(e, "problem", None)))) or str(e)
        raise ConfigError(f"{path}{at}: not valid YAML: {why}") from e
    except RecursionError as e:  # a recursive alias, or thousands of nested brackets
        raise ConfigError(f"{path}: nested too deeply (or an alias that contains itself)") from e
    finally:
        if loader is not None:
            loader.dispose()
    return data, lines


def _lines(root: yaml.Node, path: Path) -> dict[str, int]:
    """Line of every key path; raises on a key twice, a key not text, or too many values."""
    lines: dict[str, int] = {}
    budget = [MAX_VALUES]

    def walk(n: yaml.Node, prefix: str, depth: int) -> None:
        budget[0] -= 1
        if budget[0] < 0:
            raise ConfigError(
                f"{path}: more than {MAX_VALUES} values once its aliases (*name) are expanded; "
                "a protocol or parameter file needs far fewer (an alias bomb?)"
            )
        if depth > 50:
            raise ConfigError(f"{path}:{n.start_mark.line + 1}: nested more than 50 levels deep")
        if isinstance(n, yaml.MappingNode):
            seen: dict[str, int] = {}
            for k, v in n.value:
                line = k.start_mark.line + 1
                if k.tag == _MERGE:  # `<<: *defaults` merges a mapping: its keys are walked below
                    walk(v, prefix, depth + 1)
                    continue
                if not isinstance(k, yaml.ScalarNode) or k.tag != _STR:
                    shown = k.value if isinstance(k, yaml.ScalarNode) else "[...]"
                    raise ConfigError(f"{path}:{line}: key {shown!r} is not text; write keys as names (quote them)")
                key = f"{prefix}.{k.value}" if prefix else str(k.value)
                if k.value in seen:
                    raise ConfigError(
                        f"{path}:{line}: {key}: given twice (first on line {seen[k.value]}); a key may appear once"
                    )
                seen[k.value] = line
                lines[key] = line
                walk(v, key, depth + 1)
        elif isinstance(n, yaml.SequenceNode):
            for i, v in enumerate(n.value):
                key = f"{prefix}[{i}]"
                lines[key] = v.start_mark.line + 1
                walk(v, key, depth + 1)

    walk(root, "", 0)
    return lines
