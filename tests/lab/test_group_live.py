"""A trial of two pedestrians over real Zenoh on loopback (issue 25): the loop node and two
simulated participants in processes of their own, one from each kerb; stored by a recorder,
and replayed bit-exactly from the store, companions included."""

import time

from experiment.core.scene import Geometry
from experiment.replay.replay import Recording, replay
from experiment.study.recorder import Recorder
from experiment.study.store import Store
from experiment.wire import bus
from experiment.wire.messages import decode_pedestrians
from tests.lab.test_nodes import rig, start, wait_event  # noqa: F401  (rig: the fixture)

G = Geometry()
PEDESTRIANS = [{"tracker": "p1", "joystick": "p1"}, {"tracker": "p2", "joystick": "p2", "kerb": "opposite"}]


def test_two_pedestrians_from_both_kerbs_are_followed_stored_and_replayed_bit_exactly(rig, tmp_path):  # noqa: F811
    rig.participant("remaining", 1, "--device", "p1")  # the first waits for the car
    rig.participant("crossing", 2, "--device", "p2", "--kerb", "opposite", "--offset", "1.0")  # the other crosses
    request = {"trial_id": "G1", "algorithm": "rbdm", "scenario": "crossing", "color": "red"}
    request |= {"geometry": {"veh_start": 45.0}, "pedestrians": PEDESTRIANS}
    with rig.session() as s, Store(tmp_path / "store.sqlite", create=True) as store:
        walkers = s.declare_subscriber(bus.Keys(rig.name).pedestrians, bus.fifo(100_000))
        rec = Recorder(s, rig.name, store)
        reply = start(s, rig, **request)
        rec.expect("G1", reply["key"])
        seen: list = []
        ended = wait_event(rec, "trial_ended", 60.0, seen)
        time.sleep(0.3)
        rec.poll()
        assert ended["end"] == "complete" and "conflict" not in ended["flags"], ended
        ticks, companions = store.ticks("G1"), store.companion_ticks("G1")
        assert len(ticks) == ended["ticks"] and len(companions) == len(ticks)
        assert {c.pedestrian for c in companions} == {2}
        ys = [c.y_ped for c in companions]
        assert ys[0] > G.kerb and min(ys) < -G.kerb  # the companion crossed, seen from their own kerb
        assert max(r.y_ped for r in ticks) > G.kerb and min(r.y_ped for r in ticks) > -G.kerb  # the first waited
        messages = []
        while (sample := walkers.try_recv()) is not None:
            messages.append(decode_pedestrians(sample.payload.to_bytes()))
        assert len(messages) >= 0.9 * len(ticks)
        assert {tuple(w.kerb for w in m.pedestrians) for m in messages} == {("near", "opposite")}
        assert messages[0].pedestrians[1].y < 0  # drawn on the far kerb before crossing
        recording = Recording("P", "G1", {"v": 1, "command": "start", **request}, ticks, ended["end"], None)
        result = replay(recording._replace(companions=tuple(companions)))
        assert result.identical, result.first
        tampered = [*companions]
        tampered[100] = tampered[100]._replace(tracker_x=tampered[100].tracker_x + 0.5)
        result = replay(recording._replace(companions=tuple(tampered)))
        assert not result.identical and "companions" in result.differing_fields
