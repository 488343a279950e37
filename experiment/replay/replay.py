"""Replay of recorded trials through the loop's own step, headless and as fast as the machine allows.

A tick record holds the inputs the loop consumed at that tick — the tracker sample's
source time and room position, the joystick's, the watchdog's verdict — so feeding
them to :func:`experiment.core.loop.step`, from the world the trial's start request
builds, reproduces every decision and state of a trial recorded headless or live over
Zenoh. Every field is compared except the solver's wall time, which no run repeats.

A *counterfactual* replay runs another algorithm or parameter set against the same
recorded pedestrian: open loop, since the recorded person cannot react to a vehicle
that now drives differently.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from ..core.group import CompanionTick, companion_ticks, samples_of
from ..core.loop import Inputs, TickRecord, Trial, initial_world, step, trial_from_request
from ..core.metrics import metrics_of_ticks
from ..core.outcome import STEP_ENDS as STEP_ENDS  # the ends the step itself decides
from ..core.params import build
from ..core.samples import JoystickSample, TrackerSample
from ..core.scene import Geometry

FIELDS = TickRecord._fields
TIMING = ("solve_ms",)  # wall time of a solve: never the same twice, and no decision rests on it
_SKIP = tuple(FIELDS.index(f) for f in TIMING)
_new = tuple.__new__


class Recording(NamedTuple):
    """One recorded trial: what it was started with and every tick the loop stepped."""

    participant: str
    trial_id: str
    request: dict[str, Any]  # the loop's start request (docs/WIRE.md): algorithm, parameters, geometry, timing
    ticks: list[TickRecord]
    end: str = ""  # why it ended, as stored ("" unknown)
    info: dict[str, Any] | None = None  # the stored trial: scenario, color, metrics, flags, events
    companions: tuple[CompanionTick, ...] = ()  # a trial of several pedestrians: the others' rows, by tick

    @property
    def algorithm(self) -> str:
        return str(self.request.get("algorithm", ""))


class Difference(NamedTuple):
    """The first place where a replay departs from its recording."""

    tick: int
    t: float  # [s]
    field: str
    recorded: Any
    replayed: Any


@dataclass
class ReplayResult:
    participant: str
    trial: str
    algorithm: str
    color: str
    ticks: int
    identical: bool
    max_abs_diff: float  # largest difference of a numeric field (inf where only one side is NaN)
    first: Difference | None
    differing_ticks: int
    differing_fields: tuple[str, ...]
    recorded_s: float  # [s] trial time the recording covers
    wall_s: float  # [s] the replay's wall time: stepping and comparing every tick
    records: list[TickRecord] = field(repr=False, default_factory=list)

    @property
    def speedup(self) -> float:
        """Recorded duration over the replay's wall time."""
        return self.recorded_s / self.wall_s if self.wall_s > 0 else math.inf

    def summary(self, unblind: bool = False) -> dict[str, Any]:
        """The replay as JSON data (``experiment replay --json``); the algorithm only unblinded."""
        return {
            "participant": self.participant,
            "trial": self.trial,
            "ticks": self.ticks,
            "identical": self.identical,
            "max_abs_diff": self.max_abs_diff,
            "first_diff_tick": self.first.tick if self.first else None,
            "speedup": self.speedup,
            "color": self.color,
            **({"algorithm": self.algorithm} if unblind else {}),
            "first_diff_field": self.first.field if self.first else None,
            "differing_ticks": self.differing_ticks,
            "recorded_s": self.recorded_s,
            "wall_s": self.wall_s,
        }


def recorded_inputs(r: TickRecord) -> Inputs:
    """The inputs a recorded tick consumed (NaN: no sample yet).

    ``tracker_t`` is the source time of the sample the estimate last used; an older
    sample in the slot changed nothing live, and repeats that time here, so it changes
    nothing in the replay either."""
    # tuple.__new__ with every field in order: the named tuples' own constructors cost 0.1 µs more each
    tracker = None if r.tracker_x != r.tracker_x else _new(TrackerSample, (r.tracker_t, r.tracker_x, r.tracker_y))
    joystick = None if r.joystick != r.joystick else _new(JoystickSample, (r.joystick_t, r.joystick))
    return _new(Inputs, (tracker, joystick, r.stale, ()))


def trial_of(request: Mapping[str, Any], algorithm: str | None = None, parameters: Mapping | None = None) -> Trial:
    """The trial a start request describes, optionally with another algorithm or parameter set."""
    req = dict(request)
    if algorithm is not None:
        req["algorithm"] = algorithm
        req["parameters"] = dict(parameters or {})
    elif parameters is not None:
        req["parameters"] = dict(parameters)
    return trial_from_request(req)[0]


