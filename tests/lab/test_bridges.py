import math
import threading

from experiment.lab.bridges import TriggerMapping, intention_from_raw, pose_from_matrix, pump, run_gamepad_bridge
from experiment.lab.clock import SimClock
from experiment.wire import bus
from experiment.wire.bus import free_port
from experiment.wire.messages import decode_joystick, decode_pad


def test_trigger_scaling_with_calibration_and_dead_zone():
    m = TriggerMapping(released=-1.0, pressed=1.0, dead_zone=0.05)
    assert intention_from_raw(-1.0, m) == 0.0 and intention_from_raw(1.0, m) == 1.0
    assert intention_from_raw(-0.95, m) == 0.0  # resting noise reads as no intention
    assert math.isclose(intention_from_raw(0.0, m), (0.5 - 0.05) / 0.95)
    assert intention_from_raw(3.0, m) == 1.0 and intention_from_raw(float("nan"), m) == 0.0
    inverted = TriggerMapping(released=1.0, pressed=-1.0)
    assert intention_from_raw(-1.0, inverted) == 1.0
    assert intention_from_raw(1, TriggerMapping(source="button")) == 1.0


def test_pose_from_openvr_matrix():
    identity = [[1, 0, 0, 0.5], [0, 1, 0, 1.0], [0, 0, 1, -2.0]]
    assert pose_from_matrix(identity) == (0.5, 2.0, 1.0, 1.0, 0.0, 0.0, 0.0)  # z back -> room y forward
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)  # a quarter turn about OpenVR's y (up) ...
    q = pose_from_matrix([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0]])[3:]
    assert math.isclose(q[0], math.sqrt(0.5)) and math.isclose(q[3], math.sqrt(0.5))  # ... is one about room z
    assert abs(q[1]) < 1e-12 and abs(q[2]) < 1e-12


def test_pump_skips_lost_readings_and_survives_device_errors():
    readings = iter([0.1, None, OSError("usb"), 0.4])

    def read():
        r = next(readings)
        if isinstance(r, Exception):
            raise r
        return r

    out = []
    counts = pump(read, lambda seq, t, v: out.append((seq, v)), clock=SimClock(), ticks=4)
    assert out == [(1, 0.1), (4, 0.4)] and counts["skipped"] == 1 and counts["errors"] == 1


def test_gamepad_bridge_publishes_the_scaled_intention_over_zenoh():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with bus.session(bus.Endpoints.hub([endpoint])) as hub:
        sub = hub.declare_subscriber(bus.Keys("br").joystick("pad"), bus.fifo(1000))
        sticks = hub.declare_subscriber(bus.Keys("br").pad("pad"), bus.fifo(1000))
        raw = iter([-1.0] * 30 + [1.0] * 1000)
        t = threading.Thread(
            target=run_gamepad_bridge,
            args=(lambda: next(raw), TriggerMapping(), "br", bus.Endpoints.node([endpoint]), "pad"),
            kwargs={"duration": 1.5, "stick": lambda: (-1.0, 0.5)},
        )
        t.start()
        t.join(10)
        values = []
        while (s := sub.try_recv()) is not None:
            values.append(decode_joystick(s.payload.to_bytes()).value)
        pads = []
        while (s := sticks.try_recv()) is not None:
            pads.append(decode_pad(s.payload.to_bytes())[2:])
    assert values and values[-1] == 1.0 and 0.0 in values
    assert pads and set(pads) == {(-1.0, 0.5)}  # the stick beside the trigger, for answering at the wall
    assert 45 <= len(values) <= 140  # about 90 Hz for 1.5 s, minus the connection time (and any matching delay)


def test_calibration_takes_the_first_reading_as_released_and_the_farthest_as_pressed():
    from experiment.lab.bridges import calibrate

    values = iter([-1.0, -0.98, 0.2, 0.97, 0.4, -1.0] + [-1.0] * 1000)
    lo, hi, released, pressed = calibrate(lambda: next(values), 0.055, clock=SimClock())
    assert (lo, hi, released, pressed) == (-1.0, 0.97, -1.0, 0.97)
