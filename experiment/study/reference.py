"""The protocol reference, docs/PROTOCOL.md, generated from the definitions that validate a
protocol: the dataclasses :func:`~experiment.study.protocol.load_protocol` walks, each
field's :func:`~experiment.core.params.param` metadata (default, range or choices, unit,
rules, ``doc``) and, where a field reads a section of its own, its ``section``.

    python -m experiment.study.reference docs/PROTOCOL.md           # write it
    python -m experiment.study.reference --check docs/PROTOCOL.md   # exit 1 if it is stale

Examples are taken from the paper's study (protocols/varga2026.yaml, and its parameter file),
else from the default: a key with neither makes the generator fail, as does a key without a
``doc``, so the reference cannot silently fall behind the code.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple, Union, get_args, get_origin, get_type_hints

import yaml

from ..core.params import REQUIRED, declared
from ..wire.yamlfile import load_yaml
from .protocol import PROTOCOLS, Protocol

STUDY = PROTOCOLS / "varga2026.yaml"  # where the examples come from, first
STUDIES = (STUDY, PROTOCOLS / "speed_distance.yaml", PROTOCOLS / "gap_acceptance.yaml")  # ... and then
PARAMETERS = PROTOCOLS / "parameters.yaml"  # ... the algorithms' examples
COMMAND = "python -m experiment.study.reference docs/PROTOCOL.md"
EXAMPLE_CHARS = 48  # a longer example (an instruction text) is cut

MINIMAL = """\
study: my_study
algorithms:   # one per color; {} keeps an algorithm's default parameters
  iampdm: {}
  rbdm: {}
  nia: {}
scenarios:
  crossing:
    instruction: Please cross the road in front of the vehicle if you feel safe.
blocks:
  - scenarios: [crossing]
    repetitions: 1
