"""The real-time side of the loop: clocks, deadlines, input slots, the watchdog, and
the loop node that serves trials over Zenoh.

The tick itself is :func:`experiment.core.loop.step` (pure). Around it the runner keeps
absolute deadlines on a monotonic clock, records each tick's lateness and compute
time, and skips missed deadlines instead of bursting them (as ros2_control does); the
tick is told its deadline's index, so a node can simulate what the skipped ticks
would have done and keep its time equal to wall time.
"""

from __future__ import annotations

import math
import os
import queue
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.loop import Inputs, JoystickSample, TrackerSample, step
from ..wire.messages import WireError, decode_joystick, decode_tracker


class MonotonicClock:
    """The lab's clock: seconds of ``time.monotonic``; sleeps to absolute deadlines."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, deadline: float) -> None:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            time.sleep(left if left > 0.0005 else 0.0)  # the last half ms: yield instead of oversleeping


class SimClock:
    """A simulated clock for tests and headless sessions: sleeping only advances it."""

    def __init__(self, t0: float = 0.0):
        self.t = t0

    def now(self) -> float:
        return self.t

    def sleep_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline)


LOOP_PRIORITY = 20  # SCHED_FIFO priority of a node's deadline thread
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


RESTART_GAP = 1.0  # [s] a device silent this long may restart its sequence numbers
RESYNC = 3  # samples in a row, increasing but below the accepted sequence: a restarted sender


class InputSlot:
    """The latest *valid* sample of one input, fed from a drained channel.

    Each payload is decoded and validated; rejects are counted by reason, never
    raised. Without a named device the slot follows the first device it hears and
    counts the others as ignored, so two trackers are never mixed; only when the
    followed device has been silent for over a second does it follow another.

    Sequence numbers must increase. A sender that restarts (or a single spoofed sample
    with a huge number) leaves the real stream below the accepted one: after
    ``RESYNC`` increasing samples of it the slot follows it again, so one stray
    packet costs at most ``RESYNC - 1`` samples, never a second of them."""

    def __init__(self, kind: str, decode: Callable[[bytes], Any], device: str | None = None):
        self.kind, self.decode, self.device = kind, decode, device
        self.named = device is not None
        self.latest: Any = None
        self.last_rx = -math.inf  # [s] receive time of the latest valid sample
        self.last_seq = -1
        self.accepted = 0
        self.rejected: Counter[str] = Counter()
        self.ignored: Counter[str] = Counter()
        self.switches = 0
        self.resyncs = 0
        self._behind = (-1, 0)  # a stream below the accepted sequence: its last seq, its run length

    def offer(self, device: str, payload: bytes, rx: float) -> bool:
        if self.device is not None and device != self.device:
            if self.named or rx - self.last_rx <= RESTART_GAP:
                self.ignored[device] += 1
                return False
            self.device, self.last_seq = None, -1  # the followed device is gone: follow this one
            self.switches += 1
        try:
            m = self.decode(payload)
        except WireError as e:
            self.rejected[e.reason] += 1
            return False
        if self.device is None:
            self.device = device
        if m.seq <= self.last_seq and rx - self.last_rx < RESTART_GAP:
            last, run = self._behind
            self._behind = (m.seq, run + 1 if m.seq > last else 1)
            if self._behind[1] < RESYNC:
                self.rejected["duplicate" if m.seq == self.last_seq else "order"] += 1
                return False
            self.resyncs += 1
        self._behind = (-1, 0)
        self.latest, self.last_rx, self.last_seq = m, rx, m.seq
        self.accepted += 1
        return True

    def silent_for(self, now: float) -> float:
        return now - self.last_rx

    def counts(self) -> dict:
        return {
            "accepted": self.accepted,
            "rejected": sum(self.rejected.values()),
            "by_reason": dict(self.rejected),
            "ignored": dict(self.ignored),
            "device": self.device,
            "switches": self.switches,
            "resyncs": self.resyncs,
        }


@dataclass(frozen=True)
class Watchdog:
    tracker_timeout: float = 0.1  # [s]
    joystick_timeout: float = 0.5  # [s]

    def stale(self, tracker: InputSlot, joystick: InputSlot, now: float) -> str:
        out = []
        if tracker.silent_for(now) > self.tracker_timeout:
            out.append("tracker")
        if joystick.silent_for(now) > self.joystick_timeout:
            out.append("joystick")
        return "+".join(out)


def inputs_of(tracker: InputSlot, joystick: InputSlot, stale: str) -> Inputs:
    """The loop's view of the slots: room position and intention with source times."""
    tm, jm = tracker.latest, joystick.latest
    return Inputs(
        TrackerSample(tm.t_src, tm.x, tm.y) if tm is not None else None,
        JoystickSample(jm.t_src, jm.value) if jm is not None else None,
        stale,
    )


