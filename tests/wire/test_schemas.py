"""docs/schemas/ are current, and the schemas and the code accept and refuse the same
messages: a corpus of valid and invalid control requests and binary samples."""

import copy
import json
import math
import struct
from pathlib import Path

import jsonschema
import pytest

from experiment.core.algorithms import parameters
from experiment.core.loop import trial_from_request
from experiment.core.params import ConfigError
from experiment.lab.control import check_command
from experiment.wire import messages as m
from experiment.wire.schemas import SCHEMAS, render

DOCS = Path(__file__).resolve().parents[2] / "docs" / "schemas"
REQUEST = json.loads((DOCS / "control-request.schema.json").read_text())
BINARY = json.loads((DOCS / "binary-messages.json").read_text())


@pytest.mark.parametrize("name", list(SCHEMAS))
def test_the_committed_schemas_are_the_codes(name):
    assert (DOCS / name).read_text() == render(name), f"run: python -m experiment.wire.schemas docs/schemas ({name})"


def code_accepts(req) -> bool:
    """What the loop node does with a request's payload before acting on it."""
    try:
        obj = m.decode_json(json.dumps(req).encode())
        cmd = check_command(obj)
        if cmd == "start":
            trial_from_request(obj, algorithm_of=lambda name, params, geometry: None)  # no solver build
        elif cmd == "prepare":
            parameters(str(obj.get("algorithm")), obj.get("parameters"), "prepare.parameters")
        return True
    except (ConfigError, m.WireError):
        return False


BASE = {
    "start": {"v": 1, "command": "start", "algorithm": "nia", "trial_id": "P01-t000a1", "scenario": "crossing"},
    "stop": {"v": 1, "command": "stop", "reason": "experimenter"},
    "status": {"v": 1, "command": "status"},
    "stats": {"v": 1, "command": "stats", "reset": True},
    "prepare": {"v": 1, "command": "prepare", "algorithm": "iampdm", "parameters": {"horizon": 20}},
}
WRONG = ["text", True, [1], {"a": 1}, None, 1.5, -1]


def corpus():
    """(label, request): every field of every request valid, at its bounds, beyond them, of a wrong type."""
    for cmd, req in BASE.items():
        yield f"{cmd}", req
        for k in req:
            yield f"{cmd} without {k}", {x: v for x, v in req.items() if x != k}
        yield f"{cmd} with an unknown key", {**req, "speed": 1}
        for v in (2, "1", True, 1.0):
            yield f"{cmd} v={v!r}", {**req, "v": v}
    yield "no command", {"v": 1}
    yield "unknown command", {"v": 1, "command": "launch"}
    yield "not an object", [1, 2]
    for v in WRONG:
        yield f"stop reason {v!r}", {**BASE["stop"], "reason": v}
        yield f"stats reset {v!r}", {**BASE["stats"], "reset": v}
        for k in ("trial_id", "scenario", "color", "algorithm", "require_inputs", "geometry", "trial", "parameters"):
            yield f"start {k}={v!r}", {**BASE["start"], k: v}
    yield "stop reason too long", {**BASE["stop"], "reason": "x" * 65}
    yield "trial id of 64", {**BASE["start"], "trial_id": "a" * 64}
    yield "trial id of 65", {**BASE["start"], "trial_id": "a" * 65}
    yield "trial id with a slash", {**BASE["start"], "trial_id": "P01/t1"}
    yield "trial id empty", {**BASE["start"], "trial_id": ""}
    for s in ("remaining", "press_and_stay", "", "jaywalking"):
        yield f"scenario {s!r}", {**BASE["start"], "scenario": s}
    for c in ("red", "", "purple"):
        yield f"color {c!r}", {**BASE["start"], "color": c}
    defs = REQUEST["$defs"]
    sections = [("geometry", "geometry"), ("calibration", "calibration"), ("trial", "trial")]
    sections += [("parameters", a) for a in ("iampdm", "rbdm", "nia")]
    for section, name in sections:
        base = copy.deepcopy(BASE["start"])
        if section == "parameters":
            base["algorithm"] = name
        for key, spec in defs[name]["properties"].items():
            values = [*WRONG, spec["default"]]
            if "minimum" in spec:
                lo, hi = spec["minimum"], spec["maximum"]
                values += [lo, hi, lo - 1, hi + 1, (lo + hi) / 2]
                if spec["type"] == "integer":
                    values += [lo + 0.5, float(lo)]
            values += spec.get("enum", [])
            for v in values:
                yield f"start.{section}.{key}={v!r}", {**base, section: {key: v}}
        yield f"start.{section} unknown key", {**base, section: {"nonsense": 1}}
        yield f"start.{section} empty", {**base, section: {}}
    yield "prepare rbdm with an iampdm key", {**BASE["prepare"], "algorithm": "rbdm", "parameters": {"horizon": 20}}


CORPUS = list(corpus())


def test_the_schema_and_the_code_agree_on_every_request():
    validator = jsonschema.Draft202012Validator(REQUEST)
    disagree = []
    for label, req in CORPUS:
        by_schema, by_code = validator.is_valid(req), code_accepts(req)
        if by_schema != by_code:
            disagree.append(
                f"{label}: schema {'accepts' if by_schema else 'refuses'}, code {'accepts' if by_code else 'refuses'}"
            )
    assert not disagree, "\n".join(disagree)
    kinds = [code_accepts(r) for _, r in CORPUS]
    assert len(CORPUS) > 300 and 0.2 < sum(kinds) / len(kinds) < 0.8  # both kinds, in earnest


# -- binary messages: a decoder written from binary-messages.json alone ----------------------------

SIZES = {"uint8": "B", "uint16": "H", "uint32": "I", "uint64": "Q", "float64": "d"}


