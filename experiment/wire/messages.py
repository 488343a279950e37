"""The versioned wire schema (docs/WIRE.md), and validation of every field.

The 90 Hz streams (tracker, joystick, vehicle) are fixed-size little-endian
structs: cheap to decode and to check, and easy to write from a game engine or a
driving simulator. Trial control, events and health are JSON objects. Every
message carries the schema version, a sequence number and the sender's
timestamp; a payload that fails any check raises :class:`WireError` with a short
reason, which the receiver counts — it never reaches the loop.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import re
import struct
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

from ..core.scene import COLORS as SCENE_COLORS

if TYPE_CHECKING:
    from ..core.group import CompanionTick
    from ..core.loop import TickRecord

VERSION = 1

_TRACKER = struct.Struct("<4sHxxQd3d4d")  # magic, version, seq, t_src, position xyz, orientation wxyz
_JOYSTICK = struct.Struct("<4sHxxQdd")  # magic, version, seq, t_src, value
_PAD = struct.Struct("<4sHxxQddd")  # magic, version, seq, t_src, right, up: a gamepad's stick or d-pad
_VEHICLE = struct.Struct("<4sHBBQdI10d")  # magic, version, state, color, seq, t_src, tick, 10 doubles
TRACKER_MAGIC, JOYSTICK_MAGIC, VEHICLE_MAGIC, PAD_MAGIC = b"HILT", b"HILJ", b"HILV", b"HILP"
MAX_PEDESTRIANS = 4  # in one interaction (core/group.py: the first and up to three companions)
_PEDESTRIANS = struct.Struct(f"<4sHBBQdI{3 * MAX_PEDESTRIANS}d")  # magic, version, count, kerbs, seq, t_src, tick
PEDESTRIANS_MAGIC = b"HILW"
MAX_POSITION = 1000.0  # [m] a tracker position beyond this is garbage
COLORS = ("", *SCENE_COLORS)  # "": no trial
VEHICLE_STATES = ("idle", "running", "minimal_risk", "ended")
RIG_PATTERN = re.compile(r"^[A-Za-z0-9_-]{1,32}\Z")  # one chunk of the keys hil/<rig>/...
STOP_REASON = re.compile(r"^[A-Za-z0-9_ .:-]{1,64}\Z")  # a stop request's reason, kept in the end reason
# between the session and the browser views (docs/WIRE.md, "Session")
SESSION_PHASES = (
    "idle",
    "preflight",
    "joystick_check",
    "instruction",
    "trial",
    "after_trial",
    "paused",
    "questionnaire",
    "done",
)
SESSION_COMMANDS = ("start", "repeat", "pause", "resume", "quit")  # the monitor's buttons, as the terminal's prompt
ITEM_TYPES = ("scale", "choice", "text")  # a questionnaire item's input
MAX_ANSWER_TEXT = 2000  # [characters] of a free-text answer
MAX_SCALE_STEPS = 100  # a scale item spans at most this many values: the page shows one button per value


class WireError(ValueError):
    """A payload that is not a valid message; ``reason`` is one of the counted kinds."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


# Why a request or an answer is refused: the ``code`` beside the ``error`` text of every
# ``{"ok": false}`` reply (docs/WIRE.md). A client decides on the code; the text is for people.
REFUSALS = {
    "malformed": "not a valid message (JSON, an object, v = 1)",
    "bad_request": "a field's value is not allowed; the text names the field and what is",
    "unknown_command": "no such command; the text lists the allowed ones",
    "busy": "the loop node cannot do it now (a trial runs, a solver is being built, too many builds)",
    "not_running": "stop: no trial is running",
    "inputs_silent": "start: the participant's devices are silent (the reply's stale names which)",
    "solver_failed": "prepare: building the solver failed",
    "not_now": "the session does not wait for this command now; the text says what it waits for",
    "wrong_trial": "repeat: it names another trial than the last that ended",
    "not_asked": "an answer to an item not asked now, or with another nonce",
    "invalid_answer": "the value is not one the item takes; the text says which are",
    "internal": "the node failed to handle a valid request (a bug: its log says more)",
}


