"""A protocol's scenarios (issue 22): what the participant is told, the street and the
vehicle's start, the eHMI, and the simulated person's script — each resolved against the
protocol's geometry, so that the vehicle's cruising speed has one source."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.algorithms import NAMES
from ..core.group import DEVICE, MAX_COMPANIONS, SIDES
from ..core.params import REQUIRED, ConfigError, Source, build, checked, declared, param, refused, walk
from ..core.scene import Geometry
from ..core.script import SCENARIO_NAME, SCRIPTS, Script
from ..core.traffic import MAX_ROAD_USERS, Platoon, RoadUser
from ..wire.yamlfile import load_yaml

TEXT = refused(lambda v, ctx: isinstance(v, str) and bool(v.strip()), "expected a non-empty text")  # any text key


@dataclass(frozen=True)
class Vehicle:
    """Where and how fast the vehicle under test starts, and the speed it cruises at."""

    distance: float | None = param(
        None, lo=5.0, hi=1000.0, unit="m", doc="its distance to the crossing at the start; left out: geometry.veh_start"
    )
    speed: float | None = param(
        None, lo=0.0, hi=40.0, unit="m/s", doc="its speed at the start; left out: geometry.v_start"
    )
    cruise: float | None = param(
        None, lo=0.0, hi=40.0, unit="m/s", doc="the speed the algorithms hold (their v_ref_veh); left out: speed"
    )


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


def _traffic(value, key: str, source: Source, ctx: Mapping[str, Any]) -> tuple[RoadUser, ...]:
    """The scenario's other road users: each platoon's vehicles, front first."""
    if value is None or (isinstance(value, (list, tuple)) and not value):  # left out: ()
        return ()
    if not isinstance(value, list):
        source.fail(key, "expected a list of platoons, each a mapping of lane, direction, distance, speed, gaps, ...")
    users: list[RoadUser] = []
    for i, item in enumerate(value):
        k = f"{key}[{i}]"
        if not isinstance(item, dict):
            source.fail(k, "expected a mapping of lane, direction, distance, speed, gaps, ...")
        source.unknown(k, item, [f.name for f in declared(Platoon)])
        group = Platoon(**walk(Platoon, item, k, source))
        if group.yielding > len(group.gaps):
            source.fail(
                f"{k}.yielding", f"{group.yielding} is not allowed; the platoon's vehicles are 0 to {len(group.gaps)}"
            )
        users += group.road_users()
    if len(users) > MAX_ROAD_USERS:
        source.fail(key, f"{len(users)} road users; allowed: at most {MAX_ROAD_USERS}")
    return tuple(users)


BOOL_OR_NONE = refused(lambda v, ctx: v is None or isinstance(v, bool), "expected true or false")
DEVICE_NAME = refused(
    lambda v, ctx: v == "" or (isinstance(v, str) and bool(DEVICE.match(v))),
    "expected a device name of 1-32 letters, digits, _ or -",
)


def _companion_person(value, key: str, source: Source, ctx: Mapping[str, Any]) -> Script:
    """A simulated companion's script; left out: one who crosses before the car."""
    script = None if value is None else _person(value, key, source, {**ctx, "name": ""})
    return script if script is not None else Script(intent="before")


@dataclass(frozen=True)
class ScenarioCompanion:
    """A further pedestrian of the scenario's trials (core/group.py): a second participant with
    devices of their own, or, in rehearsals, demos and virtual studies, a simulated companion."""

    kerb: str = param("near", choices=SIDES, doc="the kerb they start from: the participant's, or the opposite one")
    offset: float = param(
        1.0, lo=-10.0, hi=10.0, unit="m", doc="where they stand along the kerb, from the participant's place"
    )
    tracker: str = param("", rules=(DEVICE_NAME,), doc="their tracker's device; left out: p2, p3, p4 by their number")
    joystick: str = param("", rules=(DEVICE_NAME,), doc="their trigger's device; left out: as their tracker's")
    person: Script = param(
        None,
        read=_companion_person,
        doc="what a simulated companion does (intent follow: crosses when the participant does); left out: "
        "crosses before the car",
        section=Script,
    )


def _companions(value, key: str, source: Source, ctx: Mapping[str, Any]) -> tuple[ScenarioCompanion, ...]:
    """The scenario's further pedestrians, in order (the participant is pedestrian 1)."""
    if value is None or (isinstance(value, (list, tuple)) and not value):
        return ()
    if not isinstance(value, list) or len(value) > MAX_COMPANIONS:
        source.fail(key, f"expected a list of at most {MAX_COMPANIONS} companions, each a mapping of kerb, offset, ...")
    out = []
    for i, item in enumerate(value):
        k = f"{key}[{i}]"
        if not isinstance(item, dict):
            source.fail(k, "expected a mapping of kerb, offset, tracker, joystick, person")
        source.unknown(k, item, [f.name for f in declared(ScenarioCompanion)])
        out.append(ScenarioCompanion(**walk(ScenarioCompanion, item, k, source, ctx)))
    return tuple(out)


