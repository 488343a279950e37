"""What the loop node tells the store and the views of its trials, all encoded and sent on
the outbox thread: tick batches and events sealed with the trial's key, the trial's end
(``trial_ended``, its metrics computed there), and the running trial's scene.
"""

from __future__ import annotations

import math
import secrets
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

from ..core.group import CompanionTick, group_trial_metrics
from ..core.loop import TickRecord, Trial, World, scene_message
from ..core.metrics import METRICS, metrics_of_ticks
from ..core.outcome import End, Flag, TrialResult, aborted_end, marked_flags, trial_result
from ..core.scene import Geometry
from ..wire import bus
from ..wire.messages import encode_json, encode_pedestrians, seal
from ..wire.messages import pedestrians_message as walkers_message
from .runtime import Outbox

TICK_BATCH = 9  # records per published tick batch (10 batches a second at 90 Hz)
FIELDS = list(TickRecord._fields)
COMPANION_FIELDS = list(CompanionTick._fields)


class TrialMessages:
    """One rig's trial messages. ``metrics`` computes a trial's metrics from its ticks (a test
    hands in one that fails: its ``trial_ended`` still goes out at once, naming the error)."""

    def __init__(self, outbox: Outbox, keys: bus.Keys, metrics: Callable[..., dict[str, float]] = metrics_of_ticks):
        self.outbox, self.keys, self.metrics = outbox, keys, metrics
        self.trial_id: str | None = None
        self.key = b""  # seals this trial's ticks and events
        self.batches = 0  # tick batches sent of this trial
        self.batch: list[TickRecord] = []
        self.companions: list[CompanionTick] = []  # the batch's further pedestrians' rows (a trial of several)
        self.scene = encode_json(scene_message(None))  # what a view that joins now is told

    def begin(self, trial_id: str) -> str:
        """A new trial: its key, hex, for the start reply alone (a reply is routed to its requester)."""
        self.trial_id, self.key, self.batches, self.batch = trial_id, secrets.token_bytes(32), 0, []
        self.companions = []
        return self.key.hex()

    def event(self, event: str, t: float, **fields: Any) -> None:
        msg, key = {"event": event, "trial_id": self.trial_id, "t": t, **fields}, self.key
        self.outbox.call(lambda: self._send_sealed(self.keys.trial_events, msg, key), "trial_event")

    def add(self, rec: TickRecord, companions: Sequence[CompanionTick] = ()) -> None:
        """A tick's record (and its further pedestrians' rows), batched for the store."""
        self.batch.append(rec)
        self.companions += companions
        if len(self.batch) >= TICK_BATCH:
            self.flush()

    def flush(self) -> None:
        batch, others, tid, n, key = self.batch, self.companions, self.trial_id, self.batches, self.key

        def send() -> None:  # encoded and sealed off the tick
            msg: dict[str, Any] = {"trial_id": tid, "batch": n, "fields": FIELDS, "rows": [list(r) for r in batch]}
            if others:
                msg |= {"companion_fields": COMPANION_FIELDS, "companions": [list(r) for r in others]}
            self._send_sealed(self.keys.trial_ticks, msg, key)

        self.outbox.call(send, "ticks")
        self.batch, self.companions, self.batches = [], [], n + 1

    def end(
        self,
        t: float,
        end: End,
        flags: Sequence[Flag],
        recs: list[TickRecord],
        geometry: Geometry,
        misses: int,
        companions: Sequence[CompanionTick] = (),
    ) -> None:
        """The trial's last batch, then ``trial_ended`` with its metrics (of a trial of several
        pedestrians, with their ``companions`` rows: the group's), made off the loop's thread.
        Should they fail, the event goes at once all the same — end ``aborted:internal``, no
        metrics, ``error`` naming the cause — and the failure is the outbox's to log and count."""
        if self.batch:
            self.flush()
        tid, key, batches, metrics = self.trial_id, self.key, self.batches, self.metrics
        if companions:
            metrics = partial(group_trial_metrics, rows=companions)

        def publish() -> None:
            error: Exception | None = None
            try:
                result = trial_result(end, flags, recs, geometry, metrics)
            except Exception as e:
                error = e
                nothing = dict.fromkeys(METRICS, math.nan)
                result = TrialResult(aborted_end("internal"), nothing, marked_flags(end, flags), len(recs))
            ended: dict[str, Any] = {"event": "trial_ended", "trial_id": tid, "t": t, "end": result.end}
            ended |= {"ticks": result.ticks, "batches": batches, "metrics": result.metrics, "flags": list(result.flags)}
            ended["deadline_misses"] = misses
            if error is not None:
                ended["error"] = f"the loop node could not compute the metrics: {type(error).__name__}: {error}"
            self._send_sealed(self.keys.trial_events, ended, key)
            if error is not None:
                raise error

        self.outbox.call(publish, "trial_ended")

    def publish_scene(self, trial: Trial | None, info: dict) -> None:
        def publish() -> None:  # on the outbox thread: encoding is no work for the tick
            self.scene = encode_json(scene_message(trial, info))
            self.outbox.send(self.keys.trial_scene, self.scene)

        self.outbox.call(publish, "scene")

    def answer_scene(self, q: Any) -> None:
        """The scene, to a view that joined: as it stands when the outbox gets to it, after any
        start or end queued before (the same bytes for every view)."""
        self.outbox.call(lambda: answer(q, self.keys.trial_scene, self.scene), "scene_reply")

    def _send_sealed(self, key_expr: str, msg: dict, key: bytes) -> None:
        """On the outbox thread: a trial's message with the tag that proves it comes from here."""
        payload = encode_json(msg)
        self.outbox.send(key_expr, payload, seal(key, payload))


def pedestrians_message(
    seq: int, now: float, rec: TickRecord, world: World, trial: Trial, rows: Sequence[CompanionTick]
) -> bytes:
    """The pedestrians message of a tick of a trial of several (WIRE.md), from the tick's record
    and its companions' ``rows`` (companion_ticks of ``world.others``): each drawn where they
    stand (the opposite kerb's mirrored back), the first as in ``rec``; a replay builds it so too."""
    return encode_pedestrians(walkers_message(seq, now, world.tick, rec, rows, trial.companions))


def answer(q: Any, key: str, payload: bytes) -> None:
    """Reply to a query, and let it go."""
    try:
        q.reply(key, payload)
    finally:
        q.drop()