def refused(code: str, error: str, **extra: Any) -> dict[str, Any]:
    """A refusal reply's fields, with its stable code."""
    if code not in REFUSALS:
        raise ValueError(f"refusal code {code!r} is not one of {', '.join(REFUSALS)}")
    return {"ok": False, "code": code, "error": error, **extra}


class TrackerMessage(NamedTuple):
    seq: int
    t_src: float  # [s] sender's clock
    x: float  # [m] room coordinates
    y: float
    z: float
    qw: float
    qx: float
    qy: float
    qz: float


class JoystickMessage(NamedTuple):
    seq: int
    t_src: float  # [s]
    value: float  # crossing intention in [0, 1]


class PadMessage(NamedTuple):
    """Where a gamepad's stick or d-pad points, for answering at the wall (never the loop's input)."""

    seq: int
    t_src: float  # [s]
    right: float  # [-1, 1] the stick or d-pad to the right (positive) or left
    up: float  # [-1, 1] up (positive) or down


class VehicleMessage(NamedTuple):
    """What every observer may see of the vehicle: never which algorithm drives it."""

    seq: int
    t_src: float  # [s] loop's monotonic clock at publication
    tick: int
    state: str  # one of VEHICLE_STATES
    color: str  # "", red, green, blue
    t: float  # [s] trial time
    x_veh: float  # [m]
    v_veh: float  # [m/s]
    a_veh: float  # [m/s²]
    y_ped: float  # [m] estimated
    v_ped: float  # [m/s]
    x_ped: float  # [m] along the road
    intention: float
    t_end: float  # [s] NaN until an agent left the collision zone
    ehmi: float = 0.0  # the light strip's state code (core.ehmi.Ehmi): 0 off, 1 cruising, 2 yielding, 3 about to go


def vehicle_message(
    seq: int,
    now: float,
    state: str,
    seen: TickRecord | None = None,
    color: str = "",
    t_end: float = math.nan,
    after: tuple[int, float, tuple[float, float, float]] | None = None,
) -> VehicleMessage:
    """The vehicle message at ``now``, the loop node's and a replay's: the trial's tick and time,
    the vehicle's (x, v, a), and of tick record ``seen`` the pedestrian as estimated, the
    intention and the light strip; between trials (no record) nothing but the state.

    The tick, time and vehicle are ``seen``'s own, or ``after`` its step (the loop node tells
    the state the step led to: what the world looks like now)."""
    if seen is None:
        return VehicleMessage(seq, now, 0, state, "", math.nan, math.nan, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0, math.nan)
    tick, t, (x, v, a) = after if after is not None else (seen.tick, seen.t, (seen.x_veh, seen.v_veh, seen.a_veh))
    return VehicleMessage(
        seq, now, tick, state, color, t, x, v, a, seen.y_ped, seen.v_ped, seen.x_ped, seen.intention, t_end,
        float(seen.ehmi),
    )  # fmt: skip


def _check_header(payload: bytes, layout: struct.Struct, magic: bytes) -> tuple[Any, ...]:
    if not isinstance(payload, (bytes, bytearray, memoryview)):
        raise WireError("type", type(payload).__name__)
    if len(payload) != layout.size:
        raise WireError("size", f"{len(payload)} bytes, expected {layout.size}")
    fields = layout.unpack(payload)
    if fields[0] != magic:
        raise WireError("magic", repr(fields[0]))
    if fields[1] != VERSION:
        raise WireError("version", f"{fields[1]}, expected {VERSION}")
    return fields


def encode_tracker(m: TrackerMessage) -> bytes:
    return _TRACKER.pack(TRACKER_MAGIC, VERSION, m.seq, m.t_src, m.x, m.y, m.z, m.qw, m.qx, m.qy, m.qz)


