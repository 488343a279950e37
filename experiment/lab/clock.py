"""Clocks and the fixed-rate runner: every loop that keeps a rate (the decision loop, the
bridges, the simulated participant, the views, the benchmarks) runs on :class:`Runner`.

The runner keeps absolute deadlines on a monotonic clock, records each tick's lateness and
compute time, and skips missed deadlines instead of bursting them (as ros2_control does); the
tick is told its deadline's index, so a node can simulate what the skipped ticks would have
done and keep its time equal to wall time.
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike


class Clock(Protocol):
    """What a loop needs of a clock: the time [s], and sleeping to an absolute deadline."""

    def now(self) -> float: ...

    def sleep_until(self, deadline: float) -> None: ...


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


class Slowest:
    """The ``n`` slowest ticks and what they did, for diagnosis (a heap: no sort per tick)."""

    def __init__(self, n: int):
        self.n = n
        self._heap: list[tuple[float, int, dict]] = []

    def keep(self, ms: float, tick: int, what: dict) -> None:
        if len(self._heap) < self.n or ms > self._heap[0][0]:
            entry = (ms, tick, {"ms": round(ms, 3), "tick": tick, **what})
            (heapq.heappush if len(self._heap) < self.n else heapq.heapreplace)(self._heap, entry)

    def worst(self, n: int) -> list[dict]:
        return [e[2] for e in sorted(self._heap, reverse=True)[:n]]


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


def summary(values: ArrayLike) -> dict:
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
    # (from, to) [s] of the latest misses: late starts, long ticks
    miss_windows: deque[tuple[float, float]] = field(init=False)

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

    def __init__(self, rate: float, clock: Clock | None = None, keep: int = 200_000):
        self.period = 1.0 / rate
        self.clock: Clock = clock or MonotonicClock()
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
