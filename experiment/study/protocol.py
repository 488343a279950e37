"""YAML → frozen, validated configuration, with errors that name file, line and key:
geometry, parameter files, and the study protocol (SPEC §8)."""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.algorithms import NAMES, parameters
from ..core.params import REQUIRED, ConfigError, Rule, Source, build, checked, declared, obey, param, refused, walk
from ..core.scene import COLORS, Calibration, Geometry
from ..core.script import SCENARIO_NAME, SCRIPTS, Script
from ..wire.messages import ITEM_TYPES, MAX_SCALE_STEPS, RIG_PATTERN
from ..wire.yamlfile import load_yaml


def load_geometry(path: Path) -> Geometry:
    """The ``geometry`` section of a protocol file (SPEC defaults for what it omits)."""
    data, lines = load_yaml(path)
    if data is not None and not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return build(Geometry, (data or {}).get("geometry"), "geometry", lines, str(path))


def load_parameter_file(path: Path, algorithm: str, required: bool = True) -> Any:
    """An algorithm's parameter set from YAML: either its keys at the top level, or a
    mapping ``{algorithm: {...}}`` of which this algorithm's entry is taken. A file of
    sections without this algorithm's is an error when ``required`` (a protocol's
    ``parameter_file``, bench), its defaults otherwise (demo and tune, which take a file
    for whichever algorithms it has)."""
    data, lines = load_yaml(path)
    data = data or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    if any(k in NAMES for k in data):
        unknown = [k for k in data if k not in NAMES]
        if unknown:
            raise ConfigError(
                f"{path}:{lines.get(unknown[0])}: unknown algorithm '{unknown[0]}'; allowed: {', '.join(NAMES)}"
            )
        if required and algorithm not in data:
            raise ConfigError(
                f"{path}: has parameters for {', '.join(map(str, data))} but none for {algorithm}; "
                f"add an '{algorithm}:' section (protocols/parameters.yaml lists every key)"
            )
        return parameters(algorithm, data.get(algorithm), algorithm, lines, str(path))
    return parameters(algorithm, data, "", lines, str(path))


# -- the study protocol (SPEC §8) ------------------------------------------------------------
# Each part of a protocol is a frozen dataclass whose fields declare what the file may give:
# their defaults and the rules a value must pass, in the order they are checked. load_protocol
# walks them (core.params.walk); a rule sees what was read before it, as the names it refers to.

PROTOCOLS = Path(__file__).resolve().parents[2] / "protocols"  # the repository's study protocols


def _integer(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)  # YAML's true is not 1


def _is_text(v, ctx) -> bool:
    return isinstance(v, str) and bool(v.strip())


def _scale_range(lo, ctx) -> bool:
    hi = ctx["max"]
    return ctx["type"] != "scale" or (_integer(lo) and _integer(hi) and lo < hi and hi - lo <= MAX_SCALE_STEPS)


def _choice_options(v, ctx) -> bool:
    return ctx["type"] != "choice" or (isinstance(v, list) and len(v) >= 2 and all(isinstance(o, str) for o in v))


def _scenario_names(v, ctx) -> bool:
    names = ctx["scenario_names"]
    return (
        isinstance(v, list) and bool(v) and all(isinstance(n, str) and n in names for n in v) and len(set(v)) == len(v)
    )


