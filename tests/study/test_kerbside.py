"""A start waits for its pedestrians to be back on their kerb (study/kerbside.py): a trial that
starts while one still stands across the road would end at once with T_end 0 — the race a
simulated session hit (3rd trial of the tiny pilot: T_end 0.0 s, 180 ticks)."""

from experiment.study.kerbside import Kerbside
from experiment.wire import bus
from experiment.wire.memory import MemoryBus, MemoryNetwork
from experiment.wire.messages import TrackerMessage, encode_tracker

REQ = {"geometry": {}, "calibration": {}}
GROUP = {
    **REQ,
    "pedestrians": [{"tracker": "p1", "joystick": "p1"}, {"tracker": "p2", "joystick": "p2", "kerb": "opposite"}],
}


def put(s, device: str, y: float, seq: int = 1) -> None:
    s.put(bus.Keys("lab").tracker(device), encode_tracker(TrackerMessage(seq, 0.0, 0.0, y, 1.0, 1.0, 0.0, 0.0, 0.0)))


def test_a_pedestrian_across_the_road_or_on_it_is_waited_for_and_one_on_their_kerb_is_not():
    s = MemoryBus(MemoryNetwork())
    side = Kerbside(s, "lab")
    put(s, "sim", -3.6)  # across: where the last trial left them
    assert side.away(REQ, "sim") == ["sim"]
    put(s, "sim", 0.5, 2)  # on the road
    assert side.away(REQ, "sim") == ["sim"]
    put(s, "sim", 4.25, 3)  # on the start mark
    assert side.away(REQ, "sim") == []
    assert side.away(REQ, None) == []  # no device followed yet: nothing to wait for
    assert side.away(REQ, "vive") == [] and side.away(REQ, "vive", unheard=True) == ["vive"]  # not heard yet
    said: list[str] = []
    side.wait(REQ, "sim", said.append, 1.0)
    assert said == []


def test_a_group_waits_for_each_pedestrian_on_their_own_kerb():
    s = MemoryBus(MemoryNetwork())
    side = Kerbside(s, "lab")
    put(s, "p1", 4.25)
    put(s, "p2", 4.25)  # the opposite kerb's pedestrian on the participant's side: across, for them
    assert side.away(GROUP, None) == ["p2"]
    put(s, "p2", -4.25, 2)
    assert side.away(GROUP, None) == []
    put(s, "p1", -3.0, 2)
    said: list[str] = []
    side.wait(GROUP, None, said.append, 2.5)  # gives up after the limit, having said whom it waits for
    assert said == ["   waiting for the pedestrian on p1 to be back on the kerb"]