class Series:
    """The latest ``keep`` values of one measurement, in a preallocated ring: nothing is
    allocated per tick, and statistics never convert a long list while holding the GIL."""

    def __init__(self, keep: int = 200_000):
        self._a = np.empty(keep)
        self.n = 0  # values added since the last clear

    def add(self, value: float) -> None:
        self._a[self.n % self._a.size] = value
        self.n += 1

    def values(self) -> np.ndarray:
        """The kept values, oldest first (a copy)."""
        size = self._a.size
        if self.n <= size:
            return self._a[: self.n].copy()
        i = self.n % size
        return np.concatenate([self._a[i:], self._a[:i]])

    def clear(self) -> None:
        self.n = 0

    def __len__(self) -> int:
        return min(self.n, self._a.size)


def summary(values) -> dict:
    """Median, p99, max and count of a series of measurements."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"median": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max()), "n": int(a.size)}


@dataclass
class TickTiming:
    """What the runner measured of the ticks so far."""

    ticks: int = 0
    missed: int = 0  # deadlines that passed without a tick (skipped)
    overruns: int = 0  # ticks whose compute exceeded the period
    keep: int = 200_000  # timing samples kept for statistics (bounded memory)
    lateness_ms: Series = field(init=False)
    compute_ms: Series = field(init=False)
    starts: Series = field(init=False)  # [s] clock time at which each tick started
    miss_windows: deque = field(init=False)  # (from, to) [s] of the latest misses: late starts, long ticks

    def __post_init__(self) -> None:
        self.lateness_ms, self.compute_ms, self.starts = Series(self.keep), Series(self.keep), Series(self.keep)
        self.miss_windows = deque(maxlen=1000)

    @property
    def deadline_misses(self) -> int:
        return self.missed + self.overruns

    def reset_samples(self) -> None:
        """Start the timing statistics afresh (the counts of ticks and misses stay)."""
        for series in (self.lateness_ms, self.compute_ms, self.starts):
            series.clear()
        self.miss_windows.clear()


class Runner:
    """Calls ``tick(k, now)`` at absolute deadlines ``t0 + k/rate`` until ``stop`` is set.

    After a stall the deadlines that passed are skipped, never run late in a burst; ``k``
    is the index of the deadline being served, so ``k`` minus the ticks run so far is what
    was skipped."""

    def __init__(self, rate: float, clock=None, keep: int = 200_000):
        self.period = 1.0 / rate
        self.clock = clock or MonotonicClock()
        self.timing = TickTiming(keep=keep)
        self.stop = threading.Event()

    def run(self, tick: Callable[[int, float], None], max_ticks: int | None = None) -> TickTiming:
        c, period, tm = self.clock, self.period, self.timing
        t0 = c.now()
        k = 0
        while not self.stop.is_set() and (max_ticks is None or tm.ticks < max_ticks):
            deadline = t0 + k * period
            c.sleep_until(deadline)
            start = c.now()
            late = start - deadline
            if late >= period:  # skip what was missed; never burst to catch up
                skipped = int(late // period)
                tm.miss_windows.append((deadline, start))
                k += skipped
                tm.missed += skipped
                late -= skipped * period
            tick(k, start)
            compute = c.now() - start
            if compute > period:
                tm.overruns += 1
                tm.miss_windows.append((start, start + compute))
            tm.ticks += 1
            tm.lateness_ms.add(late * 1e3)
            tm.compute_ms.add(compute * 1e3)
            tm.starts.add(start)
            k += 1
        return tm


class Outbox:
    """A background thread that publishes what the loop hands it, so that no network
    back-pressure ever blocks a tick (the loop thread only enqueues)."""

    def __init__(self, send: Callable[[str, bytes], None], capacity: int = 10_000):
        self.q: queue.Queue = queue.Queue(capacity)
        self.send = send
        self.dropped = 0
        self.thread = threading.Thread(target=self._run, name="outbox", daemon=True)
        self.thread.start()

    def call(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the outbox thread (work too slow for a tick, e.g. statistics)."""
        try:
            self.q.put_nowait(fn)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            fn = self.q.get()
            if fn is None:
                return
            try:
                fn()
            except Exception:  # a closed session at shutdown; nothing to do about it here
                self.dropped += 1

    def close(self, timeout: float = 2.0) -> None:
        self.q.put(None)
        self.thread.join(timeout)


def new_slots(tracker_device: str | None = None, joystick_device: str | None = None) -> tuple[InputSlot, InputSlot]:
    return InputSlot("tracker", decode_tracker, tracker_device), InputSlot("joystick", decode_joystick, joystick_device)


__all__ = [
    "InputSlot",
    "MonotonicClock",
    "Outbox",
    "Runner",
    "Series",
    "SimClock",
    "Watchdog",
    "fast_wakeups",
    "inputs_of",
    "new_slots",
    "normal_priority",
    "realtime_priority",
    "realtime_process",
    "step",
    "summary",
]
