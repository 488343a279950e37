"""The JSON Schema of the keys between the session and the browser views
(``hil/<rig>/session/*``, docs/WIRE.md "Session"), from the wire's own lists."""

from __future__ import annotations

from typing import Any

from ..core.algorithms import NAMES
from ..core.params import declared
from ..core.scene import COLORS
from ..core.script import Script
from . import messages as m
from .schema_parts import BASE, COUNT, DRAFT, NUM, SCENARIO, obj, refusal, scene_schema

HEAD = {"v": {"const": m.VERSION}, "seq": {"type": "integer", "minimum": 1}}
COLOR = {"enum": list(COLORS)}
NONCE = {"type": "string", "pattern": "^[0-9a-f]{16}$", "description": "drawn for each item as it is asked"}
OK_REPLY = {"v": {"const": m.VERSION}, "ok": {"const": True}}
KEYS = {  # each definition's key under hil/<rig>/
    "state": "session/state",
    "questionnaire": "session/questionnaire",
    "answer": "session/answer (query)",
    "answer_reply": "session/answer (reply)",
    "command": "session/command (query)",
    "command_reply": "session/command (reply)",
    "progress": "session/progress",
    "unblinded": "session/unblinded",
}


def session() -> dict[str, Any]:
    """The keys between the session and the browser views (``hil/<rig>/session/*``): one
    definition per message; a view validates each key's payload against its own."""
    refused = refusal()
    defs = {
        "state": state(),
        "questionnaire": questionnaire(),
        "answer": answer(),
        "answer_reply": {
            "oneOf": [obj(["v", "ok", "stored"], {**OK_REPLY, "stored": {"type": "string"}}, more=False), refused]
        },
        "command": command(),
        "command_reply": {
            "oneOf": [
                obj(["v", "ok", "command"], {**OK_REPLY, "command": {"enum": list(m.SESSION_COMMANDS)}}, more=False),
                refused,
            ]
        },
        "progress": progress(),
        "unblinded": obj(
            ["v", "seq", "color", "algorithm"],
            {**HEAD, "color": COLOR, "algorithm": {"enum": ["", *NAMES]}},
            more=False,
        ),
    }
    for name, key in KEYS.items():
        defs[name]["$comment"] = f"hil/<rig>/{key}"
    return {"$schema": DRAFT, "$id": BASE + "session.schema.json", "title": "session and browser views", "$defs": defs}


def shown_trial() -> dict[str, Any]:
    """The trial as the participant's view shows it: no algorithm, only its color."""
    return obj(
        ["block", "scenario", "color", "attempt"],
        {
            "block": COUNT,
            "scenario": SCENARIO,
            "color": COLOR,
            "attempt": {"type": "integer", "minimum": 1},
            "number": {"type": "integer", "minimum": 1, "description": "the trial's number: plan index + 1"},
            "done": {**COUNT, "description": "trials complete so far"},
            "total": {**COUNT, "description": "trials in the session"},
        },
        more=False,
    )


def item() -> dict[str, Any]:
    """A questionnaire item as asked."""
    return obj(
        ["key", "id", "color", "type", "text"],
        {
            "key": {"type": "string", "description": "id, or id:color for an item asked per color"},
            "id": {"type": "string"},
            "color": {"enum": ["", *COLORS]},
            "type": {"enum": list(m.ITEM_TYPES)},
            "text": {"type": "string"},
            "min": {"type": "integer", "description": "scale"},
            "max": {"type": "integer", "description": "scale"},
            "labels": {
                "type": "array",
                "description": "scale: [from, to, label] rows of the protocol's answer table",
                "items": {
                    "type": "array",
                    "prefixItems": [{"type": "integer"}, {"type": "integer"}, {"type": "string"}],
                },
            },
            "options": {"type": "array", "items": {"type": "string"}, "description": "choice"},
        },
        more=False,
    )


def script() -> dict[str, Any]:
    """What a simulated person does in the trial's scenario (core.script.Script)."""
    props: dict[str, Any] = {}
    for f in declared(Script):
        unit = f.metadata["unit"]
        props[f.name] = (
            {"enum": list(f.metadata["choices"])}
            if f.metadata["choices"]
            else {
                "type": ["array", "null"],
                "items": {"type": "number"},
                "minItems": 2,
                "maxItems": 2,
                "description": f"[{unit}] the range drawn per trial; null: the person's own trait",
            }
        )
    return obj(list(props), props, more=False)


