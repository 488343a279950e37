"""How a trial ends and what it leaves: the end reasons, the flags that mark its data, and
:class:`TrialResult`, the one record of a finished trial's outcome on its way from the loop
(or the simulated session) to the store.

The wire's ``trial_ended`` and the store's trial row keep their own formats (docs/WIRE.md,
docs/DATA.md): what reads them checks their strings here (:func:`end_of`, :func:`flags_of`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any, Literal, NamedTuple, NewType, cast, get_args

from .metrics import metrics_of_ticks
from .scene import Geometry

StepEnd = Literal["complete", "vehicle_far", "timeout", "aborted:watchdog"]  # the ends the step itself decides
STEP_ENDS: tuple[StepEnd, ...] = get_args(StepEnd)
Aborted = NewType("Aborted", str)  # "aborted:<reason>": stopped before its end (a stop request, the session)
End = StepEnd | Aborted
Flag = Literal[
    "conflict", "traffic_conflict", "timeout", "watchdog:tracker", "watchdog:joystick", "watchdog:tracker+joystick"
]
FLAGS: tuple[Flag, ...] = get_args(Flag)


def aborted_end(reason: str) -> Aborted:
    """The end of a trial stopped before its end, for ``reason`` (e.g. "shutdown", "experimenter")."""
    return Aborted(f"aborted:{reason}")


class TrialResult(NamedTuple):
    """A finished trial's outcome: why it ended, its metrics, what marks its data, how many ticks."""

    end: End
    metrics: dict[str, float]  # T_end, TTC_avg, DST_avg (metrics.METRICS); none for an attempt stopped at once
    flags: tuple[Flag, ...]
    ticks: int

    @property
    def status(self) -> Literal["complete", "aborted"]:
        """The status its trial row gets (docs/DATA.md): an aborted attempt, or a complete trial."""
        return "aborted" if self.end.startswith("aborted") else "complete"


def marked_flags(end: End, flags: Iterable[Flag]) -> tuple[Flag, ...]:
    """What marks a trial's data: its world's flags, and "timeout" when it timed out."""
    return (*flags, "timeout") if end == "timeout" else tuple(flags)


def trial_result(
    end: End,
    flags: Iterable[Flag],
    ticks: Sequence[Any],
    geometry: Geometry,
    metrics: Callable[..., dict[str, float]] = metrics_of_ticks,
) -> TrialResult:
    """The outcome of a trial that ended ``end`` with its world's ``flags`` and these tick
    records, its metrics computed from them."""
    return TrialResult(end, metrics(ticks, geometry), marked_flags(end, flags), len(ticks))


def end_of(text: Any) -> End:
    """An end reason read from the wire or a store, checked."""
    if text in STEP_ENDS:
        return cast(StepEnd, text)
    if isinstance(text, str) and text.startswith("aborted:"):
        return Aborted(text)
    raise ValueError(f"end {text!r}: expected one of {', '.join(STEP_ENDS)} or aborted:<reason>")


def flags_of(items: Iterable[Any]) -> tuple[Flag, ...]:
    """Flags read from the wire or a store, checked."""
    out = tuple(items)
    for f in out:
        if f not in FLAGS:
            raise ValueError(f"flag {f!r}: expected one of {', '.join(FLAGS)}")
    return cast(tuple[Flag, ...], out)
