"""YAML → frozen, validated configuration, with errors that name file, line and key:
geometry, parameter files, and the study protocol (SPEC §8)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.algorithms import NAMES, parameters
from ..core.params import ConfigError, build, param
from ..core.scene import COLORS, Calibration, Geometry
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

PROTOCOLS = Path(__file__).resolve().parents[2] / "protocols"  # the repository's study protocols
SCENARIO_NAMES = ("crossing", "remaining", "delayed_crossing", "delayed_remaining")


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


@dataclass(frozen=True)
class Item:
    """One questionnaire item; ``per_color`` items are asked once per color ({color} expands)."""

    id: str
    type: str
    text: str
    per_color: bool = False
    min: int = 0
    max: int = 15
    options: tuple[str, ...] = ()  # for choice items; "colors" in YAML means the study's colors

    def texts(self, colors: tuple[str, ...]) -> list[tuple[str, str]]:
        """(color, text) pairs as asked; color is "" for an item not asked per color."""
        if self.per_color:
            return [(c, self.text.replace("{color}", c)) for c in colors]
        return [("", self.text)]


@dataclass(frozen=True)
class Questionnaire:
    id: str
    title: str
    items: tuple[Item, ...]


@dataclass(frozen=True)
class Block:
    scenarios: tuple[str, ...]
    repetitions: int  # trials per algorithm per scenario
    questionnaire: str | None  # asked after the block


@dataclass(frozen=True)
class Protocol:
    """A study, frozen and validated; ``text`` and ``sha256`` are what was loaded."""

    study: str
    title: str
    seed: int
    rig: str
    colors: tuple[str, ...]
    algorithms: dict  # name -> parameter set (frozen dataclass)
    scenarios: dict  # name -> instruction text
    blocks: tuple[Block, ...]
    final_questionnaire: str | None
    questionnaires: dict  # id -> Questionnaire
    answer_table: tuple[tuple[int, int, str], ...]
    geometry: Geometry = field(default_factory=Geometry)
    calibration: Calibration = field(default_factory=Calibration)
    timing: Timing = field(default_factory=Timing)
    ehmi: bool = False  # the vehicle shows its light strip in every trial (core.ehmi)
    text: str = ""
    sha256: str = ""
    path: str = ""

    @property
    def n_trials(self) -> int:
        return sum(len(b.scenarios) * b.repetitions * len(self.algorithms) for b in self.blocks)


def load_protocol(path: Path) -> Protocol:
    """Read and validate a study protocol; every error names file, line, key and what is allowed."""
    path = Path(path)
    data, lines = load_yaml(path)
    src = str(path)

    def fail(key: str, msg: str):
        line = lines.get(key)
        raise ConfigError(f"{src}:{line}: {key}: {msg}" if line else f"{src}: {key}: {msg}")

    if not isinstance(data, dict):
        raise ConfigError(f"{src}: expected a mapping at the top level")
    known = {
        "study",
        "title",
        "seed",
        "rig",
        "colors",
        "algorithms",
        "scenarios",
        "blocks",
        "questionnaires",
        "final_questionnaire",
        "answer_table",
        "geometry",
        "calibration",
        "timing",
        "ehmi",
    }
    for k in data:
        if k not in known:
            fail(k, f"unknown key; allowed keys: {', '.join(sorted(known))}")
    for k in ("study", "algorithms", "scenarios", "blocks"):
        if k not in data:
            raise ConfigError(f"{src}: missing key '{k}'")

    def text(key: str, value, allow_empty=False) -> str:
        if not isinstance(value, str) or (not value.strip() and not allow_empty):
            fail(key, f"{value!r} is not allowed; expected a non-empty text")
        return value

    study = text("study", data["study"])
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        fail("seed", f"{seed!r} is not allowed; expected a non-negative integer")
    colors_data = data.get("colors", list(COLORS))
    if not isinstance(colors_data, list) or sorted(map(str, colors_data)) != sorted(COLORS):
        fail("colors", f"{colors_data!r} is not allowed; expected a list of the three colors {', '.join(COLORS)}")
    colors = tuple(colors_data)
    title = text("title", data.get("title", study))
    rig = data.get("rig", "lab")
    if not isinstance(rig, str) or not RIG_PATTERN.match(rig):
        fail("rig", f"{rig!r} is not allowed; expected a name of 1-32 letters, digits, '_' or '-' (keys hil/<rig>/...)")

    algs = data["algorithms"]
    if not isinstance(algs, dict) or not algs:
        fail("algorithms", "expected a mapping of algorithm names to their settings")
    algorithms = {}
    referenced: list[Path] = []
    for name, spec in algs.items():
        if name not in NAMES:
            fail(f"algorithms.{name}", f"unknown algorithm; allowed: {', '.join(NAMES)}")
        spec = spec or {}
        if not isinstance(spec, dict) or set(spec) - {"parameters", "parameter_file"} or len(spec) > 1:
            fail(f"algorithms.{name}", "expected {} or one of the keys parameters, parameter_file")
        if "parameter_file" in spec:
            pf = (path.parent / text(f"algorithms.{name}.parameter_file", spec["parameter_file"])).resolve()
            if not pf.is_file():
                fail(f"algorithms.{name}.parameter_file", f"no such file: {pf}")
            algorithms[name] = load_parameter_file(pf, name)
            referenced.append(pf)
        else:
            algorithms[name] = parameters(name, spec.get("parameters"), f"algorithms.{name}.parameters", lines, src)
    if len(algorithms) != len(colors):
        fail("algorithms", f"{len(algorithms)} algorithms for {len(colors)} colors; each color hides one algorithm")

    scen = data["scenarios"]
    if not isinstance(scen, dict) or not scen:
        fail("scenarios", "expected a mapping of scenario names to {instruction: ...}")
    scenarios = {}
    for name, spec in scen.items():
        if name not in SCENARIO_NAMES:
            fail(f"scenarios.{name}", f"unknown scenario; allowed: {', '.join(SCENARIO_NAMES)}")
        if not isinstance(spec, dict) or set(spec) - {"instruction"}:
            fail(f"scenarios.{name}", "allowed keys: instruction")
        scenarios[name] = text(f"scenarios.{name}.instruction", spec.get("instruction"))

    qs = data.get("questionnaires") or {}
    if not isinstance(qs, dict):
        fail("questionnaires", "expected a mapping of questionnaire ids to {title, items}")
    questionnaires = {qid: _questionnaire(qid, q, colors, fail, text) for qid, q in qs.items()}

    blocks_data = data["blocks"]
    if not isinstance(blocks_data, list) or not blocks_data:
        fail("blocks", "expected a list of blocks")
    blocks = []
    for i, b in enumerate(blocks_data):
        key = f"blocks[{i}]"
        if not isinstance(b, dict) or set(b) - {"scenarios", "repetitions", "questionnaire"}:
            fail(key, "allowed keys: scenarios, repetitions, questionnaire")
        names = b.get("scenarios")
        if (
            not isinstance(names, list)
            or not names
            or any(not isinstance(n, str) or n not in scenarios for n in names)
            or len(set(names)) != len(names)
        ):
            fail(f"{key}.scenarios", f"{names!r} is not allowed; expected distinct names of: {', '.join(scenarios)}")
        reps = b.get("repetitions", 3)
        if isinstance(reps, bool) or not isinstance(reps, int) or not 1 <= reps <= 20:
            fail(f"{key}.repetitions", f"{reps!r} is not allowed; expected an integer in [1, 20]")
        qn = b.get("questionnaire")
        if qn is not None and (not isinstance(qn, str) or qn not in questionnaires):
            fail(f"{key}.questionnaire", f"{qn!r} is not allowed; defined questionnaires: {', '.join(questionnaires)}")
        blocks.append(Block(tuple(names), reps, qn))
    final = data.get("final_questionnaire")
    if final is not None and (not isinstance(final, str) or final not in questionnaires):
        fail("final_questionnaire", f"{final!r} is not allowed; defined questionnaires: {', '.join(questionnaires)}")

    table = []
    rows = data.get("answer_table") or []
    if not isinstance(rows, list):
        fail("answer_table", f"{rows!r} is not allowed; expected a list of {{from: int, to: int, label: text}}")
    for i, row in enumerate(rows):
        if not (
            isinstance(row, dict)
            and set(row) == {"from", "to", "label"}
            and _integer(row["from"])
            and _integer(row["to"])
            and row["from"] <= row["to"]
            and isinstance(row["label"], str)
        ):
            fail(f"answer_table[{i}]", "expected {from: int, to: int, label: text} with from <= to")
        table.append((row["from"], row["to"], row["label"]))

    ehmi = data.get("ehmi", False)
    if not isinstance(ehmi, bool):
        fail("ehmi", f"{ehmi!r} is not allowed; expected true or false")

    raw = path.read_bytes()
    digest = hashlib.sha256(raw)
    for pf in sorted(set(referenced)):  # a changed parameter file changes the study too
        digest.update(pf.read_bytes())
    return Protocol(
        study=study,
        title=title,
        seed=seed,
        rig=rig,
        colors=colors,
        algorithms=algorithms,
        scenarios=scenarios,
        blocks=tuple(blocks),
        final_questionnaire=final,
        questionnaires=questionnaires,
        answer_table=tuple(table),
        geometry=build(Geometry, data.get("geometry"), "geometry", lines, src),
        calibration=build(Calibration, data.get("calibration"), "calibration", lines, src),
        timing=build(Timing, data.get("timing"), "timing", lines, src),
        ehmi=ehmi,
        text=raw.decode("utf-8"),
        sha256=digest.hexdigest(),
        path=str(path.resolve()),
    )


def _questionnaire(qid, q, colors, fail, text) -> Questionnaire:
    key = f"questionnaires.{qid}"
    if not isinstance(q, dict) or set(q) - {"title", "items"} or not isinstance(q.get("items"), list):
        fail(key, "expected {title: text, items: [...]}")
    title = text(f"{key}.title", q.get("title", str(qid)))
    items, seen = [], set()
    for i, it in enumerate(q["items"]):
        ik = f"{key}.items[{i}]"
        allowed = {"id", "type", "text", "per_color", "min", "max", "options"}
        if not isinstance(it, dict) or set(it) - allowed:
            fail(ik, f"allowed keys: {', '.join(sorted(allowed))}")
        iid = text(f"{ik}.id", it.get("id"))
        if iid in seen:
            fail(f"{ik}.id", f"{iid!r} is used twice")
        seen.add(iid)
        typ = it.get("type")
        if not isinstance(typ, str) or typ not in ITEM_TYPES:
            fail(f"{ik}.type", f"{typ!r} is not allowed; allowed: {', '.join(ITEM_TYPES)}")
        per_color = it.get("per_color", False)
        if not isinstance(per_color, bool):
            fail(f"{ik}.per_color", f"{per_color!r} is not allowed; expected true or false")
        body = text(f"{ik}.text", it.get("text"))
        if per_color and "{color}" not in body:
            fail(f"{ik}.text", "a per_color item must say {color} in its text")
        lo, hi = it.get("min", 0), it.get("max", 15)
        if typ == "scale" and not (_integer(lo) and _integer(hi) and lo < hi and hi - lo <= MAX_SCALE_STEPS):
            fail(
                f"{ik}.min",
                f"min {lo!r}, max {hi!r} are not allowed; expected integers min < max, at most "
                f"{MAX_SCALE_STEPS} apart (the page shows one button per value)",
            )
        options = it.get("options", [])
        if options == "colors":
            options = list(colors)
        if typ == "choice" and (
            not isinstance(options, list) or len(options) < 2 or not all(isinstance(o, str) for o in options)
        ):
            fail(f"{ik}.options", "a choice item needs a list of at least two options, or 'colors'")
        items.append(Item(iid, typ, body, per_color, lo, hi, tuple(options)))
    return Questionnaire(qid, title, tuple(items))


def _integer(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)  # YAML's true is not 1
