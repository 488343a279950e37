"""The loop node (the hub), over Zenoh: it takes tracker and joystick samples, runs trials
started over its queryable, publishes the vehicle every tick, tick batches and events for the
store, and its health once per second. Nothing that can block (publishing ticks, events,
health, replies) runs on the loop's thread. When the runner had to skip deadlines (the machine
stalled the process), the trial is stepped once for each skipped tick with the latest inputs,
so trial time stays equal to wall time and the vehicle never falls behind the pedestrian.
"""

from __future__ import annotations

import gc
import math
import sys
import time
from collections import Counter, deque
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np

from ..core.algorithms import NAMES
from ..core.group import companion_ticks
from ..core.guards import Stale
from ..core.loop import Inputs, TickRecord, Trial, World, initial_world, step, trial_from_request
from ..core.outcome import End, aborted_end
from ..core.params import ConfigError
from ..wire import access, bus
from ..wire.inputs import MAX_DEVICES, GroupInputs, Watchdog, inputs_of, new_slots
from ..wire.messages import WireError, decode_json, encode_json, encode_vehicle, refused, vehicle_message
from .clock import MonotonicClock, Runner, Series, SimClock, Slowest, summary
from .control import Solvers, check_command
from .runtime import Outbox, normal_priority, realtime_priority, realtime_process
from .trial_messages import TrialMessages, answer, pedestrians_message


@dataclass(frozen=True)
class LoopConfig:
    rig: str = "lab"
    tracker_device: str | None = None
    joystick_device: str | None = None
    watchdog: Watchdog = Watchdog()
    rate: float = 90.0


ARRIVALS = 65536  # samples waiting for the loop at most; beyond, the oldest is dropped and counted
DRAIN = 64  # samples the loop takes from its queue per tick (a tracker and a joystick send ~3):
# decoding one costs ~10 µs, so a flood of junk delays the inputs instead of the deadline


