"""The witness of machine pauses: it sees a stop, and it explains only what it saw."""

import os
import signal
import time

import pytest

from experiment.lab.witness import Witness, merged, unexplained


@pytest.mark.realtime  # a pause of its own is what it must see, and nothing else
@pytest.mark.parametrize("stopped", ["one CPU", "every CPU"])
def test_a_stopped_witness_reports_the_pause_it_slept_through(stopped):
    with Witness() as w:
        assert len(w.procs) == len(os.sched_getaffinity(0))  # one pinned to each CPU
        time.sleep(0.5)  # started, prioritized, past its first wake-ups
        procs = w.procs[:1] if stopped == "one CPU" else w.procs  # a host takes one vCPU, or all of them
        before = time.monotonic()
        for p in procs:
            os.kill(p.pid, signal.SIGSTOP)
        time.sleep(0.08)
        for p in procs:
            os.kill(p.pid, signal.SIGCONT)
        after = time.monotonic()
        time.sleep(0.2)
        seen = merged(w.pauses(since=before))
    stop = [(a, b) for a, b in seen if b - a > 0.05]  # the machine's own pauses (a few ms) may come too
    assert len(stop) == 1 and all(b - a < 0.03 for a, b in seen if (a, b) not in stop), seen
    a, b = stop[0]
    assert before - 0.005 <= a <= before + 0.005 and after - 0.005 <= b <= after + 0.02


def test_only_lateness_inside_a_pause_is_explained():
    period = 1 / 90
    pauses = [(10.0, 10.05), (10.049, 10.06), (20.0, 20.004)]  # the first two overlap: one pause
    assert unexplained([(10.01, 10.061)], pauses, period) == []  # late through the pause
    assert unexplained([(20.0, 20.02)], pauses, period) == [(20.0, 20.02)]  # 16 ms late, 4 ms of them paused
    assert unexplained([(30.0, 30.012)], pauses, period) == [(30.0, 30.012)]  # no pause at all
    assert unexplained([(9.99, 10.06)], pauses, period) == []  # 10 ms of its own: under a period
    assert unexplained([(9.98, 10.06)], pauses, period) == [(9.98, 10.06)]  # 20 ms of its own
