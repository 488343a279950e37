import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from experiment.wire.messages import (
    JoystickMessage,
    TrackerMessage,
    VehicleMessage,
    WireError,
    decode_joystick,
    decode_json,
    decode_tracker,
    decode_vehicle,
    encode_joystick,
    encode_json,
    encode_tracker,
    encode_vehicle,
)

T = TrackerMessage(7, 12.5, 0.1, 4.2, 1.0, 1.0, 0.0, 0.0, 0.0)
J = JoystickMessage(8, 12.5, 0.75)


def test_round_trips():
    assert decode_tracker(encode_tracker(T)) == T
    assert decode_joystick(encode_joystick(J)) == J
    v = VehicleMessage(3, 1.0, 90, "running", "blue", 1.0, 70.0, 8.33, -0.5, 4.2, 0.0, 0.1, 1.0, math.nan)
    back = decode_vehicle(encode_vehicle(v))
    assert back[:13] == v[:13] and math.isnan(back.t_end)
    assert decode_json(encode_json({"a": math.nan, "b": (1, 2)})) == {"v": 1, "a": None, "b": [1, 2]}


@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"", "size"),
        (encode_tracker(T)[:-1], "size"),
        (b"XXXX" + encode_tracker(T)[4:], "magic"),
        (encode_tracker(T)[:4] + struct.pack("<H", 2) + encode_tracker(T)[6:], "version"),
        (encode_tracker(T._replace(x=math.nan)), "nonfinite"),
        (encode_tracker(T._replace(y=math.inf)), "nonfinite"),
        (encode_tracker(T._replace(x=5000.0)), "range"),
        (encode_tracker(T._replace(qw=0.0)), "range"),
        (encode_joystick(J), "size"),  # a joystick message on the tracker key
    ],
)
def test_bad_tracker_payloads_are_rejected_with_a_reason(payload, reason):
    with pytest.raises(WireError) as e:
        decode_tracker(payload)
    assert e.value.reason == reason


@pytest.mark.parametrize("value, reason", [(1.5, "range"), (-0.1, "range"), (math.nan, "nonfinite")])
def test_bad_joystick_values(value, reason):
    with pytest.raises(WireError) as e:
        decode_joystick(encode_joystick(J._replace(value=value)))
    assert e.value.reason == reason


@given(st.binary(max_size=200))
def test_random_bytes_only_ever_raise_wire_errors(data):
    for decode in (decode_tracker, decode_joystick, decode_vehicle, decode_json):
        try:
            decode(data)
        except WireError:
            pass


def test_message_sizes_are_the_documented_ones():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "WIRE.md").read_text()
    v = VehicleMessage(1, 0.0, 0, "idle", "", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for name, payload in (
        ("Tracker", encode_tracker(T)),
        ("Joystick", encode_joystick(J)),
        ("Vehicle", encode_vehicle(v)),
    ):
        assert f"**{name}** — {len(payload)} bytes" in doc