class LoopNode:
    """One rig's decision loop over an open Zenoh session."""

    def __init__(
        self, cfg: LoopConfig, session, clock: MonotonicClock | SimClock | None = None, solvers: Solvers | None = None
    ):
        self.cfg, self.s = cfg, session
        self.solvers = solvers or Solvers()
        self.clock = clock or MonotonicClock()
        self.keys = bus.Keys(cfg.rig)
        self.tracker, self.joystick = new_slots(cfg.tracker_device, cfg.joystick_device)
        self._arrivals: deque = deque(maxlen=ARRIVALS)  # (kind, device, payload, arrival time)
        self.overflowed = 0  # arrivals dropped from a full queue, undecoded
        k = self.keys
        self._subs = [
            session.declare_subscriber(k.tracker(cfg.tracker_device or "*"), self._on("tracker")),
            session.declare_subscriber(k.joystick(cfg.joystick_device or "*"), self._on("joystick")),
        ]
        self._control = session.declare_queryable(k.trial_control, bus.fifo(64))
        self._scene_q = session.declare_queryable(k.trial_scene, bus.fifo(64))
        self._vehicle = session.declare_publisher(
            k.vehicle, congestion_control=bus.CongestionControl.DROP, express=True
        )
        self.outbox = Outbox(
            lambda key, payload, tag=None: session.put(
                key, payload, attachment=tag, congestion_control=bus.CongestionControl.BLOCK
            )
        )
        self.messages = TrialMessages(self.outbox, self.keys)
        self.runner = Runner(cfg.rate, self.clock)
        self.world: World | None = None
        self.trial: Trial | None = None
        self.info: dict = {}
        self.records: list[TickRecord] = []
        self.companion_rows: list = []  # a trial of several pedestrians: the others' rows (core.group.CompanionTick)
        self.stale: Stale = ""
        self.seq = self.trials_run = 0
        self.latency_ms = Series()  # tracker publish → arrival, same-machine clocks
        self.trial_misses, self.scheduling = 0, "normal"
        self.slow = Slowest(20)  # the slowest ticks and what they did, for diagnosis
        self._served = ""
        self._k = self._k0 = 0  # the runner's deadline index now, and at the trial's start
        self._now = 0.0  # [s] the loop clock at this tick
        self._next_health = 0
        self.simulated = 0  # ticks of trials stepped for skipped deadlines
        self._outgoing: bytes | None = None  # this tick's vehicle message, sent at the next deadline
        self._outgoing_walkers: bytes | None = None  # ... and its pedestrians message (a trial of several)
        self._latest: dict[tuple[str, str], tuple[bytes, float]] = {}  # each device's last payload, undecoded
        self.group: GroupInputs | None = None  # the slots of a running trial of several pedestrians
        self.heard: Counter[tuple[str, str]] = Counter()  # samples per (kind, device): a group's pre-flight
        drop = bus.CongestionControl.DROP
        self._walkers = session.declare_publisher(self.keys.pedestrians, congestion_control=drop, express=True)

    # -- inputs -------------------------------------------------------------------------
    def _on(self, kind: str):
        arrivals, clock = self._arrivals, self.clock

        def callback(sample) -> None:  # zenoh's thread: stamp and enqueue, nothing else
            if len(arrivals) == ARRIVALS:
                self.overflowed += 1
            arrivals.append((kind, str(sample.key_expr), sample.payload.to_bytes(), clock.now()))

        return callback

    def _drain(self) -> None:
        arrivals = self._arrivals
        for _ in range(min(DRAIN, len(arrivals))):
            kind, key, payload, rx = arrivals.popleft()
            device = key.rsplit("/", 1)[-1]
            slot = self.tracker if kind == "tracker" else self.joystick
            if slot.offer(device, payload, rx) and kind == "tracker":
                self.latency_ms.add((rx - slot.latest.t_src) * 1e3)
            if (kind, device) in self._latest or len(self._latest) < MAX_DEVICES:  # to prime a group trial
                self._latest[(kind, device)] = (payload, rx)
                self.heard[kind, device] += 1
            if self.group is not None:
                self.group.offer(kind, device, payload, rx)

    # -- control ------------------------------------------------------------------------
    def _serve(self) -> None:
        for _ in range(4):  # the scene, to views that joined
            q = self._scene_q.try_recv()
            if q is None:
                break
            self.messages.answer_scene(q)
        for _ in range(4):
            q = self._control.try_recv()
            if q is None:
                return
            self._served = "?"
            try:
                req = decode_json(q.payload.to_bytes()) if q.payload is not None else {}
                self._served = check_command(req)
                if req.get("command") == "stats":  # percentiles of long series: off the loop's thread
                    if req.get("reset"):
                        self.runner.timing.reset_samples()
                        self.latency_ms.clear()
                    self.outbox.call(partial(self._reply_with, q, self.stats), "stats")
                    continue
                reply = self._handle(req)
            except WireError as e:
                reply = refused("malformed", f"not a valid request: {e}")
            except ConfigError as e:  # names the field and what is allowed
                reply = refused("unknown_command" if str(e).startswith("command:") else "bad_request", str(e))
            except Exception as e:  # a bad request must never stop the loop
                reply = refused("internal", f"the loop node could not handle this request ({e})")
            # a reply can wait for room on a congested link: never on the loop's thread (in order
            # with the events the outbox already holds, so a start's key follows its trial_started)
            self.outbox.call(partial(self._reply, q, reply), "reply")

    def _reply(self, q: Any, reply: dict) -> None:
        answer(q, self.keys.trial_control, encode_json(reply))

    def _reply_with(self, q: Any, made: Any) -> None:  # a reply made off the loop's thread
        self._reply(q, {"ok": True, **made()})

    def _handle(self, req: dict) -> dict:
        cmd = req.get("command")
        if cmd == "start":
            if self.world is not None:
                return refused("busy", f"busy: trial {self.info.get('trial_id')!r} is running")
            if self.solvers.building:  # a build would take the loop's interpreter from the trial
                return refused("busy", "busy: a solver is being built (prepare); start when it is ready")
            trial, info = trial_from_request(req, self.solvers.algorithm_of)
            if trial.delay:  # its decisions are made on the decider thread while the loop ticks on
                trial = replace(trial, decide_later=self.solvers.decider.submit)
            if abs(trial.rate - self.cfg.rate) > 1e-9:
                return refused(
                    "bad_request",
                    f"start.trial.rate: {trial.rate:g} Hz, but this loop node runs at {self.cfg.rate:g} Hz",
                )
            group = GroupInputs(info["pedestrians"], self._latest) if info.get("pedestrians") else None
            stale = self._stale(self.clock.now(), group)
            if stale and req.get("require_inputs", True):
                who = group.whose(self.cfg.watchdog, self.clock.now()) if group is not None else ""
                return refused(
                    "inputs_silent",
                    f"inputs silent: {stale}{who} (no valid samples within the watchdog "
                    "timeout); is the participant's device publishing?",
                    stale=stale,
                )
            self.group = group
            key = self._start(trial, info)  # the key goes only to the requester: a reply is routed to it alone
            return {"ok": True, "trial_id": info["trial_id"], "key": key}
        if cmd == "stop":
            if self.world is None:
                return refused("not_running", "no trial is running")
            tid = self.info.get("trial_id")
            self._finish(aborted_end(req.get("reason", "stop")))
            return {"ok": True, "trial_id": tid}
        if cmd == "prepare":
            return self.solvers.prepare(req, trial_running=self.world is not None)
        return {"ok": True, **self.health()}  # status

    def _start(self, trial: Trial, info: dict) -> str:
        """Start the trial on this tick; its key, for the start reply."""
        self.trial, self.info = trial, info
        self.world = initial_world(trial)
        self._k0 = self._k
        self.records, self.companion_rows, self.stale = [], [], ""
        key = self.messages.begin(info["trial_id"])
        self.trial_misses = self.runner.timing.deadline_misses
        # monotonic: the loop's clock at tick 0, so a source time on the same clock is trial time t_src - monotonic
        self._event("trial_started", fields=list(TickRecord._fields), scenario=info["scenario"], monotonic=self._now)
        self.messages.publish_scene(trial, info)
        return key

    def _finish(self, end: End) -> None:
        """End the trial on this tick; its metrics and the event are made off the loop's thread."""
        assert self.world is not None and self.trial is not None
        misses = self.runner.timing.deadline_misses - self.trial_misses
        t = self.world.tick / self.trial.rate
        self.messages.end(t, end, self.world.flags, self.records, self.trial.geometry, misses, self.companion_rows)
        self.messages.publish_scene(None, {})
        self.trials_run += 1
        self.world = self.trial = self.group = None

    def _event(self, event: str, **fields: Any) -> None:
        t = self.world.tick / self.trial.rate if self.world is not None and self.trial is not None else math.nan
        self.messages.event(event, t, **fields)

    # -- the tick -----------------------------------------------------------------------
    def tick(self, k: int, now: float) -> None:
        if self._outgoing is not None:  # the last tick's vehicle, sent at this tick's deadline (blinding)
            self._vehicle.put(self._outgoing)
            if self._outgoing_walkers is not None:  # a trial of several pedestrians: with it
                self._walkers.put(self._outgoing_walkers)
            self._outgoing = self._outgoing_walkers = None
        t0 = time.perf_counter()
        self._k, self._now = k, now
        arrivals = len(self._arrivals)
        self._drain()
        self._served = ""
        self._serve()
        state, rec = "idle", None
        if self.world is not None:
            stale = self._stale(now, self.group)
            if stale != self.stale:
                self._watchdog_event(stale, now)
                self.stale = stale
            inputs = inputs_of(self.tracker, self.joystick, stale) if self.group is None else self.group.inputs(stale)
            behind = k - self._k0 - self.world.tick  # deadlines skipped during this trial
            if behind > 0:
                self._event("ticks_simulated", first=self.world.tick, count=behind)
                self.simulated += behind
            was = self.world.conflict
            for _ in range(behind + 1):
                rec = self._advance(inputs)
                if self.world.end:
                    break
            if self.world.conflict and not was and rec is not None:
                self._event("conflict", action=self.world.conflict, x_veh=rec.x_veh, v_veh=rec.v_veh, y_ped=rec.y_ped)
            state = "minimal_risk" if self.world.minimal_risk else "running"
        self._publish_vehicle(state, rec, now)
        if self.world is not None and self.world.end:
            self._finish(self.world.end)
        if k >= self._next_health:
            self._next_health = k + int(self.cfg.rate)
            health = self.health()
            self.outbox.call(lambda: self.outbox.send(self.keys.health("loop"), encode_json(health)), "health")
            if self.world is None:
                gc.collect(1)  # the collector is off in the loop node: young objects go between trials
        ms = (time.perf_counter() - t0) * 1e3
        if ms > 4.0:
            rec_of = {"decided": bool(rec and rec.decided), "status": rec.status if rec else ""}
            rec_of["iterations"] = rec.iterations if rec else 0
            self.slow.keep(ms, k, {"state": state, "arrivals": arrivals, **rec_of, "served": self._served})

    def _stale(self, now: float, group: GroupInputs | None) -> Stale:
        """The watchdog's verdict: on the trial's pedestrians, else on the one this node follows."""
        dog = self.cfg.watchdog
        return dog.stale(self.tracker, self.joystick, now) if group is None else group.stale(dog, now)

    def _watchdog_event(self, stale: Stale, now: float) -> None:
        if not stale:
            self._event("watchdog_recovered", input=self.stale)
            return
        pairs, kinds = [(self.tracker, self.joystick)] if self.group is None else self.group.slots, stale.split("+")
        silent = max(s.silent_for(now) for pair in pairs for s in pair if s.kind in kinds)
        # when on the loop's clock, and for how long: to tell a silent device from a stopped machine
        extra = {"pedestrians": self.group.silent(self.cfg.watchdog, now)} if self.group is not None else {}
        self._event("watchdog", input=stale, silent_s=silent if math.isfinite(silent) else None, monotonic=now, **extra)

    def _advance(self, inputs: Inputs) -> TickRecord:
        """One step of the trial, its record kept and batched for the store."""
        assert self.world is not None and self.trial is not None
        self.world, _, rec = step(self.world, inputs, self.trial)
        self.records.append(rec)
        others = self.world.others  # a trial of several pedestrians: their rows beside the tick's
        rows = companion_ticks(rec.tick, others, inputs.others, self.trial.geometry) if others else []
        self.companion_rows += rows
        self.messages.add(rec, rows)
        return rec

    def _publish_vehicle(self, state: str, rec: TickRecord | None, now: float) -> None:
        self.seq += 1
        w = self.world
        if rec is None or w is None or self.trial is None:
            m = vehicle_message(self.seq, now, state)
        else:  # the state after this tick's step: what the world looks like now
            after = (w.tick, w.tick / self.trial.rate, w.vehicle)
            m = vehicle_message(self.seq, now, state, rec, self.info.get("color", ""), w.t_end, after)
        # Sent at the start of the next tick, not now: a message sent as its tick's computation
        # ends would arrive later on IAMPDM's decision ticks than on others, and a listener's
        # stopwatch would tell the algorithm behind a color (WIRE.md: the vehicle message).
        self._outgoing = encode_vehicle(m)
        if rec is not None and w is not None and w.others and self.trial is not None:
            rows = self.companion_rows[-len(w.others) :]  # this tick's: its step's, as the views see it
            self._outgoing_walkers = pedestrians_message(self.seq, now, rec, w, self.trial, rows)

    # -- reporting ----------------------------------------------------------------------
    def health(self) -> dict:
        tm = self.runner.timing
        return {
            "node": "loop",
            "ticks": tm.ticks,
            "deadline_misses": tm.deadline_misses,
            "ticks_simulated": self.simulated,
            "rejected": {
                "tracker": sum(self.tracker.rejected.values()),
                "joystick": sum(self.joystick.rejected.values()),
            },
            "inputs": {"tracker": self.tracker.counts(), "joystick": self.joystick.counts()},
            **({"pedestrians": self.group.counts()} if self.group is not None else {}),
            "inputs_waiting": len(self._arrivals),
            "inputs_overflowed": self.overflowed,
            "devices": {f"{kind}/{device}": n for (kind, device), n in self.heard.items()},
            "watchdog": self.stale or "ok",
            "trial": self.info.get("trial_id") if self.world else None,
            "trials_run": self.trials_run,
            "outbox_dropped": self.outbox.dropped,
            "outbox_failures": dict(self.outbox.failures),
            "scheduling": self.scheduling,
        }

    def stats(self) -> dict:
        tm = self.runner.timing
        periods = np.diff(tm.starts.values()) * 1e3
        return {
            **self.health(),
            "latency_ms": summary(self.latency_ms.values()),
            "period_jitter_ms": summary(np.abs(periods - 1e3 / self.cfg.rate)),
            "compute_ms": summary(tm.compute_ms.values()),
            "lateness_ms": summary(tm.lateness_ms.values()),
            "tracker_last_seq": self.tracker.last_seq,
            "slowest_ticks": self.slow.worst(10),
            "miss_windows": [list(w) for w in tm.miss_windows],  # monotonic [s]: to compare with machine pauses
        }

    def run(self, max_ticks: int | None = None) -> None:
        try:
            self.runner.run(self.tick, max_ticks)
        finally:
            if self.world is not None:
                self._finish(aborted_end("shutdown"))
            self.outbox.close()
            self.solvers.close()
            for sub in self._subs:
                sub.undeclare()
            self._walkers.undeclare()


