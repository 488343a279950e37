"""Blinding against a stopwatch: on a secure rig, a listener with the participant's view's
certificate times every vehicle message's arrival against its stamp. IAMPDM computes on
its decision ticks (message tick ≡ 1 mod 9) far longer than RBDM or NIA; since the loop
sends each tick's message at the next tick's deadline, no color's arrival times may show it.

Statistics, per color: the median arrival offset on decision ticks minus that on the other
ticks of the same trials (drift-free), which must be within 0.3 ms of zero and of the other
colors' (RBDM's and NIA's differ by under 0.02 ms; IAMPDM's compute, when it showed, made
it 2.7 ms); and the decision ticks' median offset itself, within 0.75 ms across colors (one
trial per color: trials differ by up to 0.2 ms of wake-up drift whatever the algorithm)."""

import os
import random
import time

import numpy as np
import pytest

from experiment.wire import bus
from experiment.wire.bus import ask, free_port
from experiment.wire.messages import decode_vehicle
from tests.lab.conftest import loop_and_participant, tls

ALGORITHMS = {"red": "iampdm", "green": "rbdm", "blue": "nia"}
TRIAL_S = 3.0  # [s] of each trial: 30 decision ticks per trial
ROUNDS = 1  # trials per color


@pytest.mark.realtime  # the vehicle's arrival times are the measurement
def test_no_color_shows_its_algorithms_compute_in_the_arrival_times_of_the_vehicle(certs, tmp_path, rig):
    name, endpoint = f"t{os.getpid()}x{random.randrange(1 << 30)}", f"tls/127.0.0.1:{free_port()}"
    keys = bus.Keys(name)
    loop_and_participant(rig, certs, name, endpoint)
    node = lambda role: bus.session(  # noqa: E731
        bus.Endpoints.node([endpoint], tls=tls(certs, role)), wait=30.0, say=lambda m: None
    )
    arrivals: list[tuple[float, bytes]] = []
    try:
        with node("session") as s, node("view") as view:
            sub = view.declare_subscriber(
                keys.vehicle, lambda sample: arrivals.append((time.monotonic(), sample.payload.to_bytes()))
            )
            ask(s, keys, {"command": "status"}, timeout=60.0)
            for n in range(ROUNDS * len(ALGORITHMS)):
                color = list(ALGORITHMS)[n % len(ALGORITHMS)]
                start = {"command": "start", "trial_id": f"T{n}", "algorithm": ALGORITHMS[color]}
                start |= {"scenario": "crossing", "color": color}
                deadline = time.monotonic() + 30
                while not (reply := ask(s, keys, start))["ok"]:
                    assert time.monotonic() < deadline, reply
                    time.sleep(0.1)
                time.sleep(TRIAL_S)
                ask(s, keys, {"command": "stop", "reason": "timed enough"})
                time.sleep(0.3)
            sub.undeclare()
    finally:
        codes = rig.stop()
    assert codes == [0, 0], (tmp_path / "loop.log").read_text()
    offsets: dict[tuple[str, bool], list[float]] = {}
    for rx, payload in list(arrivals):
        m = decode_vehicle(payload)
        if m.state == "running" and m.color:
            offsets.setdefault((m.color, m.tick % 9 == 1), []).append((rx - m.t_src) * 1e3)
    stat = {k: (float(np.median(v)), float(np.percentile(v, 99)), len(v)) for k, v in offsets.items()}
    told = "; ".join(
        f"{c} ({ALGORITHMS[c]}) decision ticks median {stat[c, True][0]:.3f} ms p99 {stat[c, True][1]:.3f} ms "
        f"(n {stat[c, True][2]}), other ticks median {stat[c, False][0]:.3f} ms"
        for c in ALGORITHMS
    )
    print(told)
    lag = {c: stat[c, True][0] - stat[c, False][0] for c in ALGORITHMS}  # what a decision adds to the arrival
    for c in ALGORITHMS:
        assert stat[c, True][2] >= 0.8 * ROUNDS * TRIAL_S * 10, told  # every trial's decision ticks heard
        assert abs(lag[c]) < 0.3, told
    assert max(lag.values()) - min(lag.values()) < 0.3, told
    medians = [stat[c, True][0] for c in ALGORITHMS]
    assert max(medians) - min(medians) < 0.75, told