# The rules, by what they ask of a value (ctx: what was read before it; core.params.Rule).
TEXT = refused(_is_text, "expected a non-empty text")
ONCE = Rule(lambda v, ctx: v not in ctx["ids"], lambda v, ctx: f"{v!r} is used twice")  # ids: of the items before
ITEM_TYPE = refused(lambda v, ctx: isinstance(v, str) and v in ITEM_TYPES, f"allowed: {', '.join(ITEM_TYPES)}")
SAYS_COLOR = Rule(
    lambda v, ctx: not ctx["per_color"] or "{color}" in v,
    lambda v, ctx: "a per_color item must say {color} in its text",
)
SCALE = Rule(
    _scale_range,
    lambda lo, ctx: (
        f"min {lo!r}, max {ctx['max']!r} are not allowed; expected integers min < max, at most "
        f"{MAX_SCALE_STEPS} apart (the page shows one button per value)"
    ),
)
CHOICE = Rule(_choice_options, lambda v, ctx: "a choice item needs a list of at least two options, or 'colors'")
SCENARIOS = refused(_scenario_names, lambda ctx: f"expected distinct names of: {', '.join(ctx['scenario_names'])}")
REPETITIONS = refused(lambda v, ctx: _integer(v) and 1 <= v <= 20, "expected an integer in [1, 20]")
QUESTIONNAIRE = refused(
    lambda v, ctx: v is None or (isinstance(v, str) and v in ctx["questionnaires"]),
    lambda ctx: f"defined questionnaires: {', '.join(ctx['questionnaires'])}",
)
SEED = refused(lambda v, ctx: _integer(v) and v >= 0, "expected a non-negative integer")
THREE_COLORS = refused(
    lambda v, ctx: isinstance(v, (list, tuple)) and sorted(map(str, v)) == sorted(COLORS),
    f"expected a list of the three colors {', '.join(COLORS)}",
)
RIG = refused(
    lambda v, ctx: isinstance(v, str) and bool(RIG_PATTERN.match(v)),
    "expected a name of 1-32 letters, digits, '_' or '-' (keys hil/<rig>/...)",
)


@dataclass(frozen=True)
class Timing:
    """Trial timing and the watchdog (SPEC §2, issue #3 defaults)."""

    rate: float = param(90.0, lo=10.0, hi=1000.0, unit="Hz")
    timeout: float = param(90.0, lo=1.0, hi=3600.0, unit="s")
    end_delay: float = param(2.0, lo=0.0, hi=60.0, unit="s")
    x_end: float = param(-30.0, lo=-1000.0, hi=0.0, unit="m")
    tracker_timeout: float = param(0.1, lo=0.01, hi=10.0, unit="s")
    joystick_timeout: float = param(0.5, lo=0.01, hi=10.0, unit="s")
    on_recovery: str = param("resume", choices=("resume", "hold", "abort"))


def _options(value, key: str, source: Source, ctx: Mapping[str, Any]):
    return list(ctx["colors"]) if value == "colors" else value  # "colors": the study's, in its order


@dataclass(frozen=True, kw_only=True)
class Item:
    """One questionnaire item; ``per_color`` items are asked once per color ({color} expands)."""

    id: str = param(REQUIRED, rules=(TEXT, ONCE))
    type: str = param(REQUIRED, rules=(ITEM_TYPE,))
    per_color: bool = param(False)
    text: str = param(REQUIRED, rules=(TEXT, SAYS_COLOR))
    min: int = param(0, rules=(SCALE,))  # min and max are checked together, for a scale item
    max: int = param(15, rules=())
    options: tuple[str, ...] = param((), read=_options, rules=(CHOICE,))  # for choice items

    def texts(self, colors: tuple[str, ...]) -> list[tuple[str, str]]:
        """(color, text) pairs as asked; color is "" for an item not asked per color."""
        if self.per_color:
            return [(c, self.text.replace("{color}", c)) for c in colors]
        return [("", self.text)]


def _items(value: list, key: str, source: Source, ctx: Mapping[str, Any]) -> tuple[Item, ...]:
    keys = [f.name for f in declared(Item)]
    items: list[Item] = []
    ids: set[str] = set()
    for i, it in enumerate(value):
        k = f"{key}[{i}]"
        if not isinstance(it, dict) or set(it) - set(keys):
            source.fail(k, f"allowed keys: {', '.join(sorted(keys))}")
        items.append(Item(**walk(Item, it, k, source, {"ids": ids, "colors": ctx["colors"]})))
        ids.add(items[-1].id)
    return tuple(items)


@dataclass(frozen=True, kw_only=True)
class Questionnaire:
    id: str  # its key under questionnaires
    title: str = param("", rules=(TEXT,))  # the id when omitted
    items: tuple[Item, ...] = param(REQUIRED, read=_items)


@dataclass(frozen=True)
class Vehicle:
    """The vehicle under test at a scenario's start; what it leaves out is the protocol's geometry."""

    distance: float | None = param(None, lo=5.0, hi=1000.0, unit="m")  # x_veh at the start (geometry.veh_start)
    speed: float | None = param(None, lo=0.0, hi=40.0, unit="m/s")  # at the start (geometry.v_start)
    cruise: float | None = param(None, lo=0.0, hi=40.0, unit="m/s")  # the algorithms' reference speed (: speed)