def run_loop_node(cfg: LoopConfig, endpoints: bus.Endpoints, say=None, preload=NAMES, realtime: bool = True) -> None:
    """``experiment loop``: until interrupted. The hub listens at once, so that every other
    node connects while the solvers are built; the node announces itself ready
    (``hil/<rig>/ready/loop``) once they are warm and trials can start."""
    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    access.check_endpoints(endpoints.listen, endpoints.connect, endpoints.tls, endpoints.insecure)  # before the builds
    solvers = Solvers(realtime)
    helpers = realtime_process() if realtime else "normal"  # before Zenoh's threads and the outbox start
    with bus.session(endpoints, say=say) as s:
        say(
            f"loop: rig '{cfg.rig}', listening on {', '.join(endpoints.listen) or '-'}"
            f"{', connected to ' + ', '.join(endpoints.connect) if endpoints.connect else ''}; building the solvers"
        )
        with normal_priority():  # a build is seconds of CPU: shared with the machine, not taken from it
            solvers.preload(preload, say)  # built now, so that a trial starts without delay
        gc.collect()
        gc.freeze()  # what exists now is never scanned again
        gc.disable()  # no collector pause inside a tick; the node collects young objects when idle
        node = LoopNode(cfg, s, solvers=solvers)
        node.scheduling = f"{realtime_priority()}, helpers {helpers}" if realtime else "normal"
        ready = bus.announce(s, node.keys, "loop")
        say(f"loop: ready — rig '{cfg.rig}' at {cfg.rate:g} Hz (scheduling: {node.scheduling})")
        try:
            node.run()
        except KeyboardInterrupt:
            node.runner.stop.set()
        finally:
            ready.undeclare()
