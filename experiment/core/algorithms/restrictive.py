"""RBDM's and NIA's rules over several pedestrians (issue 25, core/group.py)."""

from __future__ import annotations

from typing import Any

from .base import Observation


class MostRestrictive:
    """RBDM's or NIA's rules over several pedestrians: each pedestrian's decision from their own
    observation and memory, the most restrictive (the lowest acceleration) applied; at a tie, the
    first pedestrian's. As the paper's rules extend: any one of them can stop the car."""

    def __init__(self, inner: Any, pedestrians: int):
        self.inner, self.pedestrians = inner, pedestrians
        self.name, self.period = inner.name, inner.period

    def initial_memory(self) -> tuple[Any, ...]:
        return tuple(self.inner.initial_memory() for _ in range(self.pedestrians))

    def decide(self, memory: tuple[Any, ...], obs: Observation) -> tuple[tuple[Any, ...], Any]:
        mems, best = [], None
        for m, o in zip(memory, (obs, *obs.others), strict=True):
            m, d = self.inner.decide(m, o)
            mems.append(m)
            if best is None or d.accel < best.accel:
                best = d
        return tuple(mems), best
