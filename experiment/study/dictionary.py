"""The data dictionary of the exports: every column of every table with its type, unit and
meaning — written into the Parquet schema's field metadata, and the same as docs/DATA.md
(tests/study/test_dictionary.py compares the three with what an export holds).

A unit of ``–`` means none (a count, a code, a text, a fraction)."""

from __future__ import annotations

from typing import NamedTuple


class Column(NamedTuple):
    name: str
    type: str  # text, integer, number, boolean
    unit: str
    meaning: str
    unblinded_only: bool = False


def _c(name: str, type_: str, unit: str, meaning: str, unblinded_only: bool = False) -> Column:
    return Column(name, type_, unit, meaning, unblinded_only)


UTC = "ISO 8601 UTC"
PARTICIPANT = _c("participant", "text", "–", "participant id (P01, ...)")
TRIAL = (
    "trial id <participant>-t<trial number = plan index + 1, 3 digits>a<attempt>, e.g. P01-t004a2"
    " (stores made before 2026-12-18: plan index)"
)

TABLES: dict[str, tuple[Column, ...]] = {
    "trials": (
        PARTICIPANT,
        _c("plan_index", "integer", "–", "the trial's place in the participant's plan, from 0"),
        _c("trial_number", "integer", "–", "the trial's number for people: plan index + 1 (terminal, plan, replay)"),
        _c("attempt", "integer", "–", "attempt of this plan entry, from 1 (a repeated trial gets the next)"),
        _c("trial_id", "text", "–", TRIAL),
        _c("block", "integer", "–", "block of the protocol, from 1"),
        _c("scenario", "text", "–", "the protocol's scenario, or with factors its condition (crossing-fast-near)"),
        _c("color", "text", "–", "the vehicle's color: red, green or blue"),
        _c("algorithm", "text", "–", "the algorithm behind the color: iampdm, rbdm or nia", True),
        _c("status", "text", "–", "planned, running, complete, aborted or invalid (the trial's, not a tick's)"),
        _c("T_end", "number", "s", "first trial time an agent left the collision zone (SPEC §7); empty if none"),
        _c("TTC_avg", "number", "s", "mean of TTC(t) = (abs x_veh + abs y_ped) / max(v_veh, 0.05) up to T_end"),
        _c(
            "DST_avg",
            "number",
            "m/s²",
            "mean of DST(t) = ½(v_ped² + v_veh²) / (abs x_veh + abs y_ped + v_veh·1 s) up to T_end",
        ),
        _c("end_reason", "text", "–", "how it ended: complete, vehicle_far, timeout, interrupted, aborted:<reason>"),
        _c("flags", "text", "–", "';'-separated: watchdog:<stale code>, conflict, traffic_conflict, timeout"),
        _c("ticks", "integer", "–", "tick rows stored for this attempt"),
        _c("started_at", "number", "s", "Unix time (UTC epoch) the trial started"),
        _c("started_at_utc", "text", UTC, "started_at as text"),
        _c("ended_at", "number", "s", "Unix time the trial ended (stored)"),
        _c("ended_at_utc", "text", UTC, "ended_at as text"),
    ),
    "ticks": (
        PARTICIPANT,
        _c("trial", "text", "–", TRIAL),
        _c("tick", "integer", "–", "tick number from 0"),
        _c("t", "number", "s", "trial time, tick / rate (tick 0 is t = 0)"),
        _c("x_veh", "number", "m", "vehicle front's distance still to drive to the conflict point (< 0: past)"),
        _c("v_veh", "number", "m/s", "vehicle speed"),
        _c("a_veh", "number", "m/s²", "vehicle's actual acceleration (braking < 0)"),
        _c("a_cmd", "number", "m/s²", "acceleration the decision commanded", True),
        _c("y_ped", "number", "m", "pedestrian's distance still to walk to the lane centre (< 0: past it)"),
        _c(
            "v_ped",
            "number",
            "m/s",
            "pedestrian's speed in the crossing direction (estimated): positive while walking from the near kerb "
            "towards and across the lane (also past its centre, where y_ped < 0), negative when stepping back",
        ),
        _c("x_ped", "number", "m", "pedestrian's position along the road, on x_veh's axis (0: crosswalk centre line)"),
        _c("zone", "integer", "–", "pedestrian's zone: 0 safe, 1 near, 2 crossing zone, 3 passed"),
        _c("intention", "number", "–", "joystick crossing intention I in [0, 1] as consumed"),
        _c("intention_star", "number", "–", "I* the decision used (eq. 10; the raw I for NIA)", True),
        _c("status", "text", "–", "blinded: steady, accelerate, brake, minimal_risk; unblinded: the algorithm's"),
        _c("solve_ms", "number", "ms", "solver wall time (IAMPDM; 0 otherwise)", True),
        _c("iterations", "integer", "–", "solver iterations (IAMPDM; 0 otherwise)", True),
        _c("fallback", "boolean", "–", "a fallback acted on this tick", True),
        _c(
            "decided",
            "boolean",
            "–",
            "the algorithm's decision took effect on this tick (with the trial's `decision_delay` d > 0, "
            "made from the state d ticks earlier)",
            True,
        ),
        _c(
            "tracker_t",
            "number",
            "s",
            "source time t_src of the tracker sample in use, on the sender's clock (see Clocks)",
        ),
        _c("joystick_t", "number", "s", "source time t_src of the joystick sample in use, on the sender's clock"),
        _c("tracker_x", "number", "m", "raw tracker x in room coordinates, as consumed (before calibration)"),
        _c("tracker_y", "number", "m", "raw tracker y in room coordinates, as consumed"),
        _c("joystick", "number", "–", "raw joystick value in [0, 1], as consumed"),
        _c("stale", "text", "–", "watchdog verdict: empty, tracker, joystick or tracker+joystick"),
        _c("ehmi", "integer", "–", "light strip: 0 off, 1 cruising, 2 yielding, 3 about to go"),
    ),
    "answers": (
        PARTICIPANT,
        _c("questionnaire", "text", "–", "questionnaire id of the protocol (e.g. quick, final)"),
        _c("block", "integer", "–", "block after which it was asked, from 1; 0 for the final questionnaire"),
        _c("item", "text", "–", "item id of the questionnaire (e.g. q1, q2, safe)"),
        _c("color", "text", "–", "the color the item asks about; empty for an item not asked per color"),
        _c("algorithm", "text", "–", "the algorithm behind that color", True),
        _c("value_number", "number", "scale point", "a scale item's answer (e.g. 0–15); empty for text"),
        _c("value_text", "text", "–", "a choice or text item's answer (for Q1 a color); empty for a scale"),
        _c("value_algorithm", "text", "–", "for an answer that is a color, the algorithm behind it", True),
        _c("answered_at", "number", "s", "Unix time the answer was committed"),
        _c("answered_at_utc", "text", UTC, "answered_at as text"),
    ),
    "events": (
        PARTICIPANT,
        _c("trial", "text", "–", "trial id, or empty for an event of the session"),
        _c("t", "number", "s", "trial time of a loop-node event; empty for a session event"),
        _c("wall", "number", "s", "Unix time the event was stored"),
        _c("wall_utc", "text", UTC, "wall as text"),
        _c("event", "text", "–", "what happened: one of the event names listed under events"),
        _c("data", "text", "–", "the event's fields as a JSON object"),
    ),
    "traffic": (  # only when a trial had other road users (a scenario's traffic)
        PARTICIPANT,
        _c("trial", "text", "–", "trial id"),
        _c("road_user", "integer", "–", "the road user's number in the trial's traffic, from 0"),
        _c("lane", "integer", "–", "its lane: 0 the vehicle under test's, 1 the next one beyond it, ..."),
        _c("direction", "text", "–", "same (as the vehicle under test) or opposite"),
        _c("distance", "number", "m", "its front's distance to the crossing at the trial's start"),
        _c("speed", "number", "m/s", "the speed it keeps"),
        _c("yields", "boolean", "–", "it stops at the stop line, stands, drives on"),
        _c("TTC_min", "number", "s", "least (abs x + distance to its lane) / max(speed, 0.05) while they could meet"),
        _c("distance_min", "number", "m", "least distance of the pedestrian to its centre line, front to rear"),
        _c("conflict", "boolean", "–", "the pedestrian on its lane while it overlapped the crosswalk"),
    ),
    "companions": (  # only when a trial had several pedestrians (a scenario's companions)
        PARTICIPANT,
        _c("trial", "text", "–", "trial id"),
        _c("tick", "integer", "–", "the tick, as in ticks"),
        _c(
            "pedestrian",
            "integer",
            "–",
            "the companion's number in the trial: 2, 3 or 4 (1 is the participant of ticks)",
        ),
        _c("y_ped", "number", "m", "their distance to the conflict point, seen from their own kerb (as ticks' y_ped)"),
        _c("v_ped", "number", "m/s", "their speed towards and across the lane"),
        _c("x_ped", "number", "m", "their position along the road"),
        _c("zone", "integer", "–", "their zone: 0 safe, 1 near, 2 crossing, 3 passed"),
        _c("intention", "number", "–", "their trigger, in [0, 1]"),
        _c("tracker_t", "number", "s", "source time of their tracker sample in use"),
        _c("joystick_t", "number", "s", "source time of their joystick sample in use"),
        _c("tracker_x", "number", "m", "their raw room position x as consumed"),
        _c("tracker_y", "number", "m", "their raw room position y as consumed"),
        _c("joystick", "number", "–", "their raw joystick value as consumed"),
    ),
    "pedestrian_metrics": (  # only with several pedestrians: each one's metrics with the vehicle
        PARTICIPANT,
        _c("trial", "text", "–", "trial id"),
        _c("pedestrian", "integer", "–", "1 the participant, 2-4 the companions"),
        _c("T_end", "number", "s", "first time the vehicle or this pedestrian left the collision zone"),
        _c("TTC_avg", "number", "s", "mean TTC of the vehicle and this pedestrian up to their T_end"),
        _c("DST_avg", "number", "m/s²", "mean DST of the vehicle and this pedestrian up to their T_end"),
    ),
    "crossings": (  # only with other road users: a gap-acceptance trial's metrics
        PARTICIPANT,
        _c("trial", "text", "–", "trial id"),
        _c("crossing_start", "number", "s", "trial time the pedestrian stepped onto the road; empty if never"),
        _c(
            "accepted_gap",
            "number",
            "s",
            "from the last vehicle's rear leaving the crossing to the next front reaching it",
        ),
        _c("button_held", "number", "s", "how long the button was held (intention at least 0.5)"),
    ),
}


def columns(table: str, unblind: bool) -> list[str]:
    """The column names of an export's table, in order."""
    return [c.name for c in TABLES[table] if unblind or not c.unblinded_only]


def field_metadata(table: str) -> dict[str, dict[bytes, bytes]]:
    """Per column, the Parquet field metadata: unit and description."""
    return {
        c.name: {b"unit": c.unit.encode(), b"description": c.meaning.encode(), b"type": c.type.encode()}
        for c in TABLES[table]
    }
