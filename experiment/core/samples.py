"""The loop's raw inputs: one tracker sample and one joystick sample, as the devices sent them."""

from __future__ import annotations

from typing import NamedTuple


class TrackerSample(NamedTuple):
    """A tracker position in room coordinates, stamped by its source [s, m, m]."""

    t: float
    x: float
    y: float


class JoystickSample(NamedTuple):
    """The crossing intention in [0, 1], stamped by its source [s]."""

    t: float
    value: float
