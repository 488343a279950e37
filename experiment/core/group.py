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

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

from .algorithms.base import Observation
from .metrics import ttc as ttc_metric
from .params import ConfigError
from .pedestrian import PedestrianEstimate, initial_estimate, update_estimate
from .scene import CROSSING, Geometry, pedestrian_passed, zone

if TYPE_CHECKING:
    from .loop import JoystickSample, TrackerSample, Trial

SIDES = ("near", "opposite")  # the kerb a pedestrian starts from: the first one's, or the far one
MAX_COMPANIONS = 3  # four pedestrians in all: IAMPDM's NLP cap (iampdm_nlp.MAX_PEDESTRIANS)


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
