"""A simulated participant that follows the session plays any scenario by the script the
session's state gives (the lab's own scenario names, not only the paper's)."""

import dataclasses
import math

from experiment.core.scene import Geometry
from experiment.core.script import Script
from experiment.lab.sim_node import SimParticipant
from experiment.wire.messages import VehicleMessage

SCRIPT = Script(intent="stay", approach=(79.0, 79.0))  # presses at the kerb and never crosses


def _vehicle(tick: int, x: float) -> VehicleMessage:
    return VehicleMessage(tick, 0.0, tick, "running", "red", tick / 90, x, 8.0, 0.0, 4.0, 0.0, 0.0, 0.0, math.nan)


def _walk(me: SimParticipant, seconds: float) -> list[float]:
    pressed = []
    for k in range(int(seconds * 90)):
        me.saw(_vehicle(k, 80.0 - 8.0 * k / 90))
        pressed.append(me.step(1)[1])
    return pressed


def test_a_scenario_of_the_labs_own_is_played_by_the_script_the_session_gives():
    me = SimParticipant(None, 3, Geometry(), 1 / 90)
    scene = {"geometry": dataclasses.asdict(Geometry(lane_width=4.0)), "calibration": None}
    me.heard({"scene": scene, "script": dataclasses.asdict(SCRIPT), "trial": {"block": 1}}, 0.0)
    me.instructed("wait_at_the_kerb")
    pressed = _walk(me, 6.0)
    assert me.person is not None and me.person.script == SCRIPT and me.g.lane_width == 4.0
    assert max(pressed) > 0.5 and me.state is not None and me.state.phase == "at_kerb"  # pressing, never crossing


def test_a_scenario_the_node_has_no_script_for_leaves_the_person_at_the_start():
    me = SimParticipant(None, 3, Geometry(), 1 / 90)
    me.heard({"scene": {}, "script": None}, 0.0)
    me.instructed("wait_at_the_kerb")
    assert max(_walk(me, 2.0)) == 0.0 and me.person is None
    me.instructed("crossing")  # a paper's scenario: its own script
    _walk(me, 0.1)
    assert me.person is not None and me.person.script.intent == "before"


def test_a_simulated_companion_plays_the_sessions_companion_and_a_follower_goes_when_the_first_pedestrian_does():
    follow = {"kerb": "opposite", "offset": 1.5, "script": dataclasses.asdict(Script(intent="follow"))}
    me = SimParticipant(None, 5, Geometry(), 1 / 90, companion=1)
    me.heard({"scene": {}, "script": dataclasses.asdict(Script(intent="before")), "companions": [follow]}, 0.0)
    assert (me.kerb, me.offset, me.script.intent) == ("opposite", 1.5, "follow")
    me.instructed("crossing")
    first_y = 4.25

    def walk(seconds: float, start: int) -> None:
        for k in range(start, start + int(seconds * 90)):
            m = _vehicle(k, 50.0 - 2.0 * k / 90)._replace(v_veh=2.0, y_ped=first_y)  # a slow car, far off
            me.saw(m)
            me.step(1)

    walk(8.0, 0)  # the first pedestrian waits at their kerb: so does the follower
    assert me.state.phase == "at_kerb"
    first_y = 1.0  # ... and steps onto the road: the follower goes after their reaction
    walk(2.0, 720)
    assert me.state.phase == "crossing"
    assert me.step(1)[0][1] < 0  # walking from the opposite kerb, in room coordinates
    me.heard({"scene": {}, "script": None, "companions": []}, 0.0)  # a trial without companion 1
    assert me.script is None