def decode_from_layout(kind: str, payload: bytes):
    """None if the layout's rules refuse the payload, else its fields by name."""
    spec = BINARY["messages"][kind]
    if len(payload) != spec["size"]:
        return None
    out = {}
    for f in spec["fields"]:
        if f["type"] == "pad":
            continue
        if f["type"].startswith("char"):
            out[f["name"]] = payload[f["offset"] : f["offset"] + int(f["type"][5:-1])].decode("latin-1")
        else:
            (out[f["name"]],) = struct.unpack_from("<" + SIZES[f["type"]], payload, f["offset"])
    if out["magic"] != spec["magic"] or out["version"] != BINARY["version"]:
        return None
    floats = [out[f["name"]] for f in spec["fields"] if f["type"] == "float64"]
    limits = spec.get("limits", {})
    if kind in ("tracker", "joystick") and not all(math.isfinite(x) for x in floats):
        return None
    if kind == "tracker":
        if max(abs(out[a]) for a in "xyz") > limits["position_abs_max"]:
            return None
        norm = math.sqrt(sum(out[q] ** 2 for q in ("qw", "qx", "qy", "qz")))
        if not limits["quaternion_norm"][0] <= norm <= limits["quaternion_norm"][1]:
            return None
    if kind == "joystick" and not limits["value"][0] <= out["value"] <= limits["value"][1]:
        return None
    if kind == "vehicle" and (
        out["state"] >= len(spec["codes"]["state"]) or out["color"] >= len(spec["codes"]["color"])
    ):
        return None
    return out


def binary_corpus():
    t = m.TrackerMessage(7, 12.5, 1.0, -2.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    j = m.JoystickMessage(3, 12.5, 0.7)
    v = m.VehicleMessage(9, 3.0, 90, "running", "green", 1.0, 70.0, 8.3, -0.4, 4.0, 0.2, 0.1, 0.5, math.nan, 2.0)
    yield "tracker", m.encode_tracker(t)
    for field, bad in (("x", 1000.5), ("y", -1e9), ("z", math.nan), ("t_src", math.inf), ("qw", 0.5), ("qw", 1.04)):
        yield "tracker", m.encode_tracker(t._replace(**{field: bad}))
    yield "joystick", m.encode_joystick(j)
    for bad in (0.0, 1.0, -0.01, 1.01, math.nan):
        yield "joystick", m.encode_joystick(j._replace(value=bad))
    yield "joystick", m.encode_joystick(j._replace(t_src=math.nan))
    yield "vehicle", m.encode_vehicle(v)
    for kind, good in (
        ("tracker", m.encode_tracker(t)),
        ("joystick", m.encode_joystick(j)),
        ("vehicle", m.encode_vehicle(v)),
    ):
        yield kind, good[:-1]
        yield kind, good + b"\0"
        yield kind, b"XXXX" + good[4:]
        yield kind, good[:4] + struct.pack("<H", 2) + good[6:]
    raw = bytearray(m.encode_vehicle(v))
    raw[6] = 4  # state 4: no such state
    yield "vehicle", bytes(raw)
    raw[6], raw[7] = 1, 4  # color 4
    yield "vehicle", bytes(raw)


DECODE = {"tracker": m.decode_tracker, "joystick": m.decode_joystick, "vehicle": m.decode_vehicle}


def test_a_decoder_from_the_layouts_agrees_with_the_loops():
    cases = list(binary_corpus())
    for kind, payload in cases:
        ours = decode_from_layout(kind, payload)
        try:
            theirs = DECODE[kind](payload)._asdict()
        except m.WireError:
            theirs = None
        assert (ours is None) == (theirs is None), (kind, payload.hex(), ours, theirs)
        if ours is not None:
            if kind == "vehicle":
                ours["state"] = BINARY["messages"]["vehicle"]["codes"]["state"][ours["state"]]
                ours["color"] = (["", *BINARY["messages"]["vehicle"]["codes"]["color"][1:]])[ours["color"]]
            same = {k: ours[k] for k in theirs}
            assert all(same[k] == theirs[k] or (same[k] != same[k] and theirs[k] != theirs[k]) for k in theirs)
    assert sum(decode_from_layout(k, p) is not None for k, p in cases) >= 5


def test_a_bad_request_is_named_by_the_schema_not_none_of_oneof_and_refusals_carry_a_code():
    validator = jsonschema.Draft202012Validator(REQUEST)
    for bad, says in (
        ({"v": 1, "command": "launch"}, "'launch' is not one of"),
        ({"v": 1, "command": "stop", "reason": "x" * 500}, "reason"),
        ({"v": 1, "command": "start", "algorithm": "mpc"}, "'mpc' is not one of"),
    ):
        errors = [e.message + " " + ".".join(map(str, e.absolute_path)) for e in validator.iter_errors(bad)]
        assert errors and any(says in e for e in errors), errors
        assert not any("is not valid under any of the given schemas" in e for e in errors), errors
    reply = json.loads((DOCS / "control-reply.schema.json").read_text())
    session = json.loads((DOCS / "session.schema.json").read_text())
    for code in m.REFUSALS:
        jsonschema.validate({"v": 1, **m.refused(code, "why")}, reply)
        jsonschema.validate({"v": 1, **m.refused(code, "why")}, {**session, "$ref": "#/$defs/command_reply"})
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"v": 1, "ok": False, "error": "no code"}, reply)
    with pytest.raises(ValueError, match="not one of"):
        m.refused("nope", "why")
    wire = (DOCS.parent / "WIRE.md").read_text()
    assert all(f"| `{code}` |" in wire for code in m.REFUSALS)  # every code documented