def _vehicle(value, key: str, source: Source, ctx: Mapping[str, Any]) -> Vehicle:
    return build(Vehicle, value, key, source.lines, source.name)


def _geometry_changes(value, key: str, source: Source, ctx: Mapping[str, Any]) -> dict[str, Any]:
    """The keys of the protocol's geometry this scenario changes, checked."""
    return checked(Geometry, value, key, source.lines, source.name)


def _person(value, key: str, source: Source, ctx: Mapping[str, Any]) -> Script | None:
    """The simulated person's script; left out, the paper's for a scenario of its names."""
    if value is None:
        return SCRIPTS.get(ctx["name"])
    try:
        return build(Script, value, key, source.lines, source.name)
    except ValueError as e:
        if isinstance(e, ConfigError):
            raise
        source.fail(f"{key}.{str(e).partition(':')[0]}", str(e).partition(": ")[2])


BOOL_OR_NONE = refused(lambda v, ctx: v is None or isinstance(v, bool), "expected true or false")


@dataclass(frozen=True)
class Scenario:
    """A scenario: what the participant is told, the street and the vehicle's start, the
    eHMI, and what a simulated person does (core.script). What it leaves out is the
    protocol's: :meth:`Protocol.street` and :meth:`Protocol.parameters` resolve it."""

    instruction: str = param(REQUIRED, rules=(TEXT,))
    vehicle: Vehicle = param(None, read=_vehicle)
    geometry: dict = param(None, read=_geometry_changes)  # any key of the protocol's geometry
    ehmi: bool | None = param(None, rules=(BOOL_OR_NONE,))  # the light strip (the protocol's ehmi)
    person: Script | None = param(None, read=_person)  # the simulated person's script

    def street(self, geometry: Geometry, ehmi: bool) -> tuple[Geometry, bool, float]:
        """This scenario's geometry (the vehicle's start in it), eHMI and cruising speed, in a
        protocol of ``geometry`` and ``ehmi``: the one source of the vehicle's speed."""
        v = self.vehicle
        start = {"veh_start": v.distance, "v_start": v.speed}
        changes = {**self.geometry, **{f: x for f, x in start.items() if x is not None}}
        g = dataclasses.replace(geometry, **changes)
        return g, ehmi if self.ehmi is None else self.ehmi, g.v_start if v.cruise is None else v.cruise


@dataclass(frozen=True)
class Block:
    scenarios: tuple[str, ...] = param(REQUIRED, rules=(SCENARIOS,))
    repetitions: int = param(3, rules=(REPETITIONS,))  # trials per algorithm per scenario
    questionnaire: str | None = param(None, rules=(QUESTIONNAIRE,))  # asked after the block


def _algorithms(value, key: str, source: Source, ctx: Mapping[str, Any]) -> dict:
    """name -> parameter set, each from its ``parameters`` or its ``parameter_file``."""
    if not isinstance(value, dict) or not value:
        source.fail(key, "expected a mapping of algorithm names to their settings")
    algorithms = {}
    for name, spec in value.items():
        k = f"{key}.{name}"
        if name not in NAMES:
            source.fail(k, f"unknown algorithm; allowed: {', '.join(NAMES)}")
        spec = spec or {}
        if not isinstance(spec, dict) or set(spec) - {"parameters", "parameter_file"} or len(spec) > 1:
            source.fail(k, "expected {} or one of the keys parameters, parameter_file")
        if "parameter_file" in spec:
            given = obey((TEXT,), spec["parameter_file"], source.at(f"{k}.parameter_file"), ctx)
            pf = (Path(source.name).parent / given).resolve()
            if not pf.is_file():
                source.fail(f"{k}.parameter_file", f"no such file: {pf}")
            algorithms[name] = load_parameter_file(pf, name)
            ctx["parameter_files"].append(pf)  # a changed parameter file changes the study too
        else:
            algorithms[name] = parameters(name, spec.get("parameters"), f"{k}.parameters", source.lines, source.name)
        given = _given_speed(name, spec, k, source, pf if "parameter_file" in spec else None)
        if given is not None:
            ctx["speeds"][name] = given
    colors = ctx["colors"]
    if len(algorithms) != len(colors):
        source.fail(key, f"{len(algorithms)} algorithms for {len(colors)} colors; each color hides one algorithm")
    return algorithms


