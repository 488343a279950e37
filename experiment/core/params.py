"""Typed, frozen parameter sets built from plain mappings (YAML) with errors that name
the source, the key and what is allowed."""

from __future__ import annotations

import dataclasses
import math
from collections import ChainMap
from collections.abc import Callable, Iterable, Mapping
from typing import Any, NamedTuple, NoReturn, TypeVar, get_origin, get_type_hints

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


REQUIRED: Any = dataclasses.MISSING  # a param() without a default


class Rule(NamedTuple):
    """A test of a setting, and what to say when it fails. Both see the value and ``ctx``:
    the values of its mapping (those checked before it as checked), then what the file
    defined before the mapping (see :func:`walk`)."""

    test: Callable[[Any, Mapping[str, Any]], bool]
    says: Callable[[Any, Mapping[str, Any]], str]
    allows: str = ""  # what passes, for the protocol reference (study.reference)


def refused(
    test: Callable[[Any, Mapping[str, Any]], bool], expected: str | Callable[..., str], allows: str = ""
) -> Rule:
    """A rule whose failure says ``<value> is not allowed; <expected>`` (``expected(ctx)``
    when it names what the file defined); ``allows`` defaults to a text ``expected``."""

    def says(value: Any, ctx: Mapping[str, Any]) -> str:
        return f"{value!r} is not allowed; {expected(ctx) if callable(expected) else expected}"

    return Rule(test, says, allows or ("" if callable(expected) else expected.removeprefix("expected ")))


def param(
    default: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple[str, ...] | None = None,
    unit: str = "",
    rules: tuple[Rule, ...] | None = None,
    read: Callable[[Any, str, Source, Mapping[str, Any]], Any] | None = None,
    doc: str = "",
    section: Any = None,
    each: str = "",
    names: tuple[str, ...] | None = None,
) -> Any:
    """A dataclass field with its allowed range or choices, for :func:`build`.

    For :func:`walk`, ``rules`` replace the checks of type, range and choices (``()``: no
    check), and ``read`` reads a section of its own: ``read(value, key, source, ctx)``.

    For the protocol reference (study.reference), which descends where ``read`` reads:
    ``doc``, one line on what the key means; ``section``, what the section holds — a
    dataclass (its params are the keys), a mapping of names to dataclasses (one per name
    of the mapping above it) or of keys to their docs; ``each``, "" for one such mapping,
    "[i]" for a list of them, or a placeholder such as "<id>" for a mapping of names to
    them, whose allowed ``names`` are listed when fixed."""
    meta: dict[str, Any] = {"lo": lo, "hi": hi, "choices": choices, "unit": unit, "doc": doc}
    if rules is not None:
        meta["rules"] = rules
    if read is not None:
        meta["read"] = read
    if section is not None:
        meta |= {"section": section, "each": each, "names": names}
    return dataclasses.field(default=default, metadata=meta)


def declared(cls: type) -> list[dataclasses.Field[Any]]:
    """The fields of the dataclass ``cls`` declared with :func:`param`, in their order."""
    return [f for f in dataclasses.fields(cls) if "lo" in f.metadata]


def allowed(f: dataclasses.Field[Any]) -> str:
    """Human-readable description of what a field accepts."""
    m = f.metadata
    if m.get("choices"):
        return "one of " + ", ".join(m["choices"])
    lo, hi, unit = m.get("lo"), m.get("hi"), m.get("unit") or ""
    rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
    return f"a number in {rng}{(' ' + unit) if unit else ''}"


def build(
    cls: type[T], data: Mapping[str, Any] | None, where: str, lines: Mapping[str, int] | None = None, source: str = ""
) -> T:
    """Build the frozen dataclass ``cls`` from ``data``, defaults for what is omitted.

    ``where`` is the key path of ``data``; with ``source`` (a file) and ``lines`` (line
    numbers by key path, from :func:`experiment.wire.yamlfile.load_yaml`) every error
    starts with ``file:line:``.
    """
    return cls(**checked(cls, data, where, lines, source))


