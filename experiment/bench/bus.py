"""``bench bus``: a 90 Hz tracker stream from this process into a loop node running in
another, over real Zenoh on loopback; the loop node measures what it receives.

The publisher is built as the device bridges are (absolute deadlines, real-time
scheduling when allowed), so the numbers are those of the lab's own path."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from ..lab.clock import Runner
from ..lab.runtime import realtime_priority, realtime_process
from ..lab.witness import Witness, merged, unexplained
from ..wire import bus
from ..wire.bus import ask, free_port
from ..wire.messages import TrackerMessage, encode_tracker


def _stolen_ms() -> float:
    """CPU time the hypervisor took from this (virtual) machine so far, all cores [ms]."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return 1e3 * int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def bench_bus(seconds: float, rate: float = 90.0, realtime: bool = True) -> dict:
    """Stream for ``seconds``; latency, loss, the loop's period jitter and deadline misses."""
    witness = Witness()  # first: its process must not inherit this one's real-time policy
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    rig = f"bench{os.getpid()}"
    loop = subprocess.Popen(
        [sys.executable, "-m", "experiment", "loop", "--rig", rig, "--listen", endpoint, "--no-preload"]
        + ([] if realtime else ["--no-realtime"]),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    if realtime:
        realtime_process()  # after the loop node started: it must not inherit this process's policy
    try:
        with bus.session(bus.Endpoints.node([endpoint]), wait=30.0, say=lambda m: None) as s:
            keys = bus.Keys(rig)
            pub = s.declare_publisher(keys.tracker("bench"), express=True, priority=bus.Priority.REAL_TIME)
            if not bus.wait_matching(pub, 30.0):
                raise RuntimeError("the loop node never subscribed")
            before = ask(s, keys, {"command": "stats", "reset": True})
            runner, sent, stolen, t_start = Runner(rate, keep=1), [0], _stolen_ms(), time.monotonic()

            def tick(k: int, now: float) -> None:
                pub.put(encode_tracker(TrackerMessage(k + 1, now, 0.0, 4.25, 1.0, 1.0, 0.0, 0.0, 0.0)))
                sent[0] += 1

            if realtime:
                realtime_priority()
            runner.run(tick, max_ticks=int(seconds * rate))
            time.sleep(0.3)  # let the last samples arrive
            st = ask(s, keys, {"command": "stats"})
            stolen = _stolen_ms() - stolen
    finally:
        witness.close()
        loop.send_signal(signal.SIGINT)
        try:
            loop.wait(10)
        except subprocess.TimeoutExpired:
            loop.kill()
    received = st["inputs"]["tracker"]["accepted"]
    pauses = merged(witness.pauses(since=t_start))
    misses = [tuple(w) for w in st["miss_windows"]]
    return {
        "latency_ms": {k: st["latency_ms"][k] for k in ("median", "p99", "max")},
        "samples": sent[0],
        "lost": sent[0] - received,
        "publisher_missed": runner.timing.missed,  # deadlines the publisher skipped (not sent, not lost)
        "period_jitter_ms": {k: st["period_jitter_ms"][k] for k in ("median", "p99", "max")},
        "deadline_misses": st["deadline_misses"] - before["deadline_misses"],
        "misses_outside_pauses": len(unexplained(misses, pauses, 1.0 / rate)),
        "machine_pauses": {
            "n": len(pauses),
            "longest_ms": max((b - a for a, b in pauses), default=0.0) * 1e3,
            "total_ms": sum(b - a for a, b in pauses) * 1e3,
        },
        "loop_ticks": st["ticks"],
        "stolen_ms": stolen,  # a virtual machine's vCPUs descheduled by the host, as far as its kernel knows
        "load": os.getloadavg()[0],
    }
