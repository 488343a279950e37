"""Several pedestrians in one interaction (issue 25): the loop's companions of the trial's
pedestrian, and the rules that extend to all of them.

The trial's first pedestrian stays where the loop has always kept it (its tick record, its
observation); each further one is a :class:`Companion` in the world, with its own estimate
and intention, and an :class:`~experiment.core.algorithms.base.Observation` of its own in the
first one's ``others``. A companion on the opposite kerb is mirrored across the lane's centre
at the estimate (a road of one lane), so that every model and rule sees each pedestrian as
approaching from its own kerb: ``y_ped`` stays each one's distance to the conflict point.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

from .algorithms.base import Observation
from .metrics import METRICS, group_metrics
from .metrics import ttc as ttc_metric
from .params import ConfigError
from .pedestrian import PedestrianEstimate, initial_estimate, update_estimate
from .samples import JoystickSample, TrackerSample
from .scene import CROSSING, Geometry, pedestrian_passed, zone

if TYPE_CHECKING:
    from .loop import Trial

SIDES = ("near", "opposite")  # the kerb a pedestrian starts from: the first one's, or the far one
MAX_COMPANIONS = 3  # four pedestrians in all: IAMPDM's NLP cap (iampdm_nlp.MAX_PEDESTRIANS)


DEVICE = re.compile(r"^[A-Za-z0-9_-]{1,32}\Z")  # one chunk of hil/<rig>/tracker/<device>
PEDESTRIAN_KEYS = ("tracker", "joystick", "kerb")


def pedestrians_of(value: Any, where: str = "start.pedestrians") -> tuple[dict[str, str], ...]:
    """A start request's ``pedestrians`` (docs/WIRE.md), checked: 2 to MAX_COMPANIONS + 1 of
    {tracker, joystick, kerb}, the first on the near kerb, no device twice; () when left out
    (one pedestrian, whose devices the loop node's own settings name)."""
    if value is None:
        return ()
    n = MAX_COMPANIONS + 1
    if not isinstance(value, list) or not 2 <= len(value) <= n:
        raise ConfigError(f"{where}: expected a list of 2 to {n} pedestrians, each {{tracker, joystick, kerb}}")
    out = []
    for i, p in enumerate(value):
        key = f"{where}[{i}]"
        if not isinstance(p, dict):
            raise ConfigError(f"{key}: expected a mapping of {', '.join(PEDESTRIAN_KEYS)}")
        unknown = sorted(set(p) - set(PEDESTRIAN_KEYS))
        if unknown:
            raise ConfigError(f"{key}.{unknown[0]}: unknown key; allowed: {', '.join(PEDESTRIAN_KEYS)}")
        for device in ("tracker", "joystick"):
            if not isinstance(p.get(device), str) or not DEVICE.match(p[device]):
                given = "required" if device not in p else f"{p[device]!r} is not allowed"
                raise ConfigError(f"{key}.{device}: {given}; expected a device name of 1-32 letters, digits, _ or -")
        kerb = p.get("kerb", "near")
        if kerb not in SIDES or (i == 0 and kerb != "near"):
            allowed = "near (the first pedestrian's kerb is the scene's)" if i == 0 else ", ".join(SIDES)
            raise ConfigError(f"{key}.kerb: {kerb!r} is not allowed; allowed: {allowed}")
        out.append({"tracker": p["tracker"], "joystick": p["joystick"], "kerb": kerb})
    for device in ("tracker", "joystick"):
        names = [p[device] for p in out]
        if len(set(names)) < len(names):
            raise ConfigError(f"{where}: {device} devices {names}; each pedestrian needs their own")
    return tuple(out)


class Companion(NamedTuple):
    """One further pedestrian's state between ticks."""

    estimate: PedestrianEstimate | None
    intention: float


def estimate_of(
    e: PedestrianEstimate | None, s: TrackerSample | None, now: float, trial: Trial, mirrored: bool = False
) -> PedestrianEstimate | None:
    """A pedestrian's estimate after the tracker sample ``s`` (None: none new), in the scene;
    ``mirrored``: one who starts from the opposite kerb, seen as from their own."""
    if s is None:
        return e
    x, y = trial.calibration.to_scene(s.x, s.y)
    if mirrored:
        y = -y
    if e is None:
        return initial_estimate(y, x, s.t, trial.estimator)
    return update_estimate(e, y, x, s.t, now, trial.estimator)


def followed(
    others: tuple[Companion, ...],
    samples: Sequence[tuple[TrackerSample | None, JoystickSample | None]],
    now: float,
    trial: Trial,
) -> tuple[Companion, ...]:
    """The companions after this tick's latest samples (a missing pair: none new)."""
    out = []
    for i, c in enumerate(others):
        tracker, joystick = samples[i] if i < len(samples) else (None, None)
        e = estimate_of(c.estimate, tracker, now, trial, trial.companions[i] == "opposite")
        j = c.intention if joystick is None else min(max(joystick.value, 0.0), 1.0)
        out.append(Companion(e, j))
    return tuple(out)


def observations(
    others: tuple[Companion, ...], t: float, x_veh: float, v_veh: float, a_veh: float, veh_passed: bool, trial: Trial
) -> tuple[Observation, ...]:
    """Each companion's observation, as the first pedestrian's is made (one who has sent no
    sample yet stands on their start mark)."""
    g, out = trial.geometry, []
    for c in others:
        e = c.estimate
        y, v = (e.y, e.v) if e is not None else (g.ped_start, 0.0)
        still = e.still_since if e is not None and e.standing_still(t, trial.estimator) else None
        ttc = ttc_metric(x_veh, v_veh, y)
        passed = pedestrian_passed(y, g)
        out.append(Observation(t, x_veh, v_veh, a_veh, y, v, zone(y, g), c.intention, still, ttc, passed, veh_passed))
    return tuple(out)


def all_passed(first_passed: bool, others: tuple[Companion, ...], g: Geometry) -> bool:
    """Every pedestrian has left the collision zone on their far side."""
    return first_passed and all(c.estimate is not None and pedestrian_passed(c.estimate.y, g) for c in others)


def held_intention(first: float, first_passed: bool, others: tuple[Companion, ...], g: Geometry) -> float:
    """The strongest intention of a pedestrian still to cross: the yield guard holds a yield for it."""
    best = 0.0 if first_passed else first
    for c in others:
        if c.estimate is None or not pedestrian_passed(c.estimate.y, g):
            best = max(best, c.intention)
    return best


def road_path(first_on_road: bool, x_first: float, others: tuple[Companion, ...], g: Geometry) -> float | None:
    """Where along the road the vehicle first meets a pedestrian on the road: the largest of
    their positions (the vehicle comes from +x); None while no one is on it."""
    paths = [x_first] if first_on_road else []
    paths += [c.estimate.x for c in others if c.estimate is not None and zone(c.estimate.y, g) == CROSSING]
    return max(paths) if paths else None


def check_companions(trial: Trial) -> None:
    """Further pedestrians: each from a kerb of SIDES, at most MAX_COMPANIONS, an algorithm made
    for all of them (algorithms.make's pedestrians), and the opposite kerb on a road of one lane."""
    n = len(trial.companions)
    if n > MAX_COMPANIONS or any(side not in SIDES for side in trial.companions):
        raise ConfigError(
            f"trial.companions: {list(trial.companions)!r}; allowed: up to {MAX_COMPANIONS} of {', '.join(SIDES)}"
        )
    if trial.algorithm is not None and getattr(trial.algorithm, "pedestrians", 1) != n + 1:
        raise ConfigError(f"trial.companions: {n + 1} pedestrians, but the algorithm was made for one")
    if "opposite" in trial.companions and trial.geometry.lanes != 1:
        raise ConfigError("trial.companions: a pedestrian from the opposite kerb needs a road of one lane (lanes: 1)")


class CompanionTick(NamedTuple):
    """One further pedestrian at one tick (the store's ``companion_ticks``, docs/DATA.md): their
    estimate and intention as the tick's decision saw them, and the raw samples it consumed."""

    tick: int
    pedestrian: int  # 2, 3, 4: their number in the trial (1 is the tick record's)
    y_ped: float  # [m] their distance to the conflict point (mirrored for the opposite kerb)
    v_ped: float  # [m/s]
    x_ped: float  # [m] along the road
    zone: int  # a scene.Zone
    intention: float
    tracker_t: float  # source time of the tracker sample in use
    joystick_t: float
    tracker_x: float  # [m] raw room position of that sample (inputs as consumed, for replay)
    tracker_y: float
    joystick: float  # raw joystick value as consumed


def companion_ticks(
    tick: int,
    others: tuple[Companion, ...],
    samples: Sequence[tuple[TrackerSample | None, JoystickSample | None]],
    g: Geometry,
) -> list[CompanionTick]:
    """The companions' rows of one tick: ``others`` as the step left them, ``samples`` its inputs."""
    nan, rows = math.nan, []
    for i, c in enumerate(others):
        tracker, joystick = samples[i] if i < len(samples) else (None, None)
        e = c.estimate
        y, v, x = (e.y, e.v, e.x) if e is not None else (g.ped_start, 0.0, 0.0)
        raw = (
            e.t if e is not None else nan,
            joystick.t if joystick is not None else nan,
            tracker.x if tracker is not None else nan,
            tracker.y if tracker is not None else nan,
            joystick.value if joystick is not None else nan,
        )
        rows.append(CompanionTick(tick, i + 2, y, v, x, int(zone(y, g)), c.intention, *raw))
    return rows


def samples_of(rows: Sequence[CompanionTick]) -> tuple[tuple[TrackerSample | None, JoystickSample | None], ...]:
    """The companions' inputs of one tick, from its stored rows (a replay's ``Inputs.others``)."""
    out = []
    for r in sorted(rows, key=lambda r: r.pedestrian):
        tracker = TrackerSample(r.tracker_t, r.tracker_x, r.tracker_y) if not math.isnan(r.tracker_x) else None
        joystick = JoystickSample(r.joystick_t, r.joystick) if not math.isnan(r.joystick) else None
        out.append((tracker, joystick))
    return tuple(out)


def group_metrics_of(records: Sequence[Any], rows: Sequence[CompanionTick], g: Geometry) -> dict[str, Any]:
    """:func:`~experiment.core.metrics.group_metrics` of a trial of several pedestrians from its tick
    records (the first pedestrian's) and its companions' rows (NaN where a tick has no row of one)."""
    ticks = [r.tick for r in records]
    numbers = sorted({r.pedestrian for r in rows})
    y = {n: dict.fromkeys(ticks, math.nan) for n in numbers}
    v = {n: dict.fromkeys(ticks, 0.0) for n in numbers}
    for r in rows:
        y[r.pedestrian][r.tick], v[r.pedestrian][r.tick] = r.y_ped, r.v_ped
    ys = [[rec.y_ped for rec in records], *([y[n][k] for k in ticks] for n in numbers)]
    vs = [[rec.v_ped for rec in records], *([v[n][k] for k in ticks] for n in numbers)]
    t, x, vv = ([getattr(r, f) for r in records] for f in ("t", "x_veh", "v_veh"))
    return group_metrics(t, x, vv, ys, vs, g)


def group_trial_metrics(records: Sequence[Any], g: Geometry, rows: Sequence[CompanionTick]) -> dict[str, float]:
    """A trial of several pedestrians' metrics as a trial's are stored: the group's three."""
    m = group_metrics_of(records, rows, g)
    return {name: m[name] for name in METRICS}
