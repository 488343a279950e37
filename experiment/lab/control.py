"""What the loop node's queryable accepts (docs/WIRE.md, trial control), checked field by
field, and the solver builds it has made.

No request can make the loop build or compile on its thread: a start whose solver is
not built is refused, naming the parameters; ``prepare`` builds it on a thread of its
own between trials (the session does so at pre-flight, for every parameter set of its
protocol), and a start waits for no build.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from itertools import islice
from typing import Any

from ..core.algorithms import Algorithm, build_key, make, parameters
from ..core.companions import make_group
from ..core.group import MAX_COMPANIONS
from ..core.loop import START_KEYS, Trial
from ..core.params import ConfigError
from ..core.people import closed_loop_ticks, make_person
from ..core.scene import Geometry
from ..wire.messages import STOP_REASON, refused
from .runtime import SOLVER_PRIORITY, realtime_priority

COMMANDS: dict[str, set[str]] = {
    "start": START_KEYS,
    "stop": {"v", "command", "reason"},
    "status": {"v", "command"},
    "stats": {"v", "command", "reset"},
    "prepare": {"v", "command", "algorithm", "parameters", "pedestrians"},
}
REASON = STOP_REASON
MAX_BUILDS = 4  # solver structures kept; IAMPDM's build_solver caches 8 solvers, two per structure


def check_command(req: Any) -> str:
    """The command of a request whose every field is allowed; ConfigError names the one that is not.
    (``start``'s contents are checked where the trial is built, by ``trial_from_request``.)"""
    if not isinstance(req, dict):
        raise ConfigError("request: expected a JSON object")
    cmd = req.get("command")
    if cmd not in COMMANDS:
        raise ConfigError(f"command: {cmd!r} is not allowed; allowed: {', '.join(COMMANDS)}")
    unknown = sorted(set(req) - COMMANDS[cmd])
    if unknown:
        raise ConfigError(f"{cmd}.{unknown[0]}: unknown key; allowed: {', '.join(sorted(COMMANDS[cmd]))}")
    reason = req.get("reason", "stop")
    if cmd == "stop" and not (isinstance(reason, str) and REASON.match(reason)):
        raise ConfigError(f"stop.reason: {req['reason']!r} is not allowed; expected 1-64 of A-Z a-z 0-9 _.:- space")
    if cmd == "stats" and not isinstance(req.get("reset", False), bool):
        raise ConfigError(f"stats.reset: {req['reset']!r} is not allowed; expected true or false")
    return cmd


def warm_up(algorithm: Algorithm, max_ticks: int = 3000, pedestrians: int = 1) -> None:
    """Drive a new build through one headless Crossing trial with a simulated pedestrian.
    A solver's first calls pay one-off costs — the helper thread's start, the rival class's
    first solve on it, first allocations: 33 ms in one tick of a first live trial, measured
    in the demo — which must fall here and not in a participant's trial. Decisions do not
    depend on it: each trial gets its own instance, and FATROP's results on any thread are
    bit-identical (the replay tests check live trials against headless ones)."""
    if pedestrians > 1:  # a group's trial: a leader and followers
        person, companions, kerbs = make_group("leader_follower", 0, pedestrians)
        ticks = closed_loop_ticks(Trial(algorithm, companions=kerbs), person, companions=companions)
    else:
        ticks = closed_loop_ticks(Trial(algorithm), make_person("crossing", 0, Geometry()))
    for _ in islice(ticks, max_ticks):
        pass


def _describe(key: tuple) -> str:
    return ", ".join(f"{k}={v}" for k, v in key)


class Solvers:
    """The one-off builds (IAMPDM's NLP solver) this process has made, and the one it is making."""

    def __init__(self, realtime: bool = False) -> None:
        # IAMPDM solves its rival homotopy class on this thread, beside the loop's: the second core;
        # and a delayed decision (trial.decision_delay) on the decider, while the loop ticks on
        start = partial(realtime_priority, SOLVER_PRIORITY) if realtime else None
        self.helper = ThreadPoolExecutor(1, "solver", initializer=start)
        self.decider = ThreadPoolExecutor(1, "decider", initializer=start)
        self.decider.submit(int).result()  # its thread now, not on a trial's first decision
        self.ready: set[tuple] = set()  # (algorithm, build key)
        self.building: tuple | None = None
        self.failed: dict[tuple, str] = {}
        self.built_s: dict[tuple, float] = {}

    def preload(self, names, say=lambda m: None) -> None:
        """Build every named algorithm's default parameter set now (at start-up)."""
        for name in names:
            t0 = time.monotonic()
            p = parameters(name)
            key = build_key(name, p)
            if key:
                say(f"loop: building the {name} solver ({_describe(key)}) …")
            warm_up(make(name, p, helper=self.helper))
            self.ready.add((name, key))
            self.built_s[(name, key)] = round(time.monotonic() - t0, 3)
            say(f"loop: {name} ready in {time.monotonic() - t0:.1f} s")

    def algorithm_of(self, name: str, params: Any, geometry: Geometry, pedestrians: int = 1) -> Algorithm:
        """The algorithm for a start request (of ``pedestrians``); ConfigError if its solver was never built here."""
        key = (name, build_key(name, params, pedestrians))
        if key[1] and key not in self.ready:
            have = [_describe(k[1]) for k in self.ready if k[0] == name] or ["none"]
            raise ConfigError(
                f"start.parameters: the {name} solver for {_describe(key[1])} is not built on this loop node "
                f"(built: {'; '.join(have)}); send a 'prepare' request with these parameters between trials "
                "(experiment run does this at pre-flight)"
            )
        return make(name, params, geometry, self.helper, pedestrians)

    def close(self) -> None:
        self.helper.shutdown()
        self.decider.shutdown()

    def prepare(self, req: dict, trial_running: bool) -> dict:
        """Answer a ``prepare`` request at once: ready, being built (ask again), or refused."""
        name = str(req.get("algorithm"))  # parameters() refuses any name but the algorithms'
        params = parameters(name, req.get("parameters"), "prepare.parameters")
        n = req.get("pedestrians", 1)
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_COMPANIONS + 1:
            raise ConfigError(f"prepare.pedestrians: {n!r} is not allowed; allowed: 1 to {MAX_COMPANIONS + 1}")
        key = (name, build_key(name, params, n))
        if key in self.ready:
            return {"ok": True, "ready": True, "built_s": self.built_s.get(key, 0.0)}
        if key in self.failed:
            return refused("solver_failed", f"prepare: building the {name} solver failed: {self.failed.pop(key)}")
        if self.building == key:
            return {"ok": True, "ready": False, "building": _describe(key[1])}
        if self.building is not None:
            return refused("busy", f"prepare: busy building the solver for {_describe(self.building[1])}")
        if trial_running:
            return refused("busy", "prepare: a trial is running; solvers are built between trials")
        if len([k for k in self.ready if k[1]]) >= MAX_BUILDS:
            return refused("busy", f"prepare: this loop node holds {MAX_BUILDS} solver builds; restart it")
        self.building = key
        threading.Thread(target=self._build, args=(key, name, params, n), name="prepare", daemon=True).start()
        return {"ok": True, "ready": False, "building": _describe(key[1])}

    def _build(self, key: tuple, name: str, params: Any, pedestrians: int = 1) -> None:
        t0 = time.monotonic()
        try:
            warm_up(make(name, params, helper=self.helper, pedestrians=pedestrians), pedestrians=pedestrians)
            self.built_s[key] = round(time.monotonic() - t0, 3)
            self.ready.add(key)
        except Exception as e:  # reported to the next prepare of these parameters
            self.failed[key] = f"{type(e).__name__}: {e}"
        finally:
            self.building = None
