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


def test_the_vehicle_message_of_a_tick_record_between_trials_and_after_a_step():
    """One construction for the loop node and a replay: the record's pedestrian, intention and
    light strip, its own vehicle or the one its step led to; between trials only the state."""
    from experiment.core.algorithms import make
    from experiment.core.loop import Trial
    from experiment.core.people import closed_loop_ticks, make_person
    from experiment.wire.messages import vehicle_message

    idle = vehicle_message(5, 2.0, "idle")
    assert idle[:5] == (5, 2.0, 0, "idle", "") and math.isnan(idle.x_veh) and math.isnan(idle.t_end)
    assert decode_vehicle(encode_vehicle(idle))[:5] == idle[:5]
    lit = (k for k in closed_loop_ticks(Trial(make("rbdm"), ehmi=True), make_person("crossing", 0)) if k.record.ehmi)
    tick = next(lit)
    r, w = tick.record, tick.world
    seen = vehicle_message(6, 3.0, "running", r, "red", 9.5)
    assert seen == VehicleMessage(
        6, 3.0, r.tick, "running", "red", r.t, r.x_veh, r.v_veh, r.a_veh, r.y_ped, r.v_ped, r.x_ped, r.intention,
        9.5, float(r.ehmi),
    )  # fmt: skip
    after = vehicle_message(6, 3.0, "running", r, "red", math.nan, (w.tick, w.tick / 90.0, w.vehicle))
    assert after.tick == r.tick + 1 and (after.x_veh, after.v_veh, after.a_veh) == tuple(w.vehicle)
    assert after.ehmi == float(w.ehmi) == float(r.ehmi) and after.y_ped == r.y_ped


def test_the_pedestrians_message_round_trips_and_refuses_what_is_not_a_group():
    from experiment.wire.messages import PedestriansMessage, Walker, decode_pedestrians, encode_pedestrians

    m = PedestriansMessage(5, 12.5, 90, (Walker(0.0, 4.25, 1.0, "near"), Walker(0.8, -4.25, 0.3, "opposite")))
    payload = encode_pedestrians(m)
    assert len(payload) == 124 and decode_pedestrians(payload) == m
    with pytest.raises(WireError) as e:
        decode_pedestrians(payload[:-1])
    assert e.value.reason == "size"
    bad = bytearray(payload)
    bad[6] = 5  # five pedestrians
    with pytest.raises(WireError) as e:
        decode_pedestrians(bytes(bad))
    assert e.value.reason == "range"
    with pytest.raises(WireError) as e:  # the second pedestrian's x is NaN
        decode_pedestrians(
            encode_pedestrians(m._replace(pedestrians=(m.pedestrians[0], Walker(math.nan, 0, 0, "near"))))
        )
    assert e.value.reason == "nonfinite"
    with pytest.raises(WireError) as e:
        decode_pedestrians(encode_pedestrians(m._replace(pedestrians=(Walker(0.0, 0.0, 1.5, "near"),))))
    assert e.value.reason == "range"