def state() -> dict[str, Any]:
    return obj(
        ["v", "seq", "phase", "study", "trial", "instruction", "scene", "elapsed"],
        {
            **HEAD,
            "phase": {"enum": list(m.SESSION_PHASES)},
            "study": {"type": "string"},
            "trial": {"oneOf": [{"type": "null"}, shown_trial()]},
            "instruction": {"type": "string", "description": "the next trial's text, in phase instruction"},
            "scene": scene_schema(),
            "script": {"oneOf": [{"type": "null"}, script()], "description": "the trial's simulated person"},
            "companions": {
                "type": "array",
                "maxItems": 3,
                "description": "the trial's further pedestrians, for simulated companions that follow (none: [])",
                "items": obj(
                    ["kerb", "offset", "script"],
                    {"kerb": {"enum": ["near", "opposite"]}, "offset": NUM, "script": script()},
                    more=False,
                ),
            },
            "elapsed": {"type": "number", "minimum": 0, "description": "[s] since the session began"},
            "end": {"type": "string", "description": "after_trial: how the trial ended"},
            "questionnaire": {"type": "string", "description": "questionnaire: its id"},
            "block": {**COUNT, "description": "questionnaire: its block, 0 for the final one"},
        },
        more=False,
    )


def questionnaire() -> dict[str, Any]:
    """The item being asked, or none."""
    return {
        "oneOf": [
            obj(["v", "seq", "item"], {**HEAD, "item": {"type": "null"}}, more=False),
            obj(
                ["v", "seq", "nonce", "questionnaire", "title", "block", "item", "position", "count"],
                {
                    **HEAD,
                    "nonce": NONCE,
                    "questionnaire": {"type": "string"},
                    "title": {"type": "string"},
                    "block": COUNT,
                    "item": item(),
                    "position": {"type": "integer", "minimum": 1},
                    "count": {"type": "integer", "minimum": 1},
                },
                more=False,
            ),
        ]
    }


def answer() -> dict[str, Any]:
    return obj(
        ["v", "nonce", "questionnaire", "block", "item", "color", "value"],
        {
            "v": {"const": m.VERSION},
            "nonce": NONCE,
            "questionnaire": {"type": "string"},
            "block": COUNT,
            "item": {"type": "string", "description": "the item's id"},
            "color": {"enum": ["", *COLORS]},
            "value": {
                "type": ["integer", "string"],
                "description": "scale: a whole number from its min to its max; choice: one of its options; "
                f"text: at most {m.MAX_ANSWER_TEXT} characters",
            },
        },
    )


def command() -> dict[str, Any]:
    return obj(
        ["v", "command"],
        {
            "v": {"const": m.VERSION},
            "command": {"enum": list(m.SESSION_COMMANDS)},
            "trial": {
                "type": ["integer", "null"],
                "description": "repeat: the number of the trial it repeats (the last that ended); required",
            },
        },
    )


def progress() -> dict[str, Any]:
    """The monitor's list of the attempts that ended and the questionnaire under way."""
    ended = obj(
        ["number", "attempt", "scenario", "color", "status", "end", "T_end", "flags"],
        {
            "number": {"type": "integer", "minimum": 1, "description": "plan index + 1"},
            "attempt": {"type": "integer", "minimum": 1},
            "scenario": SCENARIO,
            "color": COLOR,
            "status": {"enum": ["complete", "aborted", "invalid"]},
            "end": {"type": "string", "description": "how it ended (docs/DATA.md end_reason)"},
            "T_end": {"type": ["number", "null"], "description": "[s]; null when undefined"},
            "flags": {"type": "array", "items": {"type": "string"}},
        },
        more=False,
    )
    answering = obj(
        ["title", "block", "answered", "count"],
        {"title": {"type": "string"}, "block": COUNT, "answered": COUNT, "count": COUNT},
        more=False,
    )
    return obj(
        ["v", "seq", "participant", "trials", "questionnaire"],
        {
            **HEAD,
            "participant": {"type": "string", "description": "the participant's id (monitor only)"},
            "trials": {"type": "array", "description": "every attempt that ended, in session order", "items": ended},
            "questionnaire": {
                "oneOf": [{"type": "null"}, answering],
                "description": "the questionnaire being answered, or null",
            },
        },
        more=False,
    )
