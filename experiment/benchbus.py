"""``bench bus``: a 90 Hz tracker stream from this process into a loop node running in
another, over real Zenoh on loopback; the loop node measures what it receives."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

from . import bus
from .messages import TrackerMessage, decode_json, encode_json, encode_tracker
from .runtime import MonotonicClock


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def ask(s, keys: bus.Keys, command: dict, timeout: float = 5.0) -> dict:
    """One request to the loop node's queryable; retried while the node is not yet
    known to this session (a queryable declared moments ago)."""
    deadline = time.monotonic() + timeout
    while True:
        replies = bus.query(s, keys.trial_control, encode_json(command), min(1.0, timeout))
        if replies:
            return decode_json(replies[0])
        if time.monotonic() >= deadline:
            raise ConnectionError(f"no reply from the loop node on {keys.trial_control}")
        time.sleep(0.05)


def bench_bus(seconds: float, rate: float = 90.0) -> dict:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    rig = f"bench{os.getpid()}"
    loop = subprocess.Popen([sys.executable, "-m", "experiment", "loop", "--rig", rig, "--listen", endpoint,
                             "--no-preload"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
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
    return {"latency_ms": {k: st["latency_ms"][k] for k in ("median", "p99", "max")},
            "samples": n, "lost": n - received,
            "period_jitter_ms": {k: st["period_jitter_ms"][k] for k in ("median", "p99", "max")},
            "deadline_misses": st["deadline_misses"] - before["deadline_misses"],
            "loop_ticks": st["ticks"]}
