"""The machine-readable wire schemas of docs/schemas/: JSON Schema (draft 2020-12) for the
JSON messages, byte layouts for the binary ones, built from the classes that validate
them (so their ranges and defaults are the code's). ``python -m experiment.wire.schemas
docs/schemas`` writes them; tests/wire/test_schemas.py checks the files are current and
that the schemas and the code accept and refuse the same messages."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from ..core.algorithms import NAMES, PARAMS
from ..core.group import DEVICE as GROUP_DEVICE
from ..core.group import MAX_COMPANIONS, SIDES, CompanionTick
from ..core.loop import TRIAL_ID, TickRecord, Trial
from ..core.metrics import METRICS
from ..core.scene import COLORS, Calibration, Geometry
from . import messages as m
from .binary_schema import binary
from .bridge_schema import bridge_health
from .schema_parts import BASE, COUNT, DRAFT, NUM, SCENARIO, obj, object_of, refusal, scene_schema, strict
from .session_schema import session

DEVICE = {"type": "string", "pattern": strict(GROUP_DEVICE.pattern)}
PEDESTRIANS = {
    "type": "array",
    "description": "a trial of several pedestrians (WIRE.md): the first the tick record's, then companions",
    "minItems": 2,
    "maxItems": MAX_COMPANIONS + 1,
    "items": {
        "type": "object",
        "required": ["tracker", "joystick"],
        "additionalProperties": False,
        "properties": {"tracker": DEVICE, "joystick": DEVICE, "kerb": {"enum": list(SIDES), "default": "near"}},
    },
}


def control_request() -> dict[str, Any]:
    """Requests to ``hil/<rig>/trial/control``."""
    header = {"v": {"const": m.VERSION}}
    start = {
        "type": "object",
        "required": ["v", "command", "algorithm"],
        "additionalProperties": False,
        "properties": {
            **header,
            "command": {"const": "start"},
            "trial_id": {"type": "string", "pattern": strict(TRIAL_ID.pattern), "default": ""},
            "algorithm": {"enum": list(NAMES)},
            "parameters": {"type": ["object", "null"], "description": "the algorithm's; see allOf"},
            "scenario": {"anyOf": [{"const": ""}, SCENARIO], "default": ""},
            "color": {"enum": ["", *COLORS], "default": ""},
            "geometry": {"$ref": "#/$defs/geometry"},
            "calibration": {"$ref": "#/$defs/calibration"},
            "trial": {"$ref": "#/$defs/trial"},
            "require_inputs": {"type": "boolean", "default": True},
            "traffic": scene_schema()["properties"]["traffic"],  # the scene's road users
            "pedestrians": PEDESTRIANS,
        },
        "allOf": [
            {
                "if": {"properties": {"algorithm": {"const": name}}},
                "then": {"properties": {"parameters": {"$ref": f"#/$defs/{name}"}}},
            }
            for name in NAMES
        ],
    }

    def simple(cmd: str, **props: Any) -> dict[str, Any]:
        return {
            "type": "object",
            "required": ["v", "command"],
            "additionalProperties": False,
            "properties": {**header, "command": {"const": cmd}, **props},
        }

    reason = {"type": "string", "pattern": strict(m.STOP_REASON.pattern), "default": "stop"}
    n = {"type": "integer", "minimum": 1, "maximum": MAX_COMPANIONS + 1, "default": 1}
    prepare = simple("prepare", algorithm={"enum": list(NAMES)}, parameters={"type": ["object", "null"]}, pedestrians=n)
    prepare["required"] = ["v", "command", "algorithm"]
    prepare["allOf"] = start["allOf"]
    variants = {
        "start": start,
        "stop": simple("stop", reason=reason),
        "status": simple("status"),
        "stats": simple("stats", reset={"type": "boolean", "default": False}),
        "prepare": prepare,
    }
    return {  # discriminated on command: a checker names the field that is wrong, not "none of oneOf"
        "$schema": DRAFT,
        "$id": BASE + "control-request.schema.json",
        "title": "trial control request",
        "type": "object",
        "required": ["v", "command"],
        "properties": {"command": {"enum": list(variants)}},
        "allOf": [
            {"if": {"properties": {"command": {"const": c}}}, "then": {"$ref": f"#/$defs/{c}_request"}}
            for c in variants
        ],
        "$defs": {
            **{f"{c}_request": v for c, v in variants.items()},
            "geometry": object_of(Geometry),
            "calibration": object_of(Calibration),
            "trial": object_of(Trial, params_only=True),
            **{name: object_of(PARAMS[name]) for name in NAMES},
        },
    }


def control_reply() -> dict[str, Any]:
    """The one JSON reply to each request."""
    return {
        "$schema": DRAFT,
        "$id": BASE + "control-reply.schema.json",
        "title": "trial control reply",
        "oneOf": [
            refusal(
                stale={"type": "string", "description": "inputs_silent: the silent inputs, as the watchdog names them"}
            ),
            obj(
                ["v", "ok"],
                {
                    "v": {"const": m.VERSION},
                    "ok": {"const": True},
                    "trial_id": {"type": "string", "description": "start, stop"},
                    "key": {"type": "string", "pattern": "^[0-9a-f]{64}$", "description": "start: the trial's key"},
                    "ready": {"type": "boolean", "description": "prepare"},
                    "building": {"type": "string", "description": "prepare: the build under way"},
                    "built_s": {"type": "number", "description": "prepare: seconds the build took"},
                },
            ),
        ],
    }


def trial_event() -> dict[str, Any]:
    """Events on ``hil/<rig>/trial/events`` (sealed)."""
    head = {"v": {"const": m.VERSION}, "trial_id": {"type": "string"}, "t": NUM}
    events: dict[str, dict[str, Any]] = {
        "trial_started": {
            "fields": {"type": "array", "items": {"type": "string"}},
            "scenario": {"type": "string"},
            "monotonic": {"type": "number", "description": "[s] the loop's CLOCK_MONOTONIC at tick 0"},
        },
        "watchdog": {
            "input": {"enum": ["tracker", "joystick", "tracker+joystick"]},
            "silent_s": {"type": ["number", "null"], "description": "[s] the input's silence; null: never heard"},
            "monotonic": {"type": "number", "description": "[s] the loop's CLOCK_MONOTONIC when it fired"},
        },
        "watchdog_recovered": {"input": {"enum": ["tracker", "joystick", "tracker+joystick"]}},
        "conflict": {"action": {"enum": ["brake", "clear"]}, "x_veh": NUM, "v_veh": NUM, "y_ped": NUM},
        "ticks_simulated": {"first": {"type": "integer"}, "count": {"type": "integer", "minimum": 1}},
        "trial_ended": {
            "end": {"type": "string"},
            "ticks": COUNT,
            "batches": COUNT,
            "metrics": obj(list(METRICS), dict.fromkeys(METRICS, NUM), more=False),
            "flags": {"type": "array", "items": {"type": "string"}},
            "deadline_misses": COUNT,
        },
    }
    required = {name: ["v", "event", "trial_id", "t", *props] for name, props in events.items()}
    error = {"type": "string", "description": "what failed as the loop node ended it (end: aborted:internal)"}
    events["trial_ended"]["error"] = error  # sent only when it applies
    return {
        "$schema": DRAFT,
        "$id": BASE + "trial-event.schema.json",
        "title": "trial event",
        "oneOf": [
            # closed: a field the loop sends and this list lacks fails the outsider client's check
            obj(required[name], {**head, "event": {"const": name}, **props}, more=False)
            for name, props in events.items()
        ],
    }


def tick_batch() -> dict[str, Any]:
    """Tick batches on ``hil/<rig>/trial/ticks`` (sealed)."""
    return {
        "$schema": DRAFT,
        "$id": BASE + "tick-batch.schema.json",
        "title": "tick batch",
        **obj(
            ["v", "trial_id", "batch", "fields", "rows"],
            {
                "v": {"const": m.VERSION},
                "trial_id": {"type": "string"},
                "batch": COUNT,
                "fields": {
                    "const": list(TickRecord._fields),
                    "description": "the tick record's fields, each documented in DATA.md's ticks table",
                },
                "rows": {
                    "type": "array",
                    "items": {
                        "type": "array",
                        "items": {"type": ["number", "string", "boolean", "null"]},
                        "minItems": len(TickRecord._fields),
                        "maxItems": len(TickRecord._fields),
                    },
                },
                "companion_fields": {
                    "const": list(CompanionTick._fields),
                    "description": "a trial of several pedestrians only: the further pedestrians' row fields, each "
                    "documented in DATA.md's companion_ticks table",
                },
                "companions": {
                    "type": "array",
                    "description": "a trial of several pedestrians only: a row per further pedestrian and tick of "
                    "this batch's ticks",
                    "items": {
                        "type": "array",
                        "items": {"type": ["number", "null"]},
                        "minItems": len(CompanionTick._fields),
                        "maxItems": len(CompanionTick._fields),
                    },
                },
            },
            more=False,
        ),
    }


FAILURES = "outbox_dropped by kind: '<job>: <exception type>', or '<job>: full' (no room)"


def health() -> dict[str, Any]:
    """Health on ``hil/<rig>/health/loop``, once a second: every field, typed and described."""
    reasons = ["type", "size", "magic", "version", "nonfinite", "range", "duplicate", "order"]
    slot = obj(
        ["accepted", "rejected", "by_reason", "ignored", "device", "switches", "resyncs"],
        {
            "accepted": {**COUNT, "description": "valid samples taken"},
            "rejected": {**COUNT, "description": "samples dropped: the sum of by_reason"},
            "by_reason": {
                "type": "object",
                "propertyNames": {"enum": reasons},
                "additionalProperties": COUNT,
                "description": "dropped samples per reason: a bad payload (type, size, magic, version, "
                "nonfinite, range) or a sequence number not above the last (duplicate, order)",
            },
            "ignored": {
                "type": "object",
                "additionalProperties": COUNT,
                "description": "samples of devices other than the one followed, per device name",
            },
            "device": {"type": ["string", "null"], "description": "the device followed (null: none heard yet)"},
            "switches": {**COUNT, "description": "times the slot followed another device (the first silent > 1 s)"},
            "resyncs": {**COUNT, "description": "times a restarted sender's lower sequence numbers were taken up"},
        },
        more=False,
    )
    return {
        "$schema": DRAFT,
        "$id": BASE + "health.schema.json",
        "title": "loop node health",
        **obj(
            list(
                props := {  # every field is required
                    "v": {"const": m.VERSION},
                    "node": {"const": "loop", "description": "the only node that publishes health"},
                    "ticks": {**COUNT, "description": "ticks run since the node started"},
                    "deadline_misses": {**COUNT, "description": "ticks that started or ended past their deadline"},
                    "ticks_simulated": {**COUNT, "description": "trial ticks stepped for deadlines a stall skipped"},
                    "rejected": obj(
                        ["tracker", "joystick"],
                        {"tracker": COUNT, "joystick": COUNT},
                        more=False,
                    ),
                    "inputs": obj(["tracker", "joystick"], {"tracker": slot, "joystick": slot}, more=False),
                    "inputs_waiting": {**COUNT, "description": "samples received and not yet taken by the loop"},
                    "inputs_overflowed": {
                        **COUNT,
                        "description": "samples dropped undecoded from a full queue (a flood)",
                    },
                    "devices": {
                        "type": "object",
                        "additionalProperties": COUNT,
                        "description": "samples heard per <kind>/<device> (the first 16 devices): the pre-flight "
                        "of a protocol of several pedestrians checks each one's",
                    },
                    "watchdog": {
                        "enum": ["ok", "tracker", "joystick", "tracker+joystick"],
                        "description": "ok, or the inputs silent past their timeout during the trial",
                    },
                    "trial": {"type": ["string", "null"], "description": "the running trial's id, null between trials"},
                    "trials_run": {**COUNT, "description": "trials started since the node started"},
                    "outbox_dropped": {**COUNT, "description": "messages the outbox could not send (a dead link)"},
                    "outbox_failures": {"type": "object", "additionalProperties": COUNT, "description": FAILURES},
                    "scheduling": {
                        "type": "string",
                        "description": "how the node runs, e.g. 'fifo:20, helpers fifo:10, idle cpus poll' or 'normal'",
                    },
                }
            ),
            {
                **props,
                "pedestrians": {
                    "type": "array",
                    "description": "during a trial of several pedestrians only: each one's slots, in order",
                    "items": obj(["tracker", "joystick"], {"tracker": slot, "joystick": slot}, more=False),
                },
            },
            more=False,
        ),
    }


def trial_scene() -> dict[str, Any]:
    """The running trial's street on ``hil/<rig>/trial/scene``: put at each start and end,
    and the reply to a query (a view that joins mid-trial)."""
    return {
        "$schema": DRAFT,
        "$id": BASE + "trial-scene.schema.json",
        "title": "the running trial's scene",
        **obj(
            ["v", "running", "color", "scenario", "scene"],
            {
                "v": {"const": m.VERSION},
                "running": {"type": "boolean", "description": "a trial runs (false: between trials, scene null)"},
                "color": {"enum": ["", *COLORS]},
                "scenario": {"type": "string", "description": "the running trial's scenario ('' between trials)"},
                "scene": {"oneOf": [{"type": "null"}, scene_schema()]},
            },
            more=False,
        ),
    }


SCHEMAS = {
    "control-request.schema.json": control_request,
    "trial-scene.schema.json": trial_scene,
    "control-reply.schema.json": control_reply,
    "trial-event.schema.json": trial_event,
    "tick-batch.schema.json": tick_batch,
    "health.schema.json": health,
    "bridge-health.schema.json": bridge_health,
    "session.schema.json": session,
    "binary-messages.json": binary,
}


def render(name: str) -> str:
    """The text of one schema file as committed in docs/schemas/."""
    return json.dumps(SCHEMAS[name](), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/schemas")
    folder.mkdir(parents=True, exist_ok=True)
    for name in SCHEMAS:
        (folder / name).write_text(render(name))
        print(folder / name)
