"""A protocol's ``answer_table``: the labels of a scale's values, e.g. 1–3 "very little"."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..core.params import Source


def _integer(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)  # YAML's true is not 1


# The keys of a row, with their type and meaning for the reference (study.reference): not a
# dataclass of params, as `from` is a Python keyword.
ANSWER_ROW = {
    "from": ("integer", "the lowest scale value the label covers"),
    "to": ("integer", "the highest scale value the label covers, at least from"),
    "label": ("text", "what these values mean, shown beside them"),
}


def _row(row, k: str, source: Source) -> tuple[int, int, str]:
    if not isinstance(row, dict):
        source.fail(k, "expected {from: int, to: int, label: text} with from <= to")
    source.unknown(k, row, ANSWER_ROW)
    for name in ANSWER_ROW:
        if name not in row:
            source.fail(f"{k}.{name}", f"missing key '{name}'")
    for name in ("from", "to"):
        if not _integer(row[name]):
            source.fail(f"{k}.{name}", f"{row[name]!r} is not allowed; expected an integer")
    if row["from"] > row["to"]:
        source.fail(f"{k}.to", f"{row['to']!r} is not allowed; expected at least from ({row['from']})")
    if not isinstance(row["label"], str):
        source.fail(f"{k}.label", f"{row['label']!r} is not allowed; expected a text")
    return row["from"], row["to"], row["label"]


def read_answer_table(value, key: str, source: Source, ctx: Mapping[str, Any]) -> tuple[tuple[int, int, str], ...]:
    rows = value or []
    if not isinstance(rows, list):
        source.fail(key, f"{rows!r} is not allowed; expected a list of {{from: int, to: int, label: text}}")
    return tuple(_row(row, f"{key}[{i}]", source) for i, row in enumerate(rows))