"""

INTRO = f"""\
A study protocol is one YAML file: what the participant is asked to do (scenarios and
their instructions), which algorithms are compared behind which colors, how trials are
grouped in blocks, the questionnaires, the street and the trial's timing. `experiment
participant new --protocol FILE` reads it (a participant keeps the protocol it was created
with, by hash); `protocols/varga2026.yaml` is the paper's study, `protocols/pilot.yaml` a
6-trial version of it, `protocols/speed_distance.yaml` the paper's paradigm with the
vehicle's speed and start distance as conditions, `protocols/gap_acceptance.yaml` an eHMI ×
yielding gap-acceptance study in a stream of other cars.

Every key a protocol may give is listed below, each section's keys in the order they are
read. A key left out takes its default; an unknown key, a value of the wrong type or out
of range is an error that names the file, the line and the key's full path, then what is
allowed, e.g.

    study.yaml:47: blocks[0].repeats: unknown key 'repeats'; allowed keys: scenarios, repetitions, questionnaire

In a key path `[i]` is an entry of a list and `<name>` (or `<id>`) a name of a mapping:
one of the names listed, or one you choose. The examples are from `protocols/varga2026.yaml`
(and its parameter file) where it gives the key, else from `protocols/speed_distance.yaml`
or `protocols/gap_acceptance.yaml`, else the default (— where the default is to leave the key out).

This file is generated from the definitions that validate a protocol
(`experiment/study/protocol.py` and what it reads); do not edit it, run
`{COMMAND}`.

## A minimal protocol

Four keys are required; everything else has a default. This loads as it stands (3 trials:
one per algorithm):

```yaml
{MINIMAL}```
"""


class Row(NamedTuple):
    """One key of the reference."""

    path: str  # its full key path, as errors name it
    type: str
    default: str
    unit: str
    allowed: str
    doc: str
    example: str


class Section(NamedTuple):
    """A mapping the file gives (the top level, a block, an algorithm's parameters...)."""

    path: str
    doc: str
    rows: list[Row]


def _yaml(value: Any) -> str:
    """A value as YAML writes it on one line, cut when long."""
    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000, allow_unicode=True, sort_keys=False)
    text = text.strip().removesuffix("...").strip()
    return text if len(text) <= EXAMPLE_CHARS else text[: EXAMPLE_CHARS - 1].rstrip() + "…"


def _type(hint: Any, meta: Mapping[str, Any]) -> str:
    """The type of a key in the study's words."""
    if "section" in meta:
        each = meta.get("each", "")
        return "list of mappings" if each == "[i]" else (f"mapping of {each} to mappings" if each else "mapping")
    if get_origin(hint) in (Union, types.UnionType):
        named = [_type(h, {}) for h in get_args(hint) if h is not type(None)]
        return " or ".join([*named, "null"])
    if get_origin(hint) is tuple:
        return "list of " + {str: "texts", int: "integers", float: "numbers"}.get(get_args(hint)[0], "values")
    names = {bool: "true/false", int: "integer", float: "number", str: "text", dict: "mapping"}
    return names.get(hint, "mapping" if dataclasses.is_dataclass(hint) else str(hint))


def _number(v: float, hint: Any) -> str:
    return str(int(v)) if hint is int else repr(float(v))


def _allowed(hint: Any, meta: Mapping[str, Any]) -> str:
    """What a key accepts, from its metadata (range, choices, rules, names)."""
    if meta.get("names"):
        return "names: " + ", ".join(meta["names"])
    if meta.get("choices"):
        return "one of " + ", ".join(meta["choices"])
    if "rules" in meta:
        return "; ".join(r.allows for r in meta["rules"] if r.allows)
    if hint is bool:
        return "true, false"
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None or hi is not None:
        return f"[{'-inf' if lo is None else _number(lo, hint)}, {'inf' if hi is None else _number(hi, hint)}]"
    return ""


def _default(f: dataclasses.Field[Any]) -> str:
    if f.default is REQUIRED:
        return "required"
    if f.default is None and "section" in f.metadata:  # none given: one mapping of defaults, or none at all
        return "{} (the defaults below)" if not f.metadata["each"] else ("[]" if f.metadata["each"] == "[i]" else "{}")
    if f.default is None:
        return "null"
    return _yaml(f.default)


def _example(name: str, examples: list[Mapping[str, Any]], f: dataclasses.Field[Any], path: str) -> str:
    if "section" in f.metadata:
        return "see below"
    for ex in examples:
        if isinstance(ex, Mapping) and name in ex:
            return _yaml(ex[name])
    if f.default is not REQUIRED:
        return "—" if f.default is None else _yaml(f.default)  # None: left out, see its default
    raise ValueError(f"{path}: no example (neither {', '.join(s.name for s in STUDIES)} nor a default gives one)")


def _inner(value: Any, each: str) -> list[Mapping[str, Any]]:
    """The mappings a section's example holds, by how it holds them (core.params.param ``each``)."""
    if each == "[i]":
        return [v for v in value if isinstance(v, Mapping)] if isinstance(value, list) else []
    if each:
        return [v for v in value.values() if isinstance(v, Mapping)] if isinstance(value, Mapping) else []
    return [value] if isinstance(value, Mapping) else []


def _child_path(path: str, each: str) -> str:
    return path + each if each == "[i]" else (f"{path}.{each}" if each else path)


def _named(path: str, name: str) -> str:
    """``path`` with its last placeholder (``<name>``) replaced by ``name``."""
    return re.sub(r"<\w+>(?!.*<\w+>)", name, path)


def sections(
    cls: type = Protocol, path: str = "", doc: str = "", examples: list[Mapping[str, Any]] | None = None
) -> list[Section]:
    """The reference of ``cls`` at ``path``: its own keys, then each section it reads, depth first."""
    if examples is None:
        examples = [load_yaml(study)[0] for study in STUDIES]
    hints = get_type_hints(cls)
    rows: list[Row] = []
    below: list[Section] = []
    for f in declared(cls):
        m, key = f.metadata, f"{path}.{f.name}" if path else f.name
        if not m.get("doc"):
            raise ValueError(f"{cls.__name__}.{f.name} ({key}): no doc= in its param(); say in one line what it means")
        rows.append(Row(key, _type(hints[f.name], m), _default(f), m["unit"], _allowed(hints[f.name], m), m["doc"], ""))
        rows[-1] = rows[-1]._replace(example=_example(f.name, examples, f, key))
        if "section" in m:
            found = [ex[f.name] for ex in examples if isinstance(ex, Mapping) and f.name in ex]
            below += _section(m, _child_path(key, m.get("each", "")), [e for v in found for e in _inner(v, m["each"])])
    head = Section(path, doc, rows)
    return [head, *below] if rows else below


def _section(meta: Mapping[str, Any], path: str, examples: list[Mapping[str, Any]]) -> list[Section]:
    """The sections below a field read by its own reader, by its ``section``."""
    sec, doc = meta["section"], meta["doc"]
    if dataclasses.is_dataclass(sec) and isinstance(sec, type):
        return sections(sec, path, _class_doc(sec, doc), examples)
    if all(isinstance(v, tuple) for v in sec.values()):  # key -> (type, doc): a mapping of plain values
        rows = [
            Row(f"{path}.{k}", t, "required", "", "", d, _row_example(k, examples, path)) for k, (t, d) in sec.items()
        ]
        return [Section(path, doc, rows)]
    files = load_yaml(PARAMETERS)[0] or {}  # the study's parameter file: the examples its entries do not give
    out: list[Section] = []
    for name, cls in sec.items():  # one dataclass per name of the mapping around it (PARAMS)
        doc_of = _class_doc(cls, f"{doc}, for {name}")
        out += sections(cls, _named(path, name), doc_of, [*examples, files.get(name) or {}])
    return out


def _row_example(key: str, examples: list[Mapping[str, Any]], path: str) -> str:
    for ex in examples:
        if key in ex:
            return _yaml(ex[key])
    raise ValueError(f"{path}.{key}: no example in {STUDY.name}")


def _class_doc(cls: type, doc: str) -> str:
    first = (cls.__doc__ or "").strip().split("\n\n")[0]
    generated = first.startswith(cls.__name__ + "(")  # a dataclass without a docstring of its own
    return doc if generated or not first else f"{doc}. {' '.join(first.split()).replace('``', '`')}"


