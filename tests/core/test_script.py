"""A simulated person follows the scenario's script: intent, change of mind, button, ranges."""

import pytest

from experiment.core.algorithms import make
from experiment.core.loop import Trial
from experiment.core.people import draw_participant, make_person, run_trial
from experiment.core.scene import Geometry
from experiment.core.script import SCRIPTS, Script

G = Geometry()
PRESSED = 0.5


def _trial(script: Script, algorithm: str = "nia", seed: int = 3):
    return run_trial(Trial(make(algorithm), G), make_person("any_name", seed, G, script=script))


def test_a_change_of_mind_at_a_distance_releases_the_button_there_and_lets_the_car_pass():
    script = Script(intent="before", change_to="after", change_when="distance", change_at=(40.0, 40.0), approach=75.0)
    recs = _trial(script)  # NIA never yields: the person must wait for the car
    pressed = [r for r in recs if r.joystick > PRESSED]
    assert pressed and min(r.x_veh for r in pressed) == pytest.approx(40.0, abs=0.2)  # held until 40 m, not after
    assert max(r.x_veh for r in pressed) < 75.0  # pressed once at the kerb, not before
    on_road = [r for r in recs if r.y_ped < G.kerb]
    assert on_road and all(r.x_veh < G.vehicle_clear for r in on_road)  # crossed after the car, as changed to


def test_a_change_of_mind_at_a_ttc_comes_when_the_car_is_that_close_in_time():
    script = Script(intent="after", change_to="before", change_when="ttc", change_at=(6.0, 6.0), approach=75.0)
    recs = _trial(script, "rbdm")
    first = next(r for r in recs if r.joystick > PRESSED)  # the change: they press to cross first
    assert first.x_veh / first.v_veh == pytest.approx(6.0, abs=0.15)
    assert any(r.y_ped < -G.kerb and r.x_veh > 0 for r in recs)  # the RBDM car yielded and they crossed first


def test_a_person_who_never_presses_shows_no_intention_and_the_rbdm_car_keeps_going():
    pressing = _trial(Script(intent="before"), "rbdm")
    silent = _trial(Script(intent="before", press="never"), "rbdm")
    assert all(r.joystick == 0.0 for r in silent) and any(r.joystick > PRESSED for r in pressing)
    assert min(r.v_veh for r in pressing) < 0.5 < 5.0 < min(r.v_veh for r in silent)  # yields only to a press


def test_the_scripts_ranges_are_drawn_and_win_over_the_participants_own_traits():
    who = draw_participant(1)
    p = make_person("x", 5, G, participant=who, script=Script(walk_speed=2.2, gap=[7.0, 8.0]))
    assert p.traits.walk_speed == 2.2 and 7.0 <= p.traits.gap <= 8.0
    assert (
        make_person("crossing", 5, G, participant=who).traits
        == make_person("x", 5, G, participant=who, script=SCRIPTS["crossing"]).traits
    )


def test_a_change_at_a_distance_or_ttc_needs_its_value():
    with pytest.raises(ValueError, match="change_at: needed when change_when is distance"):
        Script(change_to="after", change_when="distance")
    assert Script(change_to="after").change_at is None  # time: the person's own delay at the kerb


def test_an_unknown_scenario_without_a_script_is_refused():
    with pytest.raises(ValueError, match="unknown behaviour 'jaywalk'; allowed: crossing, remaining"):
        make_person("jaywalk", 0)
