"""``bench bus``: a 90 Hz tracker stream from this process into a loop node running in
another, over real Zenoh on loopback; the loop node measures what it receives."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from ..lab.runtime import MonotonicClock
from ..wire import bus
from ..wire.bus import ask, free_port
from ..wire.messages import TrackerMessage, encode_tracker


def bench_bus(seconds: float, rate: float = 90.0) -> dict:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    rig = f"bench{os.getpid()}"
    loop = subprocess.Popen(
        [sys.executable, "-m", "experiment", "loop", "--rig", rig, "--listen", endpoint, "--no-preload"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        with bus.session(bus.Endpoints.node([endpoint]), wait=30.0, say=lambda m: None) as s:
            keys = bus.Keys(rig)
            pub = s.declare_publisher(keys.tracker("bench"), express=True)
            if not bus.wait_matching(pub, 30.0):
                raise RuntimeError("the loop node never subscribed")
            before = ask(s, keys, {"command": "stats", "reset": True})
            clock, dt = MonotonicClock(), 1.0 / rate
            n = int(seconds * rate)
            t0 = clock.now()
            for k in range(1, n + 1):
                clock.sleep_until(t0 + k * dt)
                pub.put(encode_tracker(TrackerMessage(k, clock.now(), 0.0, 4.25, 1.0, 1.0, 0.0, 0.0, 0.0)))
            time.sleep(0.3)  # let the last samples arrive
            st = ask(s, keys, {"command": "stats"})
    finally:
        loop.send_signal(signal.SIGINT)
        try:
            loop.wait(10)
        except subprocess.TimeoutExpired:
            loop.kill()
    received = st["inputs"]["tracker"]["accepted"]
    return {
        "latency_ms": {k: st["latency_ms"][k] for k in ("median", "p99", "max")},
        "samples": n,
        "lost": n - received,
        "period_jitter_ms": {k: st["period_jitter_ms"][k] for k in ("median", "p99", "max")},
        "deadline_misses": st["deadline_misses"] - before["deadline_misses"],
        "loop_ticks": st["ticks"],
    }
