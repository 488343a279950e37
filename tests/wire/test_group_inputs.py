"""The slots of a trial of several pedestrians (wire/inputs.py GroupInputs): primed with each
device's last payload, fed only from the named devices, and watched over all of them — one
silent pedestrian's input is the trial's stale input, which drives the minimal-risk manoeuvre."""

from experiment.core.algorithms import make
from experiment.core.loop import Trial, initial_world, step
from experiment.wire.inputs import GroupInputs, Watchdog
from experiment.wire.messages import JoystickMessage, TrackerMessage, encode_joystick, encode_tracker

PEDESTRIANS = [{"tracker": "p1", "joystick": "p1", "kerb": "near"}, {"tracker": "p2", "joystick": "p2", "kerb": "near"}]


def tracker(seq: int, y: float) -> bytes:
    return encode_tracker(TrackerMessage(seq, seq / 90, 0.0, y, 1.0, 1.0, 0.0, 0.0, 0.0))


def joystick(seq: int, value: float) -> bytes:
    return encode_joystick(JoystickMessage(seq, seq / 90, value))


def test_slots_are_primed_fed_by_name_and_one_silent_pedestrian_makes_the_trial_stale():
    latest = {("tracker", "p1"): (tracker(1, 4.2), 0.0), ("joystick", "p1"): (joystick(1, 0.0), 0.0)}
    latest |= {("tracker", "p2"): (tracker(1, 4.0), 0.0), ("joystick", "p2"): (joystick(1, 0.8), 0.0)}
    latest |= {("tracker", "sim"): (tracker(1, -3.0), 0.0)}  # another device: never a pedestrian's
    group, dog = GroupInputs(PEDESTRIANS, latest), Watchdog()
    inputs = group.inputs(group.stale(dog, 0.05))
    assert inputs.stale == "" and inputs.tracker.y == 4.2 and inputs.others[0][0].y == 4.0
    assert inputs.others[0][1].value == 0.8
    group.offer("tracker", "sim", tracker(2, -2.0), 0.06)  # ignored
    group.offer("tracker", "p1", tracker(2, 4.1), 0.06)
    group.offer("joystick", "p1", joystick(2, 0.0), 0.06)
    group.offer("joystick", "p2", joystick(2, 0.9), 0.06)
    assert group.inputs("").tracker.y == 4.1
    # pedestrian 2's tracker falls silent: the trial's tracker input is stale, and says whose
    assert group.stale(dog, 0.15) == "tracker" and group.silent(dog, 0.15) == [2]
    assert group.whose(dog, 0.15) == " of pedestrian 2 (tracker)"
    trial = Trial(make("rbdm", None, pedestrians=2), companions=("near",))
    world = initial_world(trial)
    for _ in range(3):
        world, _, rec = step(world, group.inputs(group.stale(dog, 0.15)), trial)
    assert world.minimal_risk and rec.status == "watchdog:tracker" and "watchdog:tracker" in world.flags
    counts = group.counts()
    assert counts[0]["tracker"]["device"] == "p1" and counts[1]["joystick"]["accepted"] == 2
