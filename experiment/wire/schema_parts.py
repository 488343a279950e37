"""The pieces the wire's JSON Schemas are built from (:mod:`experiment.wire.schemas`): a
dataclass's fields as properties, with the code's ranges, units and defaults."""

from __future__ import annotations

import dataclasses
from typing import Any, get_type_hints

from ..core.script import SCENARIO_NAME

DRAFT = "https://json-schema.org/draft/2020-12/schema"
BASE = "https://hil-experiment.example/schemas/"  # identifiers only; nothing is fetched


def field_schema(f: dataclasses.Field[Any], hint: Any) -> dict[str, Any]:
    meta = f.metadata
    if hint is bool:
        out: dict[str, Any] = {"type": "boolean"}
    elif hint is str or meta.get("choices"):
        out = {"type": "string", **({"enum": list(meta["choices"])} if meta.get("choices") else {})}
    else:
        out = {"type": "integer" if hint is int else "number"}
        if meta.get("lo") is not None:
            out["minimum"] = meta["lo"]
        if meta.get("hi") is not None:
            out["maximum"] = meta["hi"]
    if meta.get("unit"):
        out["description"] = f"[{meta['unit']}]"
    out["default"] = f.default
    return out


def object_of(cls: type, params_only: bool = False) -> dict[str, Any]:
    """The JSON Schema of a mapping the frozen dataclass ``cls`` is built from (core.params)."""
    hints = get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if not params_only or "lo" in f.metadata]
    return {
        "type": ["object", "null"],
        "additionalProperties": False,
        "properties": {f.name: field_schema(f, hints[f.name]) for f in fields},
    }


def strict(pattern: str) -> str:
    """A Python pattern written ``^...\\Z`` as JSON Schema's ``^...$`` (ECMA-262: end of text)."""
    return pattern.replace("\\Z", "$")


def obj(required: list[str], props: dict[str, Any], more: bool = True) -> dict[str, Any]:
    return {"type": "object", "required": required, "properties": props, "additionalProperties": more}


NUM = {"type": ["number", "null"]}  # NaN is sent as null
COUNT = {"type": "integer", "minimum": 0}
SCENARIO = {"type": "string", "pattern": strict(SCENARIO_NAME.pattern), "description": "a protocol's scenario"}


def refusal(**extra: dict[str, Any]) -> dict[str, Any]:
    """A ``{"ok": false}`` reply: its stable code (messages.REFUSALS) and the text for people."""
    from . import messages as m

    codes = "; ".join(f"{k}: {v}" for k, v in m.REFUSALS.items())
    return obj(
        ["v", "ok", "code", "error"],
        {
            "v": {"const": m.VERSION},
            "ok": {"const": False},
            "code": {"enum": list(m.REFUSALS), "description": codes},
            "error": {"type": "string", "description": "what is wrong and what is allowed, for people"},
            **extra,
        },
        more=False,
    )


def scene_schema() -> dict[str, Any]:
    """The street as a view draws it (core.scene.scene_json): in the session's state and on trial/scene."""
    from ..core.scene import Calibration, Geometry

    return obj(
        ["geometry", "calibration", "ehmi"],
        {
            "geometry": object_of(Geometry),
            "calibration": object_of(Calibration),
            "ehmi": {"type": "boolean"},
            "traffic": traffic_schema(),
        },
        more=False,
    )


def traffic_schema() -> dict[str, Any]:
    """The other road users (core.traffic.RoadUser): a start request's and a scene's ``traffic``."""
    from ..core.traffic import MAX_ROAD_USERS, RoadUser

    user = {**object_of(RoadUser), "type": "object"}
    return {"type": "array", "maxItems": MAX_ROAD_USERS, "items": user, "description": "other road users"}
