"""Real-time scheduling of a node's threads, and the outbox that publishes off the tick's thread.

The tick itself is :func:`experiment.core.loop.step` (pure); its clock and runner are in
:mod:`experiment.lab.clock`, its input slots and watchdog in :mod:`experiment.wire.inputs`.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import traceback
from collections import Counter
from collections.abc import Callable
from contextlib import contextmanager

LOOP_PRIORITY = 20  # SCHED_FIFO priority of a node's deadline thread
SOLVER_PRIORITY = 19  # ... of its solver threads: below the deadline thread, which takes a CPU from them
HELPER_PRIORITY = 10  # ... of every other thread of a real-time node (Zenoh's, the outbox)
SWITCH_INTERVAL = 0.0001  # [s] longest a running thread keeps the GIL from a waiting one (Python: 5 ms)


def realtime_priority(priority: int = LOOP_PRIORITY) -> str:
    """Ask for SCHED_FIFO for the calling thread, as robot controllers do, so that other
    processes on a busy machine cannot delay it; 'normal' if not allowed. The nodes
    sleep between deadlines, so a real-time priority cannot starve the machine."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"fifo:{priority}"
    except (AttributeError, PermissionError, OSError):
        return "normal"


@contextmanager
def normal_priority():
    """The calling thread at normal priority for a while — a solver build holds a CPU for
    seconds and must share it with the machine — and its policy back after."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass
    try:
        yield
    finally:
        try:
            os.sched_setscheduler(0, policy, param)
        except OSError:
            pass


def realtime_process() -> str:
    """Make every thread of this process real-time: call it *before* opening the Zenoh
    session and starting threads, then :func:`realtime_priority` on the deadline thread.

    A real-time loop thread alone is not enough. Every thread that takes the GIL —
    Zenoh's receive threads running the sample callbacks, the outbox — can be preempted
    by ordinary processes while holding it, and the loop then waits for it (priority
    inversion: the 17–38 ms stalls of ``bench bus`` on a loaded machine). New threads
    inherit the policy of the thread that starts them, so this gives Zenoh's threads and
    the outbox SCHED_FIFO below the loop's; a short GIL switch interval bounds how long a
    running helper keeps the loop waiting. It also asks for fast wake-ups."""
    sys.setswitchinterval(SWITCH_INTERVAL)
    priority = realtime_priority(HELPER_PRIORITY)
    return f"{priority}, idle cpus poll" if fast_wakeups() else priority


_wakeup_request: int | None = None  # a file descriptor held for the process's life: closing it ends the request


def fast_wakeups() -> bool:
    """Keep idle CPUs polling instead of halting while this process lives (a PM QoS
    request of 0 µs on /dev/cpu_dma_latency, as cyclictest makes); False if not allowed.

    Every sample crosses several sleeping threads (the sender's network task, the
    receiver's, the callback); a halted virtual CPU takes a trip through the host to
    wake. Measured here: ``bench bus`` latency median 0.31 → 0.13 ms, p99 0.65 → 0.38 ms;
    the demo's slowest IAMPDM tick with Chromium on both pages 5.1–9.4 → 4.5 ms, and its
    deadline misses (all in machine pauses) 7 → 0. Idle CPUs then burn power, which a
    lab's control PC can afford."""
    global _wakeup_request
    if _wakeup_request is None:
        try:
            fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
            os.write(fd, (0).to_bytes(4, sys.byteorder))
            _wakeup_request = fd
        except OSError:
            return False
    return True


class Outbox:
    """A background thread that publishes what the loop hands it, so that no network
    back-pressure ever blocks a tick (the loop thread only enqueues).

    A job that fails is counted by kind — its name and the exception's type, or "full" when
    the queue had no room for it — and the first of each kind is logged with its traceback:
    the loop's health carries the counts (``outbox_dropped``, ``outbox_failures``)."""

    def __init__(
        self, send: Callable[..., None], capacity: int = 10_000, log: Callable[[str], None] | None = None
    ) -> None:
        self.q: queue.Queue = queue.Queue(capacity)
        self.send = send
        self.failures: Counter[str] = Counter()  # "<job>: <exception type>" or "<job>: full"
        self.log = log or (lambda m: print(m, file=sys.stderr, flush=True))
        self.thread = threading.Thread(target=self._run, name="outbox", daemon=True)
        self.thread.start()

    @property
    def dropped(self) -> int:
        """Jobs that did not run to their end: queue full, or failed."""
        return sum(self.failures.values())

    def call(self, fn: Callable[[], None], job: str = "job") -> None:
        """Run ``fn`` on the outbox thread (work too slow for a tick, e.g. statistics); ``job``
        names it in the failure counts."""
        try:
            self.q.put_nowait((job, fn))
        except queue.Full:
            self.failures[f"{job}: full"] += 1  # no log: the loop's thread never writes

    def _run(self) -> None:
        while True:
            item = self.q.get()
            if item is None:
                return
            job, fn = item
            try:
                fn()
            except Exception as e:  # e.g. a closed session at shutdown: counted, the first of a kind logged
                kind = f"{job}: {type(e).__name__}"
                self.failures[kind] += 1
                if self.failures[kind] == 1:
                    self.log(f"outbox: {job} failed ({kind}; later ones only counted):\n{traceback.format_exc()}")

    def close(self, timeout: float = 2.0) -> None:
        self.q.put(None)
        self.thread.join(timeout)
