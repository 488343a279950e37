"""The simulated person's script in a scenario, as parameters: what they want at the kerb,
whether and when they change their mind, how they use the button, and the ranges their
situation is drawn from. A protocol's scenario carries one (``person:``), so that
rehearsals, demos and virtual studies simulate any scenario, not only the paper's four.

A range a script leaves out is the person's own trait, drawn as :func:`people.draw_traits`
draws it; one it gives is drawn after the traits, in the order of the fields below, so a
script that gives none draws exactly what a person of the paper's scenarios draws.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields

from .params import Range, param

# cross before the vehicle, after it, press and never cross, or (a companion) cross when the first pedestrian does
INTENTS = ("before", "after", "stay", "follow")
CHANGES = ("none", "before", "after", "stay")
TRIGGERS = ("time", "distance", "ttc")
PRESSES = ("while_first", "always", "never")
SCENARIO_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,31}\Z")  # a protocol's key, the wire's start.scenario


@dataclass(frozen=True)
class Script:
    """Rehearsals, demos and virtual studies simulate the scenario's trials with it (SPEC §10).
    A range is drawn per trial; a number is that value."""

    intent: str = param(
        "before",
        choices=INTENTS,
        doc="what they want at the kerb: cross before the vehicle, after it, press and never cross, or (a "
        "companion) cross when the first pedestrian does",
    )
    change_to: str = param("none", choices=CHANGES, doc="the intent a change of mind turns to; none: no change of mind")
    change_when: str = param(
        "time", choices=TRIGGERS, doc="what brings the change: time at the kerb, the vehicle's distance, or its TTC"
    )
    press: str = param(
        "while_first",
        choices=PRESSES,
        doc="they hold the button while they want to cross first (the paper's instruction), throughout, or never",
    )
    # ranges drawn per trial (a number: that value); left out: the person's own trait
    approach: Range | None = param(
        None,
        lo=0.0,
        hi=1000.0,
        unit="m",
        doc="the vehicle's distance at which they walk to the kerb; left out: [40, 60]",
    )
    walk_speed: Range | None = param(None, lo=0.3, hi=3.0, unit="m/s", doc="their walking speed; left out: [1.1, 1.6]")
    gap: Range | None = param(
        None, lo=0.5, hi=30.0, unit="s", doc="the TTC they accept to cross first (eq. 2); left out: [2.5, 4.5]"
    )
    reaction: Range | None = param(
        None, lo=0.0, hi=10.0, unit="s", doc="hesitation: from a decision to the first step; left out: [0.3, 0.8]"
    )
    change_at: Range | None = param(
        None,
        lo=0.0,
        hi=1000.0,
        unit="s, m or s",
        doc="when the change comes: s at the kerb (left out: [1.5, 4]), m of distance or s of TTC",
    )
    step_back: Range | None = param(
        None, lo=0.0, hi=3.0, unit="m", doc="how far a change of mind to 'after' steps back; left out: [0.4, 0.8]"
    )

    def __post_init__(self) -> None:
        for f in fields(self):  # a number is the range [v, v]; a list a range (as the protocol reads them)
            r = getattr(self, f.name)
            if not f.metadata["choices"] and r is not None:
                object.__setattr__(
                    self, f.name, (float(r), float(r)) if isinstance(r, (int, float)) else tuple(map(float, r))
                )
        if self.change_to != "none" and self.change_when != "time" and self.change_at is None:
            raise ValueError(f"change_at: needed when change_when is {self.change_when}")

    def ranges(self) -> list[tuple[str, Range]]:
        """(the person's trait, its range) for each range the script gives, in drawing order."""
        given = [(f.name, getattr(self, f.name)) for f in fields(self) if not f.metadata["choices"]]
        return [(TRAIT.get(name, name), r) for name, r in given if r is not None]

    def presses(self, intent: str) -> bool:
        """Whether the person holds the button while their intent is ``intent``."""
        return self.press == "always" or (self.press == "while_first" and intent in ("before", "stay", "follow"))


TRAIT = {"approach": "start_distance", "change_at": "delay"}  # a script's range -> the Traits field it draws

# The paper's four scenarios (SPEC §8), and a test of the deadlock breaker; protocols/varga2026.yaml
# states them, and a protocol's scenario of one of these names without a script gets its own.
DELAYED_APPROACH = (60.0, 78.0)  # a change of mind needs time to play out: they reach the kerb while the car is far
SCRIPTS = {
    "crossing": Script(intent="before"),
    "remaining": Script(intent="after"),
    "delayed_crossing": Script(intent="after", change_to="before", approach=DELAYED_APPROACH),
    "delayed_remaining": Script(intent="before", change_to="after", approach=DELAYED_APPROACH),
    "press_and_stay": Script(intent="stay"),
}
PAPER_SCENARIOS = ("crossing", "remaining", "delayed_crossing", "delayed_remaining")


@dataclass(frozen=True)
class CompanionScript:
    """A further pedestrian of a group (core/group.py): their own script, their kerb, and where
    they stand along it beside the first pedestrian."""

    script: Script
    side: str = "near"  # group.SIDES: the first pedestrian's kerb, or the opposite one
    offset: float = 1.0  # [m] along the road from the first pedestrian's place


def _c(side: str = "near", offset: float = 1.0, **script: object) -> CompanionScript:
    return CompanionScript(Script(**script), side, offset)  # type: ignore[arg-type]


# Simulated groups (issue 25): the first pedestrian's script and up to three companions; a group of
# N pedestrians takes the first N − 1. A follower goes when the first pedestrian steps onto the
# road (after their own reaction, with a last look); the hesitant one changes their mind at the
# kerb; a late joiner reaches the kerb when the car is already near.
GROUPS: dict[str, tuple[Script, tuple[CompanionScript, ...]]] = {
    "leader_follower": (
        Script(intent="before"),
        (_c(offset=0.8, intent="follow"), _c(offset=-0.8, intent="follow"), _c(offset=1.6, intent="follow")),
    ),
    "decided_hesitant": (
        Script(intent="before"),
        (
            _c(offset=1.0, intent="before", change_to="after", change_at=(0.5, 2.0)),
            _c(offset=-1.0, intent="after", change_to="before", change_at=(1.0, 3.0)),
            _c(offset=2.0, intent="before", change_to="after", change_at=(0.5, 2.0)),
        ),
    ),
    "opposite_kerbs": (
        Script(intent="before"),
        (
            _c("opposite", 0.5, intent="before"),
            _c("near", 1.0, intent="after"),
            _c("opposite", -0.5, intent="after", change_to="before", change_at=(1.0, 3.0)),
        ),
    ),
    "late_joiner": (
        Script(intent="after"),
        (
            _c(offset=1.0, intent="before", approach=(15.0, 30.0)),
            _c(offset=-1.0, intent="before", approach=(25.0, 40.0)),
            _c(offset=1.8, intent="follow", approach=(20.0, 35.0)),
        ),
    ),
}
