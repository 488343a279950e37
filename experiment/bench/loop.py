"""Benchmarks that time what they say: ``bench loop`` times the decision loop's step.

The closed loop runs headless through the four scenarios with simulated
pedestrians; only the :func:`experiment.core.loop.step` call of each tick is timed
(the simulated person is the outside world, not the loop), at the loop node's real-time
priority when allowed. A witness process marks the
machine's pauses (experiment/lab/witness.py): what a tick took with them taken out is
its own time.
"""

from __future__ import annotations

import gc
import os
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from ..core.algorithms import make
from ..core.loop import Inputs, Trial, initial_world, step
from ..core.people import SCENARIOS, initial_state, make_person, person_step
from ..core.scene import pedestrian_passed, vehicle_passed
from ..lab.runtime import realtime_priority
from ..lab.witness import Witness, merged, paused

DEADLINE_MS = 1e3 / 90.0


def bench_loop(algorithm: str, ticks: int, params: Mapping[str, Any] | None = None, seed: int = 0) -> dict:
    """Run ``ticks`` loop ticks in closed loop and summarise their compute times."""
    # as the loop node runs IAMPDM: its second class on a helper thread, both at the loop's real-time priority
    helper = ThreadPoolExecutor(1, "solver", initializer=realtime_priority)
    policy = os.sched_getscheduler(0), os.sched_getparam(0)
    # Not the node's polling idle CPUs (fast_wakeups): back-to-back ticks keep this CPU busy, and a
    # second busy CPU only gives the host reason to take one (own max 7.3-16 ms with it, 5.9-6.5 without)
    realtime_priority()
    trial = Trial(make(algorithm, params, helper=helper))
    g, dt = trial.geometry, 1.0 / trial.rate
    times, starts = np.empty(ticks), np.empty(ticks)  # [ms], and [s] on the witness's clock
    slowest: list[tuple[float, str, int, int]] = []  # (ms, status, iterations, tick) of the 5 slowest ticks
    done = interacting = failures = fallbacks = trials = 0
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.disable()  # as the real-time runner does during a trial: no collector pauses inside ticks
    witness = Witness()
    try:
        while done < ticks:
            scenario = SCENARIOS[trials % len(SCENARIOS)]
            person = make_person(scenario, seed + trials, g)
            world, s = initial_world(trial), initial_state(person)
            trials += 1
            while not world.end and done < ticks:
                t = world.tick * dt
                s, tracker, joystick = person_step(
                    person, s, world.tick, t, dt, world.vehicle.x, world.vehicle.v, world.vehicle.a
                )
                inputs = Inputs(tracker, joystick)
                t0 = time.monotonic_ns()
                world, _, rec = step(world, inputs, trial)
                times[done] = ms = (time.monotonic_ns() - t0) * 1e-6
                starts[done] = t0 * 1e-9
                done += 1
                if len(slowest) < 5 or ms > slowest[-1][0]:
                    slowest = sorted([*slowest, (ms, rec.status, rec.iterations, done - 1)], reverse=True)[:5]
                if not (vehicle_passed(rec.x_veh, g) or pedestrian_passed(rec.y_ped, g)):
                    interacting += 1
                if rec.decided:
                    fallbacks += rec.fallback
                    failures += rec.fallback or ":" in rec.status  # a solve of this decision did not converge
            gc.collect(0)
    finally:
        os.sched_setscheduler(0, policy[0], policy[1])  # a caller's thread gets its own policy back
        witness.close()
        helper.shutdown()
        if gc_was_enabled:
            gc.enable()
    pauses = merged(witness.pauses())
    own = times.copy()
    for i in np.flatnonzero(times > 1.0):  # only a tick over a millisecond can hold a pause worth taking out
        own[i] -= 1e3 * paused(starts[i], starts[i] + times[i] * 1e-3, pauses)
    return {
        "algorithm": algorithm,
        "ticks": ticks,
        "tick_ms": {
            "median": float(np.median(times)),
            "p99": float(np.percentile(times, 99)),
            "max": float(times.max()),
        },
        "deadline_misses": int(np.sum(times > DEADLINE_MS)),
        "own_max_ms": float(own.max()),  # the slowest tick with the machine's pauses taken out
        "own_deadline_misses": int(np.sum(own > DEADLINE_MS)),
        "machine_pauses": len(pauses),
        "solver_failures": int(failures),
        "fallbacks": int(fallbacks),
        "interacting_ticks": int(interacting),
        "trials": trials,
        "slowest": [{"ms": round(ms, 3), "status": st, "iterations": it, "tick": k} for ms, st, it, k in slowest],
    }