def checked(
    cls: type,
    data: Mapping[str, Any] | None,
    where: str,
    lines: Mapping[str, int] | None = None,
    source: str = "",
    params_only: bool = False,
) -> dict[str, Any]:
    """The values of ``data`` checked against the fields of the dataclass ``cls`` (with
    ``params_only``, only those declared with :func:`param`), for :func:`build` or for
    a class that holds more than plain values."""

    def key_of(k: str) -> str:
        return f"{where}.{k}" if where else k

    def at(key: str) -> str:
        line = line_of(lines or {}, key)
        return f"{source}:{line}: {key}" if source and line else (f"{source}: {key}" if source else key)

    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise ConfigError(f"{at(where)}: expected a mapping of parameters, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if not params_only or "lo" in f.metadata}
    hints = get_type_hints(cls)
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ConfigError(f"{at(key_of(unknown[0]))}: unknown key '{unknown[0]}'; allowed keys: {', '.join(fields)}")
    return {name: _check(value, hints[name], fields[name], at(key_of(name))) for name, value in data.items()}


Range = tuple[float, float]  # [lo, hi] a value is drawn from (a number: that value)


def _check(value: Any, hint: Any, f: dataclasses.Field[Any], where: str) -> Any:
    m = f.metadata
    if hint in (Range, Range | None):
        return None if value is None and hint != Range else _range(value, f, where)
    if hint is str or m.get("choices"):
        if not isinstance(value, str) or (m.get("choices") and value not in m["choices"]):
            raise ConfigError(f"{where}: {value!r} is not allowed; expected {allowed(f)}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: {value!r} is not allowed; expected true or false")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: {value!r} is not allowed; expected {allowed(f)}")
    if hint is int:
        if value != int(value):
            raise ConfigError(f"{where}: {value!r} is not allowed; expected an integer")
        value = int(value)
    else:
        value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{where}: {value!r} is not allowed; expected {allowed(f)}")
    lo, hi = m.get("lo"), m.get("hi")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(f"{where}: {value!r} is out of range; expected {allowed(f)}")
    return value


def _range(value: Any, f: dataclasses.Field[Any], where: str) -> Range:
    """A range ``[lo, hi]`` of numbers (a number ``v`` for ``[v, v]``), each in the field's bounds."""
    pair = list(value) if isinstance(value, (list, tuple)) else [value, value]
    expected = f"expected a number or a range [lo, hi] of numbers in {allowed(f).removeprefix('a number in ')}"
    if len(pair) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in pair):
        raise ConfigError(f"{where}: {value!r} is not allowed; {expected}")
    lo, hi = float(pair[0]), float(pair[1])
    b_lo, b_hi = f.metadata.get("lo"), f.metadata.get("hi")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ConfigError(f"{where}: {value!r} is not allowed; {expected}, lo <= hi")
    if (b_lo is not None and lo < b_lo) or (b_hi is not None and hi > b_hi):
        raise ConfigError(f"{where}: {value!r} is out of range; {expected}")
    return (lo, hi)


def line_of(lines: Mapping[str, int], key: str) -> int | None:
    """The line of ``key``, else of the nearest key path around it (``a.b[2].c`` → ``a.b[2]``
    → ``a.b`` → ``a``): where a missing key would go."""
    while key:
        if lines.get(key):
            return lines[key]
        key = key[: max(key.rfind("."), key.rfind("["), 0)]
    return None


class Source(NamedTuple):
    """A file being read: its name and the line of every key path (wire.yamlfile.load_yaml)."""

    name: str
    lines: Mapping[str, int]

    def at(self, key: str) -> str:
        """``file:line: key``; for a key the file does not give, the line of the nearest
        key around it that it gives (``file: key`` if none)."""
        line = line_of(self.lines, key)
        return f"{self.name}:{line}: {key}" if line else f"{self.name}: {key}"

    def unknown(self, key: str, data: Mapping[str, Any], allowed: Iterable[str]) -> None:
        """Fails on the first key of ``data`` (the mapping at ``key``) not in ``allowed``."""
        allowed = list(allowed)
        for k in data:
            if k not in allowed:
                self.fail(f"{key}.{k}" if key else str(k), f"unknown key '{k}'; allowed keys: {', '.join(allowed)}")

    def fail(self, key: str, msg: str) -> NoReturn:
        raise ConfigError(f"{self.at(key)}: {msg}")


def obey(rules: tuple[Rule, ...], value: Any, where: str, ctx: Mapping[str, Any]) -> Any:
    """``value`` if it passes every rule, in order; else the first failure's ConfigError."""
    for rule in rules:
        if not rule.test(value, ctx):
            raise ConfigError(f"{where}: {rule.says(value, ctx)}")
    return value


def walk(
    cls: type,
    data: Mapping[str, Any],
    key: str,
    source: Source,
    outer: Mapping[str, Any] | None = None,
    defaults: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The :func:`param` fields of ``cls`` read from the mapping ``data`` at ``key``, in the
    order they are declared (the order of the checks, so of the errors): each value, or its
    default (from ``defaults``, else the field's, else None), through the field's ``read``
    and ``rules`` (else the checks of :func:`build`); a tuple field's value made a tuple.

    The ``ctx`` of rules and reads: the values checked so far, then the mapping's, then
    ``outer`` (what the file defined before the mapping). Unknown keys are the caller's."""
    fields, hints = declared(cls), get_type_hints(cls)
    given = dict(defaults or {})
    raw = {f.name: data.get(f.name, given.get(f.name, None if f.default is REQUIRED else f.default)) for f in fields}
    out: dict[str, Any] = {}
    ctx = ChainMap(out, raw, dict(outer or {}))
    for f in fields:
        k, m = f"{key}.{f.name}" if key else f.name, f.metadata
        if f.default is REQUIRED and f.name not in data and f.name not in given:
            source.fail(k, f"missing key '{f.name}'")
        value = m["read"](raw[f.name], k, source, ctx) if "read" in m else raw[f.name]
        if "rules" in m:
            value = obey(m["rules"], value, source.at(k), ctx)
        elif "read" not in m:
            value = _check(value, hints[f.name], f, source.at(k))
        out[f.name] = tuple(value) if get_origin(hints[f.name]) is tuple else value  # settings are frozen
    return out


def key_values(items: list[str] | None, flag: str, parse: bool = True) -> dict[str, Any]:
    """KEY=VALUE options as a mapping; values read as YAML scalars (numbers, true/false)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"{flag} {item!r}: expected KEY=VALUE")
        if not parse:
            out[key.strip()] = value.strip()
            continue
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise ConfigError(
                f"{flag} {item!r}: the value is not a number, true/false or text YAML can read "
                f"({getattr(e, 'problem', None) or e}); quote a text that starts with [, {{, &, * or !"
            ) from e
    return out