@dataclass(frozen=True)
class Scenario:
    """A scenario: what the participant is told, the street and the vehicle's start, the
    eHMI, and what a simulated person does. What it leaves out is the protocol's; the
    algorithms hold its vehicle's cruising speed."""

    instruction: str = param(REQUIRED, rules=(TEXT,), doc="read out to the participant before each trial")
    vehicle: Vehicle = param(
        None, read=_vehicle, doc="the vehicle under test at the start; left out: the geometry's", section=Vehicle
    )
    geometry: dict = param(None, read=_geometry_changes, doc="keys of the protocol's geometry this scenario changes")
    ehmi: bool | None = param(None, rules=(BOOL_OR_NONE,), doc="the light strip; left out: the protocol's ehmi")
    traffic: tuple[RoadUser, ...] = param(
        (),
        read=_traffic,
        doc="other road users: platoons, each on one lane (core/traffic.py); left out: none",
        section=Platoon,
        each="[i]",
    )
    person: Script | None = param(
        None,
        read=_person,
        doc="what a simulated person does; left out: the paper's script of a scenario of its names",
        section=Script,
    )
    companions: tuple[ScenarioCompanion, ...] = param(
        (),
        read=_companions,
        doc="further pedestrians in the same interaction (at most 3): a second participant, or a simulated "
        "companion; left out: none",
        section=ScenarioCompanion,
        each="[i]",
    )

    base: str = ""  # of a condition (the scenario at factor levels): its scenario
    levels: tuple[str, ...] = ()  # ... and its level of each factor, in the factors' order

    def pedestrians(self) -> list[dict[str, str]]:
        """The start request's ``pedestrians`` (WIRE.md) of a scenario with companions ([] without):
        the participant's devices are p1, a companion's their own, else p<their number>."""
        if not self.companions:
            return []
        others = []
        for n, c in enumerate(self.companions, 2):
            tracker = c.tracker or f"p{n}"
            others.append({"tracker": tracker, "joystick": c.joystick or tracker, "kerb": c.kerb})
        return [{"tracker": "p1", "joystick": "p1", "kerb": "near"}, *others]

    def street(self, geometry: Geometry, ehmi: bool) -> tuple[Geometry, bool, float]:
        """This scenario's geometry (the vehicle's start in it), eHMI and cruising speed, in a
        protocol of ``geometry`` and ``ehmi``: the one source of the vehicle's speed."""
        v = self.vehicle
        start = {"veh_start": v.distance, "v_start": v.speed}
        changes = {**self.geometry, **{f: x for f, x in start.items() if x is not None}}
        g = dataclasses.replace(geometry, **changes)
        return g, ehmi if self.ehmi is None else self.ehmi, g.v_start if v.cruise is None else v.cruise


def read_scenarios(value, key: str, source: Source, ctx: Mapping[str, Any]) -> dict[str, Scenario]:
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
        source.unknown(k, spec, allowed)
        scenarios[name] = _scenario(spec, k, name, source, ctx)
        for levels in conditions(ctx["factors"]):  # a condition: the scenario at one level of each factor
            changed = spec
            for factor, level in zip(ctx["factors"].values(), levels, strict=True):
                changed = _changed(changed, factor.levels[level])
            cname = "-".join((name, *levels))
            if not SCENARIO_NAME.match(cname):
                source.fail(k, f"its condition '{cname}' is over 32 characters; shorten the names")
            scenarios[cname] = dataclasses.replace(_scenario(changed, k, name, source, ctx), base=name, levels=levels)
    return scenarios


def _scenario(spec: Mapping[str, Any], k: str, name: str, source: Source, ctx: Mapping[str, Any]) -> Scenario:
    sc = Scenario(**walk(Scenario, spec, k, source, {"name": name}))
    g, _, cruise = sc.street(ctx["geometry"], ctx["ehmi"])
    lanes = [i for i, u in enumerate(sc.traffic) if u.lane >= g.lanes]
    if lanes:
        source.fail(f"{k}.traffic", f"a road user on lane {sc.traffic[lanes[0]].lane}; the street has lanes 0 to "
                    f"{g.lanes - 1} (geometry.lanes: {g.lanes})")  # fmt: skip
    _same_speed(cruise, k, "cruise" if sc.vehicle.cruise is not None else "speed", source, ctx)
    if sc.person is not None and sc.person.intent == "follow":
        source.fail(f"{k}.person.intent", "follow is a companion's (crosses when the participant does); "
                    "allowed for the participant: before, after, stay")  # fmt: skip
    if any(c.kerb == "opposite" for c in sc.companions) and g.lanes != 1:
        source.fail(
            f"{k}.companions", f"a companion from the opposite kerb needs a road of one lane (lanes: {g.lanes})"
        )
    return sc


def _changed(spec: Mapping[str, Any], change: Mapping[str, Any]) -> dict[str, Any]:
    """A scenario's spec with a factor level's change in place (a mapping's keys merged into it)."""
    out = dict(spec)
    for key, value in change.items():
        out[key] = {**(out.get(key) or {}), **value} if isinstance(value, dict) else value
    return out


def conditions(factors: Mapping[str, Any]) -> list[tuple[str, ...]]:
    """Every combination of the factors' levels, one level per factor in their order (none: none)."""
    return list(itertools.product(*(tuple(f.levels) for f in factors.values()))) if factors else []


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


def given_speed(name: str, spec: Mapping[str, Any], k: str, source: Source, pf: Path | None) -> tuple | None:
    """(v_ref_veh, where) when an algorithm's parameters give its reference speed."""
    if pf is None:
        given = spec.get("parameters") or {}
        return (float(given["v_ref_veh"]), source.at(f"{k}.parameters.v_ref_veh")) if "v_ref_veh" in given else None
    data, lines = load_yaml(pf)
    keyed = any(n in NAMES for n in data)
    section, path = (data.get(name) or {}, f"{name}.v_ref_veh") if keyed else (data, "v_ref_veh")
    return (float(section["v_ref_veh"]), f"{pf.name}:{lines.get(path)}: {path}") if "v_ref_veh" in section else None
