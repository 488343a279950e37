"""The recorder: the loop's tick batches and events of one rig, into a participant store.

A session's recorder stores only what the loop node that accepted the trial sealed
with that trial's key (the key came back in the start reply, which Zenoh routes to the
requester alone): a forged batch or event is rejected and counted, never stored. The
reply and the trial's first messages travel different paths, and ``trial_started`` often
arrives first: a message of a trial without a key yet is held (``HOLD``) and verified
when the key comes.
"""

from __future__ import annotations

import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

from ..wire import bus
from ..wire.messages import WireError, authentic, decode_json
from .store import Store

HOLD = 5.0  # [s] a sealed message waits for its trial's key (the start reply) before it is rejected
MAX_HELD = 20_000  # messages held at most: a flood of unknown trials is rejected at once beyond


class Recorder:
    """Writes the loop's tick batches and events of one rig into a store.

    Drained by its owner (``poll``), so it needs no thread of its own: the session
    manager polls it while it waits for a trial, ``experiment record`` in a loop.
    With ``verify`` (the default) only trials announced by :meth:`expect` are stored,
    and only messages that carry their seal; ``experiment record`` is a capture tool
    that cannot know the keys and stores what it hears (``verify=False``)."""

    def __init__(self, session, rig: str, store, verify: bool = True, hold: float = HOLD):
        keys = bus.Keys(rig)
        self.store, self.verify, self.hold = store, verify, hold
        self._ticks = session.declare_subscriber(keys.trial_ticks, bus.fifo(4096))
        self._events = session.declare_subscriber(keys.trial_events, bus.fifo(1024))
        self.keys: dict[str, bytes] = {}  # trial id -> the key its loop node sealed it with
        self.rejected: Counter[str] = Counter()  # malformed, unknown_trial, forged (counted, never raised)
        self.batches: defaultdict[str, set] = defaultdict(set)  # batch numbers stored, per trial
        # messages not yet stored, (arrival, payload, seal, decoded), per subscriber, in order: those of a
        # trial whose key has not come yet stay (up to ``hold``)
        self._held: dict[str, list[tuple[float, bytes, bytes | None, dict]]] = {"ticks": [], "events": []}

    def expect(self, trial_id: str, key_hex: str) -> None:
        """Accept the trial's messages sealed with this key (from the loop's start reply)."""
        self.keys[trial_id] = bytes.fromhex(key_hex)

    def _arrived(self, kind: str, sub) -> list[dict]:
        """The messages of ``sub`` to store now, in arrival order. One of a trial without a
        key yet is held up to ``hold`` seconds (its start reply travels another path and may
        come after it; a trial's messages keep their order), then rejected as unknown."""
        now, held = time.monotonic(), self._held[kind]
        while (sample := sub.try_recv()) is not None:
            payload = sample.payload.to_bytes()
            tag = sample.attachment.to_bytes() if sample.attachment is not None else None
            if (m := self._decoded(payload)) is not None:
                held.append((now, payload, tag, m))
        out: list[dict] = []
        keep: list[tuple[float, bytes, bytes | None, dict]] = []
        for item in held:
            arrival, payload, tag, m = item
            tid = m["trial_id"]
            if self.verify and tid not in self.keys:
                if now - arrival < self.hold and len(keep) < MAX_HELD:
                    keep.append(item)
                else:
                    self.rejected["unknown_trial"] += 1
            elif self.verify and not authentic(self.keys[tid], payload, tag):
                self.rejected["forged"] += 1
            else:
                out.append(m)
        self._held[kind] = keep
        return out

    def _decoded(self, payload: bytes) -> dict | None:
        try:
            m = decode_json(payload)
            if not isinstance(m["trial_id"], str):
                raise TypeError("trial_id")
            return m
        except (WireError, KeyError, TypeError):
            self.rejected["malformed"] += 1
            return None

    def poll(self) -> list[dict]:
        """Store what has arrived; the events, for the caller to act on."""
        for m in self._arrived("ticks", self._ticks):
            try:
                self.store.add_ticks(m["trial_id"], m["fields"], m["rows"])
                if "companions" in m:  # a trial of several pedestrians
                    self.store.add_companion_ticks(m["trial_id"], m["companion_fields"], m["companions"])
                self.batches[m["trial_id"]].add(m.get("batch"))
            except (KeyError, ValueError, TypeError):
                self.rejected["malformed"] += 1
        events = []
        for m in self._arrived("events", self._events):
            try:
                m.pop("v", None)
                name, trial_id, t = m.pop("event"), m.pop("trial_id"), m.pop("t", None)
                self.store.add_event(name, trial_id, t, **m)
                events.append({"event": name, "trial_id": trial_id, "t": t, **m})
            except (KeyError, ValueError, TypeError):
                self.rejected["malformed"] += 1
        return events

    def close(self) -> None:
        self._ticks.undeclare()
        self._events.undeclare()


def run_recorder(rig: str, endpoints: bus.Endpoints, path, duration: float | None = None, say=None) -> int:
    """``experiment record``: store every trial of a rig until interrupted."""
    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    t0 = time.monotonic()
    n = 0
    with Store(Path(path), create=True) as store, bus.session(endpoints, say=say) as s:
        rec = Recorder(s, rig, store, verify=False)
        say(f"record: rig '{rig}' into {path}")
        try:
            while duration is None or time.monotonic() - t0 < duration:
                for e in rec.poll():
                    n += 1
                    if e["event"] == "trial_ended":
                        say(f"record: {e['trial_id']} ended ({e.get('end')}), {e.get('ticks')} ticks")
                time.sleep(0.05)
            rec.poll()
        except KeyboardInterrupt:
            rec.poll()
        rec.close()
    return n