def _scenarios(value, key: str, source: Source, ctx: Mapping[str, Any]) -> dict[str, Scenario]:
    """name -> Scenario, each resolved against the protocol's geometry, eHMI and algorithms."""
    if not isinstance(value, dict) or not value:
        source.fail(key, "expected a mapping of scenario names to {instruction: ...}")
    allowed = [f.name for f in declared(Scenario)]
    scenarios = {}
    for name, spec in value.items():
        k = f"{key}.{name}"
        if not isinstance(name, str) or not SCENARIO_NAME.match(name):
            source.fail(k, "a scenario's name is 1-32 letters, digits, _ or -, starting with a letter")
        if not isinstance(spec, dict):
            source.fail(k, f"expected a mapping with the keys {', '.join(allowed)}")
        for sub in spec:
            if sub not in allowed:
                source.fail(f"{k}.{sub}", f"unknown key '{sub}'; allowed keys: {', '.join(allowed)}")
        scenarios[name] = sc = Scenario(**walk(Scenario, spec, k, source, {"name": name}))
        cruise = sc.street(ctx["geometry"], ctx["ehmi"])[2]
        _same_speed(cruise, k, "cruise" if sc.vehicle.cruise is not None else "speed", source, ctx)
    return scenarios


def _same_speed(cruise: float, k: str, given: str, source: Source, ctx: Mapping[str, Any]) -> None:
    """An algorithm whose parameters give its reference speed must hold the scenario's."""
    for name, (v_ref, at) in ctx["speeds"].items():
        if v_ref != cruise:
            where = f"{k}.vehicle.{given}"
            source.fail(
                where if where in source.lines else "geometry.v_start",
                f"the vehicle's cruising speed {cruise:g} m/s disagrees with {name}'s v_ref_veh {v_ref:g} m/s "
                f"({at}); leave v_ref_veh out and the algorithms follow the vehicle, or give {k}.vehicle.cruise",
            )


def _given_speed(name: str, spec: Mapping[str, Any], k: str, source: Source, pf: Path | None) -> tuple | None:
    """(v_ref_veh, where) when an algorithm's parameters give its reference speed."""
    if pf is None:
        given = spec.get("parameters") or {}
        return (float(given["v_ref_veh"]), source.at(f"{k}.parameters.v_ref_veh")) if "v_ref_veh" in given else None
    data, lines = load_yaml(pf)
    keyed = any(n in NAMES for n in data)
    section, path = (data.get(name) or {}, f"{name}.v_ref_veh") if keyed else (data, "v_ref_veh")
    return (float(section["v_ref_veh"]), f"{pf.name}:{lines.get(path)}: {path}") if "v_ref_veh" in section else None


def _questionnaires(value, key: str, source: Source, ctx: Mapping[str, Any]) -> dict[str, Questionnaire]:
    qs = value or {}
    if not isinstance(qs, dict):
        source.fail(key, "expected a mapping of questionnaire ids to {title, items}")
    keys = {f.name for f in declared(Questionnaire)}
    out = {}
    for qid, q in qs.items():
        k = f"{key}.{qid}"
        if not isinstance(q, dict) or set(q) - keys or not isinstance(q.get("items"), list):
            source.fail(k, "expected {title: text, items: [...]}")
        got = walk(Questionnaire, q, k, source, {"colors": ctx["colors"]}, defaults={"title": str(qid)})
        out[qid] = Questionnaire(id=qid, **got)
    return out


def _blocks(value, key: str, source: Source, ctx: Mapping[str, Any]) -> tuple[Block, ...]:
    if not isinstance(value, list) or not value:
        source.fail(key, "expected a list of blocks")
    allowed = [f.name for f in declared(Block)]
    defined = {"scenario_names": tuple(ctx["scenarios"]), "questionnaires": ctx["questionnaires"]}
    blocks = []
    for i, b in enumerate(value):
        k = f"{key}[{i}]"
        if not isinstance(b, dict):
            source.fail(k, f"allowed keys: {', '.join(allowed)}")
        for name in b:
            if name not in allowed:
                source.fail(f"{k}.{name}", f"unknown key '{name}'; allowed keys: {', '.join(allowed)}")
        blocks.append(Block(**walk(Block, b, k, source, defined)))
    return tuple(blocks)


