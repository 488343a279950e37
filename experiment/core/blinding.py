"""What a blinded output may say of a decision.

Each algorithm names its decisions in its own words (``mpc``, ``fallback_plan:…``,
``rule_yield``, ``nia_cruise``) and only IAMPDM fills the solver fields, so the raw
tick log names the algorithm behind a color. A blinded output says instead what the
vehicle did — from its acceleration, by one rule for every algorithm — which is no
more than the participant saw, and leaves out every field that only describes how
an algorithm decided.
"""

from __future__ import annotations

ACCEL = 0.3  # [m/s²] beyond this the vehicle is accelerating or braking; within it, steady (or standing)

CODES = ("steady", "accelerate", "brake", "minimal_risk")  # the whole vocabulary of blinded statuses

# tick fields that describe the algorithm's decision, not the vehicle: only in unblinded outputs
DECISION_FIELDS = ("a_cmd", "intention_star", "solve_ms", "iterations", "fallback", "decided")


def neutral_status(status: str, a_veh: float) -> str:
    """The blinded status of a tick: the loop's minimal-risk manoeuvre (the same for every
    algorithm), else what the vehicle's acceleration ``a_veh`` [m/s²] did."""
    if status.startswith("watchdog:"):
        return "minimal_risk"
    if a_veh > ACCEL:
        return "accelerate"
    if a_veh < -ACCEL:
        return "brake"
    return "steady"