def decode_tracker(payload: bytes) -> TrackerMessage:
    f = _check_header(payload, _TRACKER, TRACKER_MAGIC)
    m = TrackerMessage(*f[2:])
    if not all(math.isfinite(v) for v in m[1:]):
        raise WireError("nonfinite")
    if max(abs(m.x), abs(m.y), abs(m.z)) > MAX_POSITION:
        raise WireError("range", "position")
    norm = math.sqrt(m.qw * m.qw + m.qx * m.qx + m.qy * m.qy + m.qz * m.qz)
    if not 0.9 <= norm <= 1.1:
        raise WireError("range", f"orientation norm {norm:.3f}")
    return m


def encode_joystick(m: JoystickMessage) -> bytes:
    return _JOYSTICK.pack(JOYSTICK_MAGIC, VERSION, m.seq, m.t_src, m.value)


def encode_pad(m: PadMessage) -> bytes:
    return _PAD.pack(PAD_MAGIC, VERSION, m.seq, m.t_src, m.right, m.up)


def decode_pad(payload: bytes) -> PadMessage:
    f = _check_header(payload, _PAD, PAD_MAGIC)
    m = PadMessage(*f[2:])
    if not (math.isfinite(m.t_src) and math.isfinite(m.right) and math.isfinite(m.up)):
        raise WireError("nonfinite")
    if not (-1.0 <= m.right <= 1.0 and -1.0 <= m.up <= 1.0):
        raise WireError("range", f"pad ({m.right}, {m.up})")
    return m


def decode_joystick(payload: bytes) -> JoystickMessage:
    f = _check_header(payload, _JOYSTICK, JOYSTICK_MAGIC)
    m = JoystickMessage(*f[2:])
    if not (math.isfinite(m.t_src) and math.isfinite(m.value)):
        raise WireError("nonfinite")
    if not 0.0 <= m.value <= 1.0:
        raise WireError("range", f"value {m.value}")
    return m


def encode_vehicle(m: VehicleMessage) -> bytes:
    return _VEHICLE.pack(
        VEHICLE_MAGIC,
        VERSION,
        VEHICLE_STATES.index(m.state),
        COLORS.index(m.color),
        m.seq,
        m.t_src,
        m.tick,
        m.t,
        m.x_veh,
        m.v_veh,
        m.a_veh,
        m.y_ped,
        m.v_ped,
        m.x_ped,
        m.intention,
        m.t_end,
        m.ehmi,
    )


def decode_vehicle(payload: bytes) -> VehicleMessage:
    f = _check_header(payload, _VEHICLE, VEHICLE_MAGIC)
    state, color = f[2], f[3]
    if state >= len(VEHICLE_STATES) or color >= len(COLORS):
        raise WireError("range", "state or color")
    return VehicleMessage(f[4], f[5], f[6], VEHICLE_STATES[state], COLORS[color], *f[7:])


class Walker(NamedTuple):
    """One pedestrian as a view draws them: where they stand in the scene, their intention, their kerb."""

    x: float  # [m] scene x, along the road
    y: float  # [m] scene y (positive on the first pedestrian's kerb): as drawn, not mirrored
    intention: float
    kerb: str  # "near" or "opposite" (core.group.SIDES)


class PedestriansMessage(NamedTuple):
    """Every pedestrian of a trial of several (``hil/<rig>/pedestrians``), in the loop's order:
    sent with the vehicle message of the same tick, only while such a trial runs."""

    seq: int
    t_src: float  # [s] the loop's monotonic clock at publication
    tick: int
    pedestrians: tuple[Walker, ...]


def pedestrians_message(
    seq: int, now: float, tick: int, first: TickRecord, rows: Sequence[CompanionTick], kerbs: Sequence[str]
) -> PedestriansMessage:
    """The pedestrians message of a tick of a trial of several, the loop node's and a replay's:
    each drawn where they stand, the first as in its tick record ``first``, each further one as
    in their row of that tick (``rows``, in order; ``kerbs``, theirs), the opposite kerb's
    mirrored back (a row's ``y_ped`` is their distance to the conflict point from their kerb)."""
    walkers = [Walker(first.x_ped, first.y_ped, first.intention, "near")]
    for r, kerb in zip(rows, kerbs, strict=True):
        walkers.append(Walker(r.x_ped, -r.y_ped if kerb == "opposite" else r.y_ped, r.intention, kerb))
    return PedestriansMessage(seq, now, tick, tuple(walkers))


