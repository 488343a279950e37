"""Before a trial starts: every pedestrian back on their own kerb.

A trial that starts while its pedestrian still stands across the road (or on it) has T_end 0:
the loop sees them across at its first tick. A person walks back between trials while the
experimenter waits; a simulated one returns at once, but a session can start the next trial
sooner than their first sample from the start mark arrives. So the session waits, before each
start, until the latest tracker sample of every pedestrian of the trial is on their kerb (not
on the road nor beyond it), and says so when it takes long."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

from ..core.params import build
from ..core.scene import Calibration, Geometry
from ..wire import bus
from ..wire.messages import WireError, decode_tracker

SAY_AFTER = 2.0  # [s] waiting this long, the terminal says whom it waits for
HEARD_WITHIN = 2.0  # [s] a device not heard yet is waited for this long (a new subscription's first samples)


class Kerbside:
    """The latest tracker sample of each device on the rig, to see where the pedestrians stand."""

    def __init__(self, s: Any, rig: str):
        self._sub = s.declare_subscriber(bus.Keys(rig).tracker("*"), bus.fifo(4096))
        self.latest: dict[str, tuple[float, float]] = {}  # device -> room (x, y)

    def _drain(self) -> None:
        while (sample := self._sub.try_recv()) is not None:
            try:
                m = decode_tracker(sample.payload.to_bytes())
            except WireError:
                continue
            self.latest[str(sample.key_expr).rsplit("/", 1)[-1]] = (m.x, m.y)

    def away(self, req: Mapping[str, Any], followed: str | None, unheard: bool = False) -> list[str]:
        """The trackers of the trial ``req`` starts whose pedestrian is not on their kerb: the named
        ones of a trial of several pedestrians, else ``followed`` (the device the loop follows);
        with ``unheard``, those not heard yet too."""
        self._drain()
        g = build(Geometry, req.get("geometry"), "start.geometry")
        cal = build(Calibration, req.get("calibration"), "start.calibration")
        group = req.get("pedestrians") or ([{"tracker": followed, "kerb": "near"}] if followed else [])
        out = []
        for p in group:
            room = self.latest.get(p["tracker"])
            if room is None:  # not heard yet; a silent one the loop's own refusal names
                out += [p["tracker"]] * unheard
                continue
            y = cal.to_scene(*room)[1] * (-1.0 if p.get("kerb") == "opposite" else 1.0)
            if y <= g.kerb:
                out.append(p["tracker"])
        return out

    def wait(self, req: Mapping[str, Any], followed: str | None, say: Callable[[str], None], limit: float) -> None:
        """Until every pedestrian of ``req`` is on their kerb, at most ``limit`` seconds."""
        t0, told = time.monotonic(), False
        while (
            away := self.away(req, followed, time.monotonic() - t0 < HEARD_WITHIN)
        ) and time.monotonic() - t0 < limit:
            if not told and time.monotonic() - t0 > SAY_AFTER:
                say(f"   waiting for the pedestrian{'s' * (len(away) > 1)} on {', '.join(away)} to be back on the kerb")
                told = True
            time.sleep(0.02)

    def close(self) -> None:
        self._sub.undeclare()
