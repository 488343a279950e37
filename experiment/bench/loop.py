"""Benchmarks that time what they say: ``bench loop`` times the decision loop's step.

The closed loop runs headless through the four scenarios with simulated
pedestrians; only the :func:`experiment.core.loop.step` call of each tick is timed
(the simulated person is the outside world, not the loop), at the loop node's real-time
priority when allowed.

Ticks are paced, not run back to back: after each, the loop sleeps as long as it worked
(at least 0.2 ms), so the CPU is idle half the time, as the loop node's is between
deadlines. Back to back at SCHED_FIFO, the kernel's fair-class server would stop the
benchmark ~50 ms of every second for waiting normal tasks — a number of the kernel, not of
the loop. Each tick's wall time is reported beside its CPU time and the time its thread
waited runnable on a run queue (``/proc/thread-self/schedstat``: other tasks, the kernel's
server); a witness process marks the host's pauses of the whole machine
(experiment/lab/witness.py). A tick's *own* time is its wall time less both.
``load`` busy processes at normal priority share the machine meanwhile (``--load``).

With a decision delay (``--decision-delay D``, the trial's ``decision_delay``), IAMPDM solves
on a decider thread, as the loop node does, while the ticks go on; they then run at the
loop's own rate (a tick every 11.1 ms, 10 minutes for 54,000), for the solve has only the
ticks' real time to finish in, and a tick that must wait for it shows that wait.
"""

from __future__ import annotations

import gc
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from ..core.algorithms import make
from ..core.companions import make_group
from ..core.loop import Inputs, TickRecord, Trial, World, step
from ..core.people import closed_loop_ticks, make_person
from ..core.scene import Geometry, pedestrian_passed, vehicle_passed
from ..core.script import GROUPS
from ..core.script import PAPER_SCENARIOS as SCENARIOS
from ..core.traffic import RoadUser, platoon
from ..lab.runtime import SOLVER_PRIORITY, realtime_priority
from ..lab.witness import Window, Witness, merged, paused

DEADLINE_MS = 1e3 / 90.0
STOPPED_MS = 0.5  # a tick that waited this long on a run queue, or in a pause of the host, was stopped
SCHEDSTAT = "/proc/thread-self/schedstat"  # on-CPU ns, run-queue wait ns, timeslices (of this thread)


def _waited() -> int:
    """ns the calling thread has waited runnable on a run queue so far (0 without schedstat)."""
    try:
        with open(SCHEDSTAT, "rb") as f:
            return int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0


def busy_processes(n: int) -> list[subprocess.Popen]:
    """``n`` processes that spin at normal priority: a busy machine, on purpose."""
    spin = "while True: pass"
    return [subprocess.Popen([sys.executable, "-c", spin]) for _ in range(n)]


@dataclass
class Ticks:
    """What ``bench_loop`` measured: per tick [ms] (starts in [s] on the witness's clock), and counts."""

    times: np.ndarray  # wall time of step()
    starts: np.ndarray
    cpu: np.ndarray  # on a CPU
    waited: np.ndarray  # runnable but waiting
    slowest: list[tuple[float, str, int, int]] = field(default_factory=list)  # (ms, status, iterations, tick), 5
    interacting: int = 0
    failures: int = 0
    fallbacks: int = 0
    trials: int = 0
    done: int = 0  # ticks filled

    @classmethod
    def empty(cls, ticks: int) -> Ticks:
        return cls(np.empty(ticks), np.empty(ticks), np.empty(ticks), np.empty(ticks))


def street_with(platoon_of: int) -> tuple[Geometry, tuple[RoadUser, ...]]:
    """The bench's street: one lane; with ``platoon_of`` road users, two, and a platoon of that
    many coming the other way on the far lane with gaps of 2-7 s, at the crossing as trials run.
    (The bench's people are not shown them: see :func:`measure`.)"""
    if not platoon_of:
        return Geometry(), ()
    gaps = [2.0 + (i % 6) for i in range(platoon_of - 1)]
    return Geometry(lanes=2), platoon(gaps, lane=1, direction="opposite", distance=40.0, speed=8.33)


