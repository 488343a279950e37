"""The external HMI: a light strip on the vehicle that tells the pedestrian what it is
doing — off, cruising, yielding, about to go — a study factor set per protocol.

Its state follows what the vehicle does (the commanded acceleration and the speed),
by the same rule for every algorithm, so the light can say *that* the car yields but
never *which* algorithm decided it. Pure, and part of the loop's world, so a replay
shows the participant exactly the light they saw.
"""

from __future__ import annotations

from enum import IntEnum

YIELD_DECEL = -0.5  # [m/s²] braking at least this hard reads as yielding
STOPPED = 0.2  # [m/s] slower than this the vehicle stands
GO_ACCEL = 0.1  # [m/s²] accelerating from a yield: about to go
GONE = 3.0  # [m/s] an "about to go" vehicle this fast is cruising again


class Ehmi(IntEnum):
    """The light strip's states (their codes are on the wire and in the tick log)."""

    OFF = 0
    CRUISING = 1
    YIELDING = 2
    ABOUT_TO_GO = 3


def ehmi_state(previous: int, v_veh: float, a_cmd: float, past_crossing: bool) -> Ehmi:
    """The light for a vehicle at speed ``v_veh`` [m/s] commanding ``a_cmd`` [m/s²].

    Yielding starts with braking (or standing still) and holds while the vehicle keeps
    slowing; accelerating out of a yield shows "about to go" until the vehicle is
    under way. Past the crossing the vehicle is simply cruising."""
    if past_crossing:
        return Ehmi.CRUISING
    holding = previous in (Ehmi.YIELDING, Ehmi.ABOUT_TO_GO)
    if a_cmd > GO_ACCEL:
        return Ehmi.ABOUT_TO_GO if holding and v_veh < GONE else Ehmi.CRUISING
    if a_cmd <= YIELD_DECEL or v_veh < STOPPED or previous == Ehmi.YIELDING:
        return Ehmi.YIELDING
    return Ehmi.ABOUT_TO_GO if previous == Ehmi.ABOUT_TO_GO and v_veh < GONE else Ehmi.CRUISING
