"""The light strip follows what the vehicle does, the same way for every algorithm."""

import pytest

from experiment.core.algorithms import NAMES, make
from experiment.core.ehmi import Ehmi, ehmi_state
from experiment.core.loop import Trial
from experiment.core.people import make_person, run_trial


def test_states_follow_braking_standing_and_driving_off():
    s = ehmi_state(Ehmi.CRUISING, 8.3, 0.0, False)
    assert s == Ehmi.CRUISING
    s = ehmi_state(s, 8.0, -1.5, False)
    assert s == Ehmi.YIELDING
    s = ehmi_state(s, 4.0, -0.2, False)  # still slowing, gently: still yielding
    assert s == Ehmi.YIELDING
    s = ehmi_state(s, 0.0, 0.0, False)
    assert s == Ehmi.YIELDING
    s = ehmi_state(s, 0.0, 0.8, False)  # drives off out of a yield
    assert s == Ehmi.ABOUT_TO_GO
    s = ehmi_state(s, 2.0, 0.0, False)
    assert s == Ehmi.ABOUT_TO_GO
    s = ehmi_state(s, 3.5, 0.5, False)
    assert s == Ehmi.CRUISING
    assert ehmi_state(Ehmi.YIELDING, 0.0, 0.0, True) == Ehmi.CRUISING  # past the crossing


@pytest.mark.parametrize("algorithm", NAMES)
def test_the_loop_logs_the_light_only_when_the_protocol_has_one(algorithm):
    person = make_person("crossing", 3)
    off = run_trial(Trial(make(algorithm)), person)
    assert {r.ehmi for r in off} == {int(Ehmi.OFF)}
    on = run_trial(Trial(make(algorithm), ehmi=True), person)
    states = [r.ehmi for r in on]
    assert int(Ehmi.YIELDING) in states and Ehmi.OFF not in states  # every algorithm yields to a crosser
    assert [r.x_veh for r in on] == [r.x_veh for r in off]  # the light changes nothing the vehicle does
