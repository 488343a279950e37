"""The recorder: the loop's tick batches and events of one rig, into a participant store."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..wire import bus
from ..wire.messages import WireError, decode_json
from .store import Store


class Recorder:
    """Writes the loop's tick batches and events of one rig into a store.

    Drained by its owner (``poll``), so it needs no thread of its own: the session
    manager polls it while it waits for a trial, ``experiment record`` in a loop."""

    def __init__(self, session, rig: str, store):
        keys = bus.Keys(rig)
        self.store = store
        self._ticks = session.declare_subscriber(keys.trial_ticks, bus.fifo(4096))
        self._events = session.declare_subscriber(keys.trial_events, bus.fifo(1024))
        self.bad = 0  # messages that were not valid (counted, never raised)

    def poll(self) -> list[dict]:
        """Store what has arrived; the events, for the caller to act on."""
        while (sample := self._ticks.try_recv()) is not None:
            try:
                m = decode_json(sample.payload.to_bytes())
                self.store.add_ticks(str(m["trial_id"]), m["fields"], m["rows"])
            except (WireError, KeyError, ValueError, TypeError):
                self.bad += 1
        events = []
        while (sample := self._events.try_recv()) is not None:
            try:
                m = decode_json(sample.payload.to_bytes())
                m.pop("v", None)
                name, trial_id, t = m.pop("event"), m.pop("trial_id", None), m.pop("t", None)
                self.store.add_event(name, trial_id, t, **m)
                events.append({"event": name, "trial_id": trial_id, "t": t, **m})
            except (WireError, KeyError, ValueError, TypeError):
                self.bad += 1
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
        rec = Recorder(s, rig, store)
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
