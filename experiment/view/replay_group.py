"""A recorded trial of several pedestrians (issue 25) replayed into the views, as the loop node
told them of it live: the running trial's scene, naming each pedestrian's devices and kerb (a
participant's page follows its own pedestrian's tracker by it), and with each vehicle message
the pedestrians message, every one where they stood (wire.messages.pedestrians_message, from
the tick's record and its companions' rows); and each pedestrian's recorded tracker on their
own device. A recording of one pedestrian has none of this: it replays exactly as before.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ..core.group import CompanionTick, pedestrians_of
from ..wire import bus
from ..wire.messages import (
    TrackerMessage,
    encode_json,
    encode_pedestrians,
    encode_tracker,
    pedestrians_message,
)

if TYPE_CHECKING:  # the recording is handed in by the replay command; the view only reads it
    from ..core.loop import TickRecord
    from ..replay.replay import Recording

EYE_HEIGHT = 1.0  # [m] the tracker's z: the recording keeps the head's room position, not its height
ONE = "replay"  # the tracker device of a trial of one pedestrian, as replays always named it


class Group:
    """One replay's messages of the pedestrians beyond the vehicle message's first, published
    as the loop node publishes them; of a trial of one pedestrian, nothing (``tick`` and
    ``serve`` do nothing, the tracker is ``replay``'s)."""

    def __init__(self, s, rig: str, rec: Recording, scene: dict, color: str):
        group = pedestrians_of(rec.request.get("pedestrians"))
        self.first_tracker = group[0]["tracker"] if group else ONE
        self.kerbs = tuple(p["kerb"] for p in group[1:])
        self.rows = rows_by_tick(rec.companions, len(self.kerbs)) if group else {}
        self.eyes = eyes_by_tick(rec.companions, len(self.kerbs)) if group else {}
        if not group:
            return
        keys = bus.Keys(rig)
        scenario = rec.request.get("scenario") or (rec.info or {}).get("scenario") or ""
        # core.loop.scene_message of the recorded trial: what its views were told when it started
        msg = {"running": True, "color": color, "scenario": scenario, "scene": scene, "pedestrians": list(group)}
        self.scene = encode_json(msg)
        self.key_scene = keys.trial_scene
        self.pub_walkers = s.declare_publisher(keys.pedestrians)
        self.pub_trackers = [s.declare_publisher(keys.tracker(p["tracker"])) for p in group[1:]]
        self.asked = s.declare_queryable(keys.trial_scene, bus.fifo(16))  # a view that joins asks for it
        s.put(keys.trial_scene, self.scene)

    def tick(self, r: TickRecord, tick: int, seq: int, now: float) -> None:
        """Tick record ``r``'s pedestrians message (its tick ``tick``, as its vehicle message's)
        and the companions' trackers; none for a tick without every companion's row."""
        rows = self.rows.get(r.tick)
        if rows is None:
            return
        self.pub_walkers.put(encode_pedestrians(pedestrians_message(seq, now, tick, r, rows, self.kerbs)))
        for pub, eye in zip(self.pub_trackers, self.eyes[r.tick], strict=True):
            if eye is not None:
                pub.put(encode_tracker(TrackerMessage(seq, now, eye[0], eye[1], EYE_HEIGHT, 1.0, 0.0, 0.0, 0.0)))

    def serve(self) -> None:
        """Answer the views that asked for the running trial's scene."""
        if not self.kerbs:
            return
        while (q := self.asked.try_recv()) is not None:
            try:
                q.reply(self.key_scene, self.scene)
            finally:
                q.drop()


def rows_by_tick(rows: tuple[CompanionTick, ...], n: int) -> dict[int, tuple[CompanionTick, ...]]:
    """The companions' rows of each tick, in their order (pedestrian 2 first), for the ticks
    that have a row of every one of the ``n`` companions."""
    of: dict[int, dict[int, CompanionTick]] = {}
    for r in rows:
        of.setdefault(r.tick, {})[r.pedestrian] = r
    return {
        t: tuple(each[p] for p in range(2, n + 2)) for t, each in of.items() if len(each.keys() & range(2, n + 2)) == n
    }


def eyes_by_tick(rows: tuple[CompanionTick, ...], n: int) -> dict[int, tuple[tuple[float, float] | None, ...]]:
    """Each companion's latest raw tracker position at each tick (None: no sample yet), so a
    seek shows a companion's page where they stood, as the first pedestrian's tick record does."""
    latest: list[tuple[float, float] | None] = [None] * n
    out = {}
    for r in sorted(rows, key=lambda r: (r.tick, r.pedestrian)):
        if 2 <= r.pedestrian <= n + 1 and not math.isnan(r.tracker_x):
            latest[r.pedestrian - 2] = (r.tracker_x, r.tracker_y)
        out[r.tick] = tuple(latest)
    return out
