import math

from experiment.core.algorithms import make
from experiment.core.loop import Inputs, JoystickSample, TrackerSample, Trial, initial_world, step
from experiment.core.people import make_person, run_trial


def test_a_trial_replays_bit_for_bit():
    for name in ("iampdm", "rbdm", "nia"):
        a = run_trial(Trial(make(name)), make_person("delayed_crossing", 3))
        b = run_trial(Trial(make(name)), make_person("delayed_crossing", 3))
        strip = [r._replace(solve_ms=0.0) for r in a], [r._replace(solve_ms=0.0) for r in b]  # wall time differs
        assert strip[0] == strip[1]


def test_the_mpc_decides_at_its_own_rate_and_rules_every_tick():
    recs = run_trial(Trial(make("iampdm")), make_person("crossing", 0))
    decided = [r.tick for r in recs if r.decided]
    assert decided[:3] == [0, 9, 18]  # Δt = 0.1 s at 90 Hz
    assert all(r.decided for r in run_trial(Trial(make("rbdm")), make_person("crossing", 0)))


def test_no_tracker_yet_and_out_of_range_joystick_are_handled():
    trial = Trial(make("rbdm"))
    w = initial_world(trial)
    w, cmd, rec = step(w, Inputs(None, None), trial)
    assert math.isfinite(cmd) and rec.y_ped == trial.geometry.ped_start
    w, cmd, rec = step(w, Inputs(TrackerSample(0.0, 0.0, 3.0), JoystickSample(0.0, 7.0)), trial)
    assert rec.intention == 1.0 and rec.y_ped == 3.0


def test_trial_ends_two_seconds_after_t_end():
    recs = run_trial(Trial(make("rbdm")), make_person("remaining", 1))
    t_end = next(r.t for r in recs if r.x_veh < -6.0)
    assert abs(recs[-1].t - (t_end + 2.0)) < 2 / 90
