"""A witness of machine pauses: a process per CPU, pinned to it, that wakes every 2 ms at a
real-time priority above the loop's and reports each wake-up that came late.

A virtual machine's host can freeze all of its vCPUs at once. On this project's 2-core
rig that happens every one to two minutes for 15–80 ms, with timer interrupts delivered
only afterwards and nothing in /proc/stat's steal time (traced with ftrace: both CPUs
show no event at all for the whole window). No process inside can tick through it. A
host may also take one vCPU alone (a busy neighbour): only a witness on that CPU sees it, so
there is one on each. A deadline the loop missed inside such a window is the machine's; one outside it is the
loop's own. :func:`unexplained` tells them apart, so that benchmarks and tests hold
the loop to zero misses of its own on a machine that is not real-time.

Run alone, ``python -m experiment.lab.witness [CPU]`` prints ``start end`` (monotonic
seconds) for every pause until interrupted, pinned to ``CPU`` if given.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable

STEP = 0.002  # [s] between wake-ups: the resolution of a pause's start
LATE = 0.001  # [s] a wake-up later than this is a pause (a wake-up is normally ~0.1 ms late)
PRIORITY = 30  # SCHED_FIFO above the loop's (20), so the loop's own load never looks like a pause

Window = tuple[float, float]  # (start, end), monotonic seconds


def watch(report: Callable[[float, float], None], stop: threading.Event | None = None) -> None:
    """Wake at absolute deadlines every STEP; ``report(start, end)`` for each late one."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY))
    except (AttributeError, PermissionError, OSError):
        pass  # without it, a busy machine reports pauses that are not the host's: see unexplained()
    k, t0 = 0, time.monotonic()
    while stop is None or not stop.is_set():
        deadline = t0 + k * STEP
        left = deadline - time.monotonic()
        if left > 0:
            time.sleep(left)
        woke = time.monotonic()
        if woke - deadline > LATE:
            report(deadline - STEP, woke)  # the machine may have stopped right after the last wake-up
        k = max(k + 1, int((woke - t0) / STEP) + 1)


class Witness:
    """The witness, a process pinned to each CPU this one may run on, for the life of a
    ``with`` block; :attr:`windows` holds the pauses of every CPU."""

    def __init__(self):
        self.windows: list[Window] = []
        self.procs = [
            subprocess.Popen(
                [sys.executable, "-m", "experiment.lab.witness", str(cpu)],
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
                start_new_session=True,  # a terminal's Ctrl-C goes to the parent; the parent ends it
            )
            for cpu in sorted(os.sched_getaffinity(0))
        ]
        self._readers = [threading.Thread(target=self._read, args=(p,), daemon=True) for p in self.procs]
        for r in self._readers:
            r.start()

    def _read(self, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            a, b = line.split()
            self.windows.append((float(a), float(b)))

    def pauses(self, since: float = float("-inf")) -> list[Window]:
        """The pauses seen so far that ended after ``since``."""
        return [w for w in list(self.windows) if w[1] > since]

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs:
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for r in self._readers:
            r.join(5)

    def __enter__(self) -> Witness:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def merged(pauses: Iterable[Window]) -> list[Window]:
    """Pauses sorted and joined where they overlap (consecutive late wake-ups overlap by up to a step)."""
    out: list[list[float]] = []
    for ps, pe in sorted(pauses):
        if out and ps <= out[-1][1]:
            out[-1][1] = max(out[-1][1], pe)
        else:
            out.append([ps, pe])
    return [(ps, pe) for ps, pe in out]


def paused(a: float, b: float, pauses: list[Window]) -> float:
    """How much of the window from ``a`` to ``b`` the (merged) pauses cover [s]."""
    return sum(max(0.0, min(b, pe) - max(a, ps)) for ps, pe in pauses)


def unexplained(windows: Iterable[Window], pauses: Iterable[Window], allowance: float) -> list[Window]:
    """The windows (of lateness, of silence) that would still be at least ``allowance`` long
    with the machine's pauses taken out of them."""
    joined = merged(pauses)
    return [(a, b) for a, b in windows if (b - a) - paused(a, b, joined) >= allowance]


def main() -> None:
    def report(a: float, b: float) -> None:
        print(f"{a:.6f} {b:.6f}", flush=True)

    if len(sys.argv) > 1:
        os.sched_setaffinity(0, {int(sys.argv[1])})
    try:
        watch(report)
    except (KeyboardInterrupt, BrokenPipeError):
        pass


if __name__ == "__main__":
    main()