def bench_loop(
    algorithm: str,
    ticks: int,
    params: Any = None,
    seed: int = 0,
    load: int = 0,
    decision_delay: int = 0,
    platoon_of: int = 0,
    pedestrians: int = 1,
) -> dict:
    """Run ``ticks`` loop ticks in closed loop, paced, with ``load`` busy processes beside it
    (and ``platoon_of`` other road users; several ``pedestrians``: the group scripts in turn),
    and summarise their wall, CPU and stopped times."""
    # as the loop node runs IAMPDM: its second class on a helper thread, a delayed decision on the
    # decider, both just below the loop's real-time priority
    start = partial(realtime_priority, SOLVER_PRIORITY)
    helper = ThreadPoolExecutor(1, "solver", initializer=start)
    decider = ThreadPoolExecutor(1, "decider", initializer=start)
    decider.submit(int).result()
    policy = os.sched_getscheduler(0), os.sched_getparam(0)
    spinners = busy_processes(load)  # before this thread turns real-time: they must not inherit it
    # Not the node's polling idle CPUs (fast_wakeups): back-to-back ticks keep this CPU busy, and a
    # second busy CPU only gives the host reason to take one (own max 7.3-16 ms with it, 5.9-6.5 without)
    realtime_priority()
    g, traffic = street_with(platoon_of)
    algo = make(algorithm, params, g, helper=helper, pedestrians=pedestrians)
    trial = Trial(algo, g, decision_delay=decision_delay, traffic=traffic, companions=("near",) * (pedestrians - 1))
    if trial.delay:
        trial = replace(trial, decide_later=decider.submit)
    # with a platoon, the same street without it beside: the single-vehicle run it is compared with
    arms = [(replace(trial, traffic=()), Ticks.empty(ticks))] * bool(traffic) + [(trial, Ticks.empty(ticks))]
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.disable()  # as the real-time runner does during a trial: no collector pauses inside ticks
    witness = Witness()
    try:
        measure(arms, seed, pedestrians)
    finally:
        for p in spinners:
            p.kill()
            p.wait()
        os.sched_setscheduler(0, policy[0], policy[1])  # a caller's thread gets its own policy back
        witness.close()
        helper.shutdown()
        decider.shutdown()
        if gc_was_enabled:
            gc.enable()
    pauses = merged(witness.pauses())
    m = arms[-1][1]
    without = {}
    if traffic:  # the same people's trials on the same street, without its platoon: the reference
        ref = summary(algorithm, load, arms[0][1], pauses)
        without = {
            k: ref[k] for k in ("tick_ms", "cpu_ms", "own_ms", "own_deadline_misses", "trials", "interacting_ticks")
        }
    return {
        **summary(algorithm, load, m, pauses),
        "decision_delay": trial.delay,
        "platoon": platoon_of,
        "pedestrians": pedestrians,
        "without_platoon": without,
    }


class TimedStep:
    """:func:`experiment.core.loop.step` of ``trial``, timed: the wall, CPU and run-queue times of its
    last call [ms], and when it started [s]; what it returns, unchanged (the closed loop's ``advance``)."""

    def __init__(self, trial: Trial) -> None:
        self.trial = trial
        self.ms = self.cpu = self.waited = self.start = 0.0

    def __call__(self, world: World, inputs: Inputs, _shown: Trial) -> tuple[World, float, TickRecord]:
        wait0 = _waited()
        t0, c0 = time.monotonic_ns(), time.thread_time_ns()  # the CPU interval inside the wall one: a
        out = step(world, inputs, self.trial)  # pause of the VM between two reads counts as CPU time
        c1, t1 = time.thread_time_ns(), time.monotonic_ns()
        self.ms, self.start = (t1 - t0) * 1e-6, t0 * 1e-9
        self.cpu, self.waited = (c1 - c0) * 1e-6, (_waited() - wait0) * 1e-6
        return out