def _text(text: str) -> str:
    """Markdown of a text with `code` in it: < and > outside code are shown, not taken as HTML."""
    parts = re.split(r"(`[^`]*`)", text.replace("|", "\\|").replace("\n", " "))
    return "".join(p if p.startswith("`") else p.replace("<", "&lt;").replace(">", "&gt;") for p in parts)


WORDS = ("required", "see below", "{} (the defaults below)")  # what a default or example says in words


def _code(text: str) -> str:
    return f"`{text}`" if text and text not in WORDS else text


def render() -> str:
    """The text of docs/PROTOCOL.md."""
    out = ["# Protocol reference", "", INTRO]
    for sec in sections():
        title = f"`{sec.path}`" if sec.path else "The top level"
        out += [f"## {title}", ""]
        if sec.doc:
            out += [_text(sec.doc[0].upper() + sec.doc[1:] + ("" if sec.doc.endswith(".") else ".")), ""]
        out += ["| key | type | default | unit | allowed | description | example |", "|---|---|---|---|---|---|---|"]
        for r in sec.rows:
            cells = (_code(r.path), r.type, _code(r.default), r.unit, r.allowed, r.doc, _code(r.example))
            out.append("| " + " | ".join(_text(c) for c in cells) + " |")
        out.append("")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Write the reference, or with ``--check`` say whether the file is current (exit 1 if not)."""
    ap = argparse.ArgumentParser(prog="python -m experiment.study.reference", description=__doc__.split("\n\n")[0])
    ap.add_argument("file", nargs="?", default="docs/PROTOCOL.md", type=Path)
    ap.add_argument("--check", action="store_true", help="exit 1 if FILE differs from what the definitions generate")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        if not args.file.is_file() or args.file.read_text() != text:
            print(f"{args.file} is stale: run python -m experiment.study.reference {args.file}", file=sys.stderr)
            return 1
        print(f"{args.file} is current")
        return 0
    args.file.parent.mkdir(parents=True, exist_ok=True)
    args.file.write_text(text)
    print(args.file)
    return 0


if __name__ == "__main__":
    sys.exit(main())