def _is_row(row) -> bool:
    return (
        isinstance(row, dict)
        and set(row) == {"from", "to", "label"}
        and _integer(row["from"])
        and _integer(row["to"])
        and row["from"] <= row["to"]
        and isinstance(row["label"], str)
    )


def _answer_table(value, key: str, source: Source, ctx: Mapping[str, Any]) -> tuple[tuple[int, int, str], ...]:
    rows = value or []
    if not isinstance(rows, list):
        source.fail(key, f"{rows!r} is not allowed; expected a list of {{from: int, to: int, label: text}}")
    for i, row in enumerate(rows):
        if not _is_row(row):
            source.fail(f"{key}[{i}]", "expected {from: int, to: int, label: text} with from <= to")
    return tuple((row["from"], row["to"], row["label"]) for row in rows)


def _section(cls: type):
    """A part the file may omit (None: its defaults), built from its parameters (core.params.build)."""
    return lambda value, key, source, ctx: build(cls, value, key, source.lines, source.name)


@dataclass(frozen=True, kw_only=True)
class Protocol:
    """A study, frozen and validated; ``text`` and ``sha256`` are what was loaded. The
    fields a file gives, in the order they are read: the first error is reported."""

    study: str = param(REQUIRED, rules=(TEXT,))
    seed: int = param(0, rules=(SEED,))
    colors: tuple[str, ...] = param(COLORS, rules=(THREE_COLORS,))
    title: str = param("", rules=(TEXT,))  # the study's name when omitted
    rig: str = param("lab", rules=(RIG,))
    ehmi: bool = param(False)  # the vehicle shows its light strip (core.ehmi), unless a scenario says otherwise
    geometry: Geometry = param(None, read=_section(Geometry))  # the street; a scenario may change any key
    calibration: Calibration = param(None, read=_section(Calibration))
    timing: Timing = param(None, read=_section(Timing))
    algorithms: dict = param(REQUIRED, read=_algorithms)  # name -> parameter set (frozen dataclass)
    scenarios: dict = param(REQUIRED, read=_scenarios)  # name -> Scenario
    questionnaires: dict = param(None, read=_questionnaires)  # id -> Questionnaire
    blocks: tuple[Block, ...] = param(REQUIRED, read=_blocks)
    final_questionnaire: str | None = param(None, rules=(QUESTIONNAIRE,))
    answer_table: tuple[tuple[int, int, str], ...] = param((), read=_answer_table)
    text: str = ""
    sha256: str = ""
    path: str = ""

    @property
    def n_trials(self) -> int:
        return sum(len(b.scenarios) * b.repetitions * len(self.algorithms) for b in self.blocks)

    def street(self, scenario: str) -> tuple[Geometry, bool, float]:
        """The geometry, eHMI and cruising speed of ``scenario``'s trials."""
        return self.scenarios[scenario].street(self.geometry, self.ehmi)

    def parameters(self, algorithm: str, scenario: str) -> Any:
        """``algorithm``'s parameter set in ``scenario``: its reference speed the scenario's cruise."""
        return dataclasses.replace(self.algorithms[algorithm], v_ref_veh=self.street(scenario)[2])


def load_protocol(path: Path) -> Protocol:
    """Read and validate a study protocol; every error names file, line, key and what is allowed."""
    path = Path(path)
    data, lines = load_yaml(path)
    source = Source(str(path), lines)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    known = sorted(f.name for f in declared(Protocol))
    for k in data:
        if k not in known:
            source.fail(k, f"unknown key; allowed keys: {', '.join(known)}")
    for f in declared(Protocol):
        if f.default is REQUIRED and f.name not in data:
            raise ConfigError(f"{path}: missing key '{f.name}'")
    files: list[Path] = []
    outer = {"parameter_files": files, "speeds": {}}
    got = walk(Protocol, data, "", source, outer, defaults={"title": data["study"]})
    raw = path.read_bytes()
    digest = hashlib.sha256(raw)
    for pf in sorted(set(files)):
        digest.update(pf.read_bytes())
    return Protocol(**got, text=raw.decode("utf-8"), sha256=digest.hexdigest(), path=str(path.resolve()))