def measure(arms: list[tuple[Trial, Ticks]], seed: int, pedestrians: int = 1) -> None:
    """Fill each arm's ticks: trials through the four scenarios in turn, each tick's step() timed, then
    paced. Each person walks one trial in every arm in turn (a drift of the machine falls on all
    alike) and sees the first arm's street: with a platoon, the one without it, so that every arm
    steps the same inputs to the same states, and only the loop's work for the road users differs.
    (People who watch the stream wait for gaps: other trials.) A later arm's trial stops where the
    first arm's ended: with a platoon, a trial would go on until the stream has passed — more
    ticks, not dearer ones. With several pedestrians, the trials go through the group scripts."""
    shown, ticked, people = arms[0][0], 0, 0
    g = shown.geometry
    period, t0 = 1.0 / shown.rate, time.monotonic()
    while any(m.done < len(m.times) for _, m in arms):
        companions: tuple = ()
        if pedestrians > 1:
            groups = list(GROUPS)
            person, companions, sides = make_group(groups[people % len(groups)], seed + people, pedestrians, g)
            shown = replace(shown, companions=sides)
        else:
            person = make_person(SCENARIOS[people % len(SCENARIOS)], seed + people, g)
        people, walked = people + 1, 0
        for trial, m in [(trial, m) for trial, m in arms if m.done < len(m.times)]:
            m.trials += 1
            trial = replace(trial, companions=shown.companions) if companions else trial
            timed, first = TimedStep(trial), m is arms[0][1]
            limit = 0 if first else walked  # 0: to the trial's own end
            ticks = closed_loop_ticks(shown, person, advance=timed, companions=companions)
            for n, tick in enumerate(ticks, 1):
                rec, ms, i = tick.record, timed.ms, m.done
                m.times[i], m.cpu[i], m.waited[i], m.starts[i] = ms, timed.cpu, timed.waited, timed.start
                m.done, ticked = i + 1, ticked + 1
                if trial.delay:  # the next tick at its deadline, as the loop node's: the solve goes on meanwhile
                    time.sleep(max(t0 + ticked * period - time.monotonic(), 0.0))
                else:  # idle as long as it worked: the CPU is the machine's half the time
                    time.sleep(max(ms * 1e-3, 2e-4))
                if len(m.slowest) < 5 or ms > m.slowest[-1][0]:
                    m.slowest = sorted([*m.slowest, (ms, rec.status, rec.iterations, i)], reverse=True)[:5]
                if not (vehicle_passed(rec.x_veh, g) or pedestrian_passed(rec.y_ped, g)):
                    m.interacting += 1
                if rec.decided:
                    m.fallbacks += rec.fallback
                    m.failures += rec.fallback or ":" in rec.status  # a solve of this decision did not converge
                if m.done == len(m.times) or n == limit:
                    break
            walked = n if first else walked
            gc.collect(0)


def summary(algorithm: str, load: int, m: Ticks, pauses: list[Window]) -> dict:
    """The report of ``bench loop``: wall, CPU and own times, and the ticks stopped from outside."""
    times, waited = m.times, m.waited
    host = np.zeros(len(times))  # [ms] of each tick inside a pause of the whole machine
    for i in np.flatnonzero(times > 1.0):  # only a tick over a millisecond can hold a pause worth taking out
        host[i] = 1e3 * paused(m.starts[i], m.starts[i] + times[i] * 1e-3, pauses)
    own = np.maximum(times - host - waited, 0.0)

    def spread(x: np.ndarray) -> dict:
        return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(x.max())}

    return {
        "algorithm": algorithm,
        "ticks": len(times),
        "load": load,
        "tick_ms": spread(times),
        "cpu_ms": spread(m.cpu),  # the loop thread's own CPU time (IAMPDM's helper thread not counted)
        "own_ms": spread(own),
        "stopped": {  # ticks stopped from outside, and for how long in all
            "by_kernel": int(np.sum(waited > STOPPED_MS)),  # runnable, but another task or the kernel's server ran
            "by_kernel_ms": float(waited.sum()),
            "by_host": int(np.sum(host > STOPPED_MS)),  # the whole machine paused (the witness saw it)
            "by_host_ms": float(host.sum()),
        },
        "deadline_misses": int(np.sum(times > DEADLINE_MS)),
        "own_max_ms": float(own.max()),  # the slowest tick with the machine's pauses taken out
        "own_deadline_misses": int(np.sum(own > DEADLINE_MS)),
        "machine_pauses": len(pauses),
        "solver_failures": int(m.failures),
        "fallbacks": int(m.fallbacks),
        "interacting_ticks": int(m.interacting),
        "trials": m.trials,
        "slowest": [{"ms": round(ms, 3), "status": st, "iterations": it, "tick": k} for ms, st, it, k in m.slowest],
    }
