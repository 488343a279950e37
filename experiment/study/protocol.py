"""YAML → frozen, validated configuration, with errors that name file, line and key:
geometry, parameter files, and the study protocol (SPEC §8)."""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.algorithms import NAMES, PARAMS, parameters
from ..core.params import REQUIRED, ConfigError, Rule, Source, build, declared, obey, param, refused, walk
from ..core.scene import COLORS, Calibration, Geometry
from ..wire.messages import ITEM_TYPES, MAX_SCALE_STEPS, RIG_PATTERN
from ..wire.yamlfile import load_yaml
from .answer_table import ANSWER_ROW, read_answer_table
from .factors import Factor, read_factors
from .scenario import TEXT, Scenario, given_speed, read_scenarios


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
                f"{path}:{lines.get(unknown[0])}: {unknown[0]}: unknown algorithm; allowed: {', '.join(NAMES)}"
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
ONCE = Rule(
    lambda v, ctx: v not in ctx["ids"], lambda v, ctx: f"{v!r} is used twice", "unique in its questionnaire"
)  # ids: of the items before
ITEM_TYPE = refused(lambda v, ctx: isinstance(v, str) and v in ITEM_TYPES, f"allowed: {', '.join(ITEM_TYPES)}")
SAYS_COLOR = Rule(
    lambda v, ctx: not ctx["per_color"] or "{color}" in v,
    lambda v, ctx: "a per_color item must say {color} in its text",
    "with per_color, a text that says {color}",
)
SCALE = Rule(
    _scale_range,
    lambda lo, ctx: (
        f"min {lo!r}, max {ctx['max']!r} are not allowed; expected integers min < max, at most "
        f"{MAX_SCALE_STEPS} apart (the page shows one button per value)"
    ),
    f"for a scale item, integers min < max at most {MAX_SCALE_STEPS} apart",
)
CHOICE = Rule(
    _choice_options,
    lambda v, ctx: "a choice item needs a list of at least two options, or 'colors'",
    "for a choice item, a list of at least two texts, or colors (the study's colors)",
)
SCENARIOS = refused(
    _scenario_names,
    lambda ctx: f"expected distinct names of: {', '.join(ctx['scenario_names'])}",
    "a list of distinct names of the file's scenarios",
)
REPETITIONS = refused(lambda v, ctx: _integer(v) and 1 <= v <= 20, "expected an integer in [1, 20]")
QUESTIONNAIRE = refused(
    lambda v, ctx: v is None or (isinstance(v, str) and v in ctx["questionnaires"]),
    lambda ctx: f"defined questionnaires: {', '.join(ctx['questionnaires'])}",
    "an id of the file's questionnaires, or null",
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

    rate: float = param(90.0, lo=10.0, hi=1000.0, unit="Hz", doc="ticks per second of the decision loop")
    timeout: float = param(90.0, lo=1.0, hi=3600.0, unit="s", doc="a trial still running this long ends, flagged")
    end_delay: float = param(2.0, lo=0.0, hi=60.0, unit="s", doc="a trial ends this long after T_end")
    x_end: float = param(-30.0, lo=-1000.0, hi=0.0, unit="m", doc="a trial ends once x_veh is below this")
    tracker_timeout: float = param(
        0.1, lo=0.01, hi=10.0, unit="s", doc="the tracker is stale (watchdog) after this long without a sample"
    )
    joystick_timeout: float = param(
        0.5, lo=0.01, hi=10.0, unit="s", doc="the joystick is stale (watchdog) after this long without a sample"
    )
    on_recovery: str = param(
        "resume",
        choices=("resume", "hold", "abort"),
        doc="after a stale input: resume the trial, hold (keep braking) or abort it",
    )
    decision_delay: int = param(
        2,
        lo=0,
        hi=8,
        unit="ticks",
        doc="IAMPDM's decision takes effect this many ticks after the state it was made from, its solve "
        "running beside the loop's ticks, so no tick waits for it (0: within its tick, as the paper's "
        "Algorithm 1, whose slowest solves overrun the 11.1 ms tick)",
    )


def _options(value, key: str, source: Source, ctx: Mapping[str, Any]):
    return list(ctx["colors"]) if value == "colors" else value  # "colors": the study's, in its order


@dataclass(frozen=True, kw_only=True)
class Item:
    """One questionnaire item; ``per_color`` items are asked once per color ({color} expands)."""

    id: str = param(REQUIRED, rules=(TEXT, ONCE), doc="the item's name in the stored answers")
    type: str = param(
        REQUIRED, rules=(ITEM_TYPE,), doc="scale (one button per value), choice (one option) or text (free text)"
    )
    per_color: bool = param(False, doc="asked once per color, {color} in its text replaced by each")
    text: str = param(REQUIRED, rules=(TEXT, SAYS_COLOR), doc="the question as the participant's page shows it")
    # min and max are checked together, for a scale item
    min: int = param(0, rules=(SCALE,), doc="a scale item's lowest value")
    max: int = param(15, rules=(), doc="a scale item's highest value")
    options: tuple[str, ...] = param((), read=_options, rules=(CHOICE,), doc="a choice item's options")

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
        if not isinstance(it, dict):
            source.fail(k, f"allowed keys: {', '.join(keys)}")
        source.unknown(k, it, keys)
        items.append(Item(**walk(Item, it, k, source, {"ids": ids, "colors": ctx["colors"]})))
        ids.add(items[-1].id)
    return tuple(items)


@dataclass(frozen=True, kw_only=True)
class Questionnaire:
    id: str  # its key under questionnaires
    title: str = param("", rules=(TEXT,), doc="the heading the page shows; the id when omitted")
    items: tuple[Item, ...] = param(
        REQUIRED, read=_items, doc="the questions, in the order asked", section=Item, each="[i]"
    )


@dataclass(frozen=True)
class Block:
    scenarios: tuple[str, ...] = param(
        REQUIRED, rules=(SCENARIOS,), doc="the block's scenarios, their order counterbalanced across participants"
    )
    repetitions: int = param(3, rules=(REPETITIONS,), doc="trials per algorithm per scenario")
    questionnaire: str | None = param(None, rules=(QUESTIONNAIRE,), doc="asked after the block")


@dataclass(frozen=True)
class AlgorithmChoice:
    """What ``algorithms.<name>`` may give (``{}``: the algorithm's defaults)."""

    parameters: dict | None = param(None, doc="the parameters changed from their defaults", section=PARAMS)
    parameter_file: str | None = param(
        None,
        doc="instead of parameters: a file (path from the protocol's folder) of its keys, or a section per algorithm",
    )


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
        if not isinstance(spec, dict) or len(spec) > 1:
            source.fail(k, "expected {} or one of the keys parameters, parameter_file")
        source.unknown(k, spec, [f.name for f in declared(AlgorithmChoice)])
        if "parameter_file" in spec:
            given = obey((TEXT,), spec["parameter_file"], source.at(f"{k}.parameter_file"), ctx)
            pf = (Path(source.name).parent / given).resolve()
            if not pf.is_file():
                source.fail(f"{k}.parameter_file", f"no such file: {pf}")
            algorithms[name] = load_parameter_file(pf, name)
            ctx["parameter_files"].append(pf)  # a changed parameter file changes the study too
        else:
            algorithms[name] = parameters(name, spec.get("parameters"), f"{k}.parameters", source.lines, source.name)
        given = given_speed(name, spec, k, source, pf if "parameter_file" in spec else None)
        if given is not None:
            ctx["speeds"][name] = given
    colors = ctx["colors"]
    if len(algorithms) != len(colors):
        source.fail(key, f"{len(algorithms)} algorithms for {len(colors)} colors; each color hides one algorithm")
    return algorithms


def _questionnaires(value, key: str, source: Source, ctx: Mapping[str, Any]) -> dict[str, Questionnaire]:
    qs = value or {}
    if not isinstance(qs, dict):
        source.fail(key, "expected a mapping of questionnaire ids to {title, items}")
    keys = [f.name for f in declared(Questionnaire)]
    out = {}
    for qid, q in qs.items():
        k = f"{key}.{qid}"
        if not isinstance(q, dict):
            source.fail(k, "expected {title: text, items: [...]}")
        source.unknown(k, q, keys)
        if not isinstance(q.get("items"), list):
            source.fail(f"{k}.items", "expected a list of items" if "items" in q else "missing key 'items'")
        got = walk(Questionnaire, q, k, source, {"colors": ctx["colors"]}, defaults={"title": str(qid)})
        out[qid] = Questionnaire(id=qid, **got)
    return out


def _blocks(value, key: str, source: Source, ctx: Mapping[str, Any]) -> tuple[Block, ...]:
    if not isinstance(value, list) or not value:
        source.fail(key, "expected a list of blocks")
    allowed = [f.name for f in declared(Block)]
    names = tuple(n for n, sc in ctx["scenarios"].items() if not sc.levels)  # conditions come of the factors
    defined = {"scenario_names": names, "questionnaires": ctx["questionnaires"]}
    blocks = []
    for i, b in enumerate(value):
        k = f"{key}[{i}]"
        if not isinstance(b, dict):
            source.fail(k, f"allowed keys: {', '.join(allowed)}")
        source.unknown(k, b, allowed)
        blocks.append(Block(**walk(Block, b, k, source, defined)))
    return tuple(blocks)


def _section(cls: type):
    """A part the file may omit (None: its defaults), built from its parameters (core.params.build)."""
    return lambda value, key, source, ctx: build(cls, value, key, source.lines, source.name)


@dataclass(frozen=True, kw_only=True)
class Protocol:
    """A study, frozen and validated; ``text`` and ``sha256`` are what was loaded. The
    fields a file gives, in the order they are read: the first error is reported."""

    study: str = param(REQUIRED, rules=(TEXT,), doc="the study's short name, stored with every participant")
    seed: int = param(0, rules=(SEED,), doc="with the participant's index, fixes every plan")
    colors: tuple[str, ...] = param(
        COLORS, rules=(THREE_COLORS,), doc="the vehicle's colors, each hiding one algorithm; their order as shown"
    )
    title: str = param("", rules=(TEXT,), doc="the study's full name; the study's short name when omitted")
    rig: str = param("lab", rules=(RIG,), doc="the lab rig, the <rig> of every Zenoh key hil/<rig>/...")
    ehmi: bool = param(False, doc="the vehicle shows its light strip (core.ehmi), unless a scenario says otherwise")
    geometry: Geometry = param(
        None,
        read=_section(Geometry),
        doc="the street, its zones and where a trial starts, as distances to the conflict point",
        section=Geometry,
    )
    calibration: Calibration = param(
        None,
        read=_section(Calibration),
        doc="the tracker's room frame to the scene; measure it per rig (experiment calibrate tracker)",
        section=Calibration,
    )
    timing: Timing = param(
        None, read=_section(Timing), doc="when a trial ends, and when an input counts as stale", section=Timing
    )
    algorithms: dict = param(  # name -> parameter set (frozen dataclass)
        REQUIRED,
        read=_algorithms,
        doc="the algorithms compared, one per color, each with its parameters",
        section=AlgorithmChoice,
        each="<name>",
        names=NAMES,
    )
    factors: dict = param(  # name -> Factor
        None,
        read=read_factors,
        doc="conditions besides the algorithm: each level changes every scenario",
        section=Factor,
        each="<name>",
    )
    scenarios: dict = param(  # name -> Scenario
        REQUIRED,
        read=read_scenarios,
        doc="the scenarios blocks may use",
        section=Scenario,
        each="<name>",
    )
    questionnaires: dict = param(  # id -> Questionnaire
        None,
        read=_questionnaires,
        doc="questionnaires, by id, asked after blocks or at the end",
        section=Questionnaire,
        each="<id>",
    )
    blocks: tuple[Block, ...] = param(
        REQUIRED, read=_blocks, doc="the blocks of trials, in the order run", section=Block, each="[i]"
    )
    final_questionnaire: str | None = param(None, rules=(QUESTIONNAIRE,), doc="asked after the last block")
    answer_table: tuple[tuple[int, int, str], ...] = param(
        (), read=read_answer_table, doc="labels of scale values, shown beside a scale", section=ANSWER_ROW, each="[i]"
    )
    text: str = ""
    sha256: str = ""
    path: str = ""

    @property
    def n_trials(self) -> int:
        within = 1
        for f in self.factors.values():
            within *= len(f.levels) if f.assign == "within" else 1
        return sum(len(b.scenarios) * within * b.repetitions * len(self.algorithms) for b in self.blocks)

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
    source.unknown("", data, sorted(f.name for f in declared(Protocol)))
    for f in declared(Protocol):
        if f.default is REQUIRED and f.name not in data:
            source.fail(f.name, f"missing key '{f.name}'")
    files: list[Path] = []
    outer = {"parameter_files": files, "speeds": {}}
    got = walk(Protocol, data, "", source, outer, defaults={"title": data["study"]})
    raw = path.read_bytes()
    digest = hashlib.sha256(raw)
    for pf in sorted(set(files)):
        digest.update(pf.read_bytes())
    return Protocol(**got, text=raw.decode("utf-8"), sha256=digest.hexdigest(), path=str(path.resolve()))