def replay(rec: Recording, trial: Trial | None = None) -> ReplayResult:
    """Step the recorded inputs through the loop and compare every tick with the recording."""
    trial = trial or trial_of(rec.request)
    recorded = rec.ticks
    collecting = gc.isenabled()
    gc.disable()  # as in the loop node: no collector pauses, and a replay allocates in bursts
    try:
        t0 = time.perf_counter()
        world = initial_world(trial)
        out: list[TickRecord] = []
        ended_at, end = -1, ""
        by_tick: dict[int, list[CompanionTick]] = {}
        for c in rec.companions:
            by_tick.setdefault(c.tick, []).append(c)
        again: list[CompanionTick] = []  # the companions' rows as the replay makes them
        for r in recorded:
            inputs = recorded_inputs(r)
            if world.others:  # each companion's samples as consumed at this tick
                inputs = inputs._replace(others=samples_of(by_tick.get(r.tick, ())))
            world, _, new = step(world, inputs, trial)
            out.append(new)
            if world.others:
                again += companion_ticks(new.tick, world.others, inputs.others, trial.geometry)
            if world.end and ended_at < 0:
                ended_at, end = new.tick, world.end
        worst, first, n_ticks, fields = compare(recorded, out)
        if first is None and repr(tuple(again)) != repr(tuple(rec.companions)):  # repr: NaN equals NaN
            bad = next((a for a, b in zip(rec.companions, again) if repr(a) != repr(b)), None)
            tick = bad.tick if bad is not None else (recorded[-1].tick if recorded else 0)
            first = Difference(tick, tick / trial.rate, "companions", bad, None)
            n_ticks, fields = max(n_ticks, 1), (*fields, "companions")
        wall = time.perf_counter() - t0
    finally:
        if collecting:
            gc.enable()
    if rec.end in STEP_ENDS or end:  # the trial must end where, and as, it ended live
        last = recorded[-1] if recorded else None
        expected = (last.tick if last else -1, rec.end if rec.end in STEP_ENDS else "")
        if (ended_at, end) != expected and (first is None or ended_at <= first.tick):
            tick = ended_at if ended_at >= 0 else expected[0]
            first = Difference(tick, tick / trial.rate, "end", expected[1] or "(still running)", end or "(running)")
            n_ticks, fields = max(n_ticks, 1), (*fields, "end") if "end" not in fields else fields
    return ReplayResult(
        rec.participant,
        rec.trial_id,
        rec.algorithm,
        str(rec.request.get("color") or (rec.info or {}).get("color") or ""),
        len(recorded),
        first is None,
        worst,
        first,
        n_ticks,
        fields,
        len(recorded) / trial.rate,
        wall,
        out,
    )


def compare(recorded: list[TickRecord], replayed: list[TickRecord]) -> tuple[float, Difference | None, int, tuple]:
    """(max_abs_diff, first difference, number of differing ticks, differing fields), every field
    but the timing ones compared exactly (NaN equals NaN)."""
    worst, first, n, seen = 0.0, None, 0, {}
    for a, b in zip(recorded, replayed):
        if a == b:  # the common case, at C speed
            continue
        differs = False
        for i, x, y in _differences(a, b):
            differs = True
            seen[FIELDS[i]] = True
            if first is None:
                first = Difference(a.tick, a.t, FIELDS[i], x, y)
            if _numeric(x) and _numeric(y):
                worst = max(worst, math.inf if (x != x) != (y != y) else abs(x - y))
        n += differs
    if len(recorded) != len(replayed):
        n += abs(len(recorded) - len(replayed))
    return worst, first, n, tuple(seen)


def _differences(a: tuple, b: tuple):
    for i, (x, y) in enumerate(zip(a, b)):
        if i in _SKIP or x == y or (x != x and y != y):
            continue
        yield i, x, y


def _numeric(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def describe(result: ReplayResult, unblind: bool = False) -> str:
    """One line for a person: identical, or where and how the replay departs; the color, and
    the algorithm behind it only ``unblind``."""
    who = f"color {result.color or '-'}" + (f" = {result.algorithm}" if unblind else "")
    head = f"{result.trial} ({who}, {result.ticks} ticks, {result.recorded_s:.1f} s)"
    if result.identical:
        return f"{head}: identical, replayed {result.speedup:.0f}× real time"
    d = result.first
    assert d is not None
    return (
        f"{head}: DIFFERS from tick {d.tick} (t = {d.t:.3f} s), field {d.field}: recorded {d.recorded!r}, "
        f"replayed {d.replayed!r}; {result.differing_ticks} ticks differ (fields: {', '.join(result.differing_fields)})"
        f"; max |Δ| {result.max_abs_diff:.3g}"
    )


# -- counterfactual replay ----------------------------------------------------------------------------


def counterfactual(
    rec: Recording, algorithm: str | None = None, parameters: Mapping | None = None
) -> tuple[list[TickRecord], str]:
    """Another algorithm (or parameter set) against the recorded pedestrian, open loop.

    Runs until that trial ends by itself or the recorded inputs run out (the person's
    last moves were recorded for the vehicle they saw, not for this one); returns its
    tick records and why it ended ("recording_end" when the inputs ran out)."""
    trial = trial_of(rec.request, algorithm, parameters)
    world = initial_world(trial)
    out = []
    for r in rec.ticks:
        world, _, new = step(world, recorded_inputs(r), trial)
        out.append(new)
        if world.end:
            return out, world.end
    return out, "recording_end"


def metrics_of(records: list[TickRecord], request: Mapping[str, Any]) -> dict[str, float]:
    """T_end, TTC_avg and DST_avg of a list of tick records (SPEC §7)."""
    m = metrics_of_ticks(records, build(Geometry, request.get("geometry"), "start.geometry"))
    m["min_distance"] = min((math.hypot(r.x_veh, r.y_ped) for r in records), default=math.nan)
    m["min_v_veh"] = min((r.v_veh for r in records), default=math.nan)
    m["fallbacks"] = sum(r.fallback and r.decided for r in records)
    return m
