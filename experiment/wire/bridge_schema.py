"""The JSON Schema of a device bridge's health (``hil/<rig>/health/bridge-<device>``, once a
second; docs/WIRE.md, "Lab Streaming Layer"): what each of its inlets received and published."""

from __future__ import annotations

from typing import Any

from . import messages as m
from .schema_parts import BASE, COUNT, DRAFT, obj


def bridge_health() -> dict[str, Any]:
    text = {"type": "string"}
    inlet = obj(
        list(
            props := {  # every field is required
                "stream": {**text, "description": "the LSL stream's name"},
                "type": {**text, "description": "the LSL stream's content type (e.g. MoCap)"},
                "source_id": {**text, "description": "the LSL stream's source id ('' if it has none)"},
                "hostname": {**text, "description": "the machine the stream comes from"},
                "nominal_rate": {
                    "type": "number",
                    "minimum": 0,
                    "description": "Hz as the stream declares it (0: irregular)",
                },
                "received": {**COUNT, "description": "samples pulled from the stream"},
                "published": {**COUNT, "description": "samples put on the wire"},
                "skipped": {**COUNT, "description": "samples dropped: not finite, or without the mapped channels"},
                "clock_offset_ms": {
                    "type": "number",
                    "description": "LSL's time_correction(): sender's clock to this machine's",
                },
                "last_sample_age_ms": {
                    "type": ["number", "null"],
                    "description": "since the last published sample's t_src (null: none yet)",
                },
            }
        ),
        props,
        more=False,
    )
    return {
        "$schema": DRAFT,
        "$id": BASE + "bridge-health.schema.json",
        "title": "device bridge health",
        **obj(
            ["v", "node", "inputs"],
            {
                "v": {"const": m.VERSION},
                "node": {"type": "string", "pattern": "^bridge-", "description": "bridge-<device>, as announced"},
                "inputs": obj(["tracker"], {"tracker": inlet, "joystick": inlet}, more=False),
            },
            more=False,
        ),
    }