def encode_pedestrians(m: PedestriansMessage) -> bytes:
    if not 1 <= len(m.pedestrians) <= MAX_PEDESTRIANS:
        raise ValueError(f"{len(m.pedestrians)} pedestrians; allowed: 1 to {MAX_PEDESTRIANS}")
    values = [math.nan] * (3 * MAX_PEDESTRIANS)
    kerbs = 0
    for i, w in enumerate(m.pedestrians):
        values[3 * i : 3 * i + 3] = (w.x, w.y, w.intention)
        kerbs |= (w.kerb == "opposite") << i
    return _PEDESTRIANS.pack(PEDESTRIANS_MAGIC, VERSION, len(m.pedestrians), kerbs, m.seq, m.t_src, m.tick, *values)


def decode_pedestrians(payload: bytes) -> PedestriansMessage:
    f = _check_header(payload, _PEDESTRIANS, PEDESTRIANS_MAGIC)
    count, kerbs, seq, t_src, tick, values = f[2], f[3], f[4], f[5], f[6], f[7:]
    if not 1 <= count <= MAX_PEDESTRIANS or kerbs >> count:
        raise WireError("range", f"{count} pedestrians, kerbs {kerbs:#x}")
    walkers = []
    for i in range(count):
        x, y, intention = values[3 * i : 3 * i + 3]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(intention)):
            raise WireError("nonfinite", f"pedestrian {i + 1}")
        if max(abs(x), abs(y)) > MAX_POSITION or not 0.0 <= intention <= 1.0:
            raise WireError("range", f"pedestrian {i + 1}")
        walkers.append(Walker(x, y, intention, "opposite" if kerbs >> i & 1 else "near"))
    if not math.isfinite(t_src):
        raise WireError("nonfinite", "t_src")
    return PedestriansMessage(seq, t_src, tick, tuple(walkers))


def json_safe(obj: Any) -> Any:
    """Plain JSON data: NaN and infinities become null, tuples lists, named tuples objects."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if hasattr(obj, "_asdict"):
        return json_safe(obj._asdict())
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item"):  # numpy scalars
        return json_safe(obj.item())
    return obj


def encode_json(obj: dict[str, Any]) -> bytes:
    """A JSON message (control, event, health) stamped with the schema version."""
    return json.dumps(json_safe({"v": VERSION, **obj}), allow_nan=False).encode()


def decode_json(payload: bytes) -> dict[str, Any]:
    try:
        obj = json.loads(bytes(payload).decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise WireError("json", str(e)) from e
    if not isinstance(obj, dict):
        raise WireError("json", "not an object")
    if obj.get("v") != VERSION or isinstance(obj.get("v"), bool):  # true == 1 in Python, not in JSON
        raise WireError("version", f"{json.dumps(obj.get('v'))}, expected {VERSION}")  # JSON's words, not Python's
    return obj


def seal(key: bytes, payload: bytes) -> bytes:
    """The tag that proves a trial's tick batch or event comes from the loop node that
    accepted the trial: HMAC-SHA256 of the exact payload under the trial's key (sent in
    the Zenoh attachment, so the JSON stays as documented)."""
    return hmac.new(key, payload, hashlib.sha256).digest()


def authentic(key: bytes, payload: bytes, tag: bytes | None) -> bool:
    """Whether ``tag`` seals ``payload`` under ``key`` (compared in constant time)."""
    return tag is not None and hmac.compare_digest(seal(key, payload), tag)


def trial_number(idx: int) -> int:
    """A trial's number for people — terminal, monitor, plan, replay, show: plan index + 1."""
    return idx + 1
