"""Several pedestrians in one interaction (issue 25) on the views: the monitor draws and lists
every one of them, a participant's page draws everyone but its own pedestrian (as from their
kerb) and follows their tracker; a trial of one pedestrian draws nothing more than before."""

import math
import time

import numpy as np
import pytest

from experiment.core.scene import Calibration, Geometry, scene_json
from experiment.view.group import CALM, KEEN, shade
from experiment.view.monitor import run_monitor_view
from experiment.view.participant import run_participant_view
from experiment.wire import bus
from experiment.wire.messages import (
    PedestriansMessage,
    TrackerMessage,
    VehicleMessage,
    Walker,
    encode_json,
    encode_pedestrians,
    encode_tracker,
    encode_vehicle,
)

from .conftest import address, running, shot

G = Geometry()
GROUP = (Walker(0.3, 4.0, 0.1, "near"), Walker(-1.5, 3.2, 0.6, "near"), Walker(1.2, -3.0, 1.0, "opposite"))
DEVICES = [
    {"tracker": "vive-a", "joystick": "pad-a", "kerb": "near"},
    {"tracker": "vive-b", "joystick": "pad-b", "kerb": "near"},
    {"tracker": "vive-c", "joystick": "pad-c", "kerb": "opposite"},
]


def scene(group=None, running_: bool = True) -> bytes:
    msg = {"running": running_, "color": "blue", "scenario": "crossing", "scene": scene_json(G, Calibration(), True)}
    return encode_json({**msg, "pedestrians": group} if group else msg)


class Loop:
    """What the loop node sends a view: vehicle messages, and for a group the pedestrians'."""

    def __init__(self, s, rig: str):
        k = bus.Keys(rig)
        self.s, self.keys, self.seq = s, k, 0
        self.vehicle, self.pedestrians = s.declare_publisher(k.vehicle), s.declare_publisher(k.pedestrians)

    def until(self, done, walkers=(), state: str = "running", what: str = "the views", extra=()) -> None:
        """Send a tick at 90 Hz until ``done()``."""
        end = time.monotonic() + 20
        while not done():
            assert time.monotonic() < end, f"timed out waiting for {what}"
            self.seq += 1
            first = walkers[0] if walkers else Walker(0.0, 4.25, 0.2, "near")
            vm = VehicleMessage(self.seq, time.monotonic(), self.seq, state, "blue", self.seq / 90, 30.0, 8.0, 0.0,
                                first.y, 0.0, first.x, first.intention, math.nan)  # fmt: skip
            self.vehicle.put(encode_vehicle(vm))
            if walkers:
                self.pedestrians.put(encode_pedestrians(PedestriansMessage(self.seq, time.monotonic(), self.seq,
                                                                           tuple(walkers))))  # fmt: skip
            for key, payload in extra:
                self.s.put(key, payload)
            time.sleep(1 / 90)


def test_the_monitor_draws_and_lists_every_pedestrian_of_a_group_and_only_then(hub):
    s, ep, rig = hub
    loop = Loop(s, rig)
    kw = {"rig": rig, "endpoints": bus.Endpoints.node([ep]), "host": "127.0.0.1", "port": bus.free_port()}
    with running(run_monitor_view, **kw) as m:
        s.put(loop.keys.trial_scene, scene())  # a trial of one pedestrian: as ever
        loop.until(lambda: "y_ped 4.25 m" in m.trial_md.content, what="a trial of one")
        assert m.group.markers == [] and m.group.labels == [] and m.feed.pedestrians is None
        assert tuple(m.pedestrian.color) == CALM and "pedestrian 2" not in m.trial_md.content
        s.put(loop.keys.trial_scene, scene(DEVICES))
        loop.until(lambda: "pedestrian 3" in m.trial_md.content, GROUP, what="a group")
        markers = [m.pedestrian, *m.group.markers]
        for w, marker, label, n in zip(GROUP, markers, m.group.labels, (1, 2, 3), strict=True):
            assert tuple(marker.position[:2]) == pytest.approx((w.x, w.y)) and marker.visible
            assert tuple(label.position[:2]) == pytest.approx((w.x, w.y)) and label.visible
            assert label.text == f"{n} · {w.intention:.2f}" and tuple(marker.color) == shade(w.intention)
        assert shade(1.0) == KEEN and shade(0.0) == CALM
        text = m.trial_md.content
        assert "near kerb · y -1.50" not in text and "pedestrian 2</td><td>near kerb · y +3.20 m" in text
        assert "pedestrian 3</td><td>opposite kerb · y -3.00 m (near zone) · intention 1.00" in text
        loop.until(lambda: m.feed.pedestrians is None and not m.group.labels[0].visible, state="idle", what="the end")
        assert not any(x.visible for x in [*m.group.markers, *m.group.labels])
        assert tuple(m.pedestrian.color) == CALM and m.pedestrian.visible


def tracker(seq: int, y: float) -> bytes:
    return encode_tracker(TrackerMessage(seq, time.monotonic(), 0.0, y, 1.0, 1.0, 0.0, 0.0, 0.0))


def test_a_participants_page_draws_the_others_never_its_own_pedestrian_and_follows_their_tracker(hub):
    s, ep, rig = hub
    loop = Loop(s, rig)
    kw = {"rig": rig, "endpoints": bus.Endpoints.node([ep]), "host": "127.0.0.1"}
    with (
        running(run_participant_view, **kw, port=bus.free_port()) as first,
        running(run_participant_view, **kw, port=bus.free_port(), pedestrian=3) as third,
    ):
        s.put(loop.keys.trial_scene, scene())  # a trial of one pedestrian: nothing more drawn
        loop.until(lambda: first.car.frame.visible and third.car.frame.visible, what="a trial of one")
        assert first.group.people == {} and third.group.people == {} and not third.mirrored
        s.put(loop.keys.trial_scene, scene(DEVICES))
        trackers = [(loop.keys.tracker(d["tracker"]), tracker(loop.seq, 1.0 + i)) for i, d in enumerate(DEVICES)]
        loop.pedestrians.put(b"not a pedestrians message")
        drawn = lambda: len(first.group.people) == 2 and len(third.group.people) == 2  # noqa: E731
        loop.until(
            lambda: drawn() and first.feed.tracker.latest and third.feed.tracker.latest,
            GROUP,
            what="a group",
            extra=trackers,
        )
        assert sorted(first.group.people) == [2, 3] and sorted(third.group.people) == [1, 2]
        for page, mirror in ((first, 1.0), (third, -1.0)):  # pedestrian 3 stands on the opposite kerb
            for n, person in page.group.people.items():
                w = GROUP[n - 1]
                assert tuple(person.frame.position[:2]) == pytest.approx((w.x, mirror * w.y)) and person.frame.visible
                assert person.frame.position[2] == pytest.approx(G.kerb_height)  # on the pavement
        assert third.mirrored and third.feed.tracker.device == "vive-c" and third.feed.tracker.latest.y == 3.0
        assert first.feed.tracker.device == "vive-a" and first.feed.tracker.latest.y == 1.0
        assert any(k.startswith("pedestrians:") for k in first.feed.rejected)
        s.put(loop.keys.trial_scene, scene(running_=False))
        gone = lambda: not any(p.frame.visible for v in (first, third) for p in v.group.people.values())  # noqa: E731
        loop.until(gone, state="idle", what="the others to go")
        assert first.feed.pedestrians is None


def test_the_monitor_in_a_browser_tells_three_pedestrians_apart(hub, browser):
    s, ep, rig = hub
    loop, port = Loop(s, rig), bus.free_port()
    kw = {"rig": rig, "endpoints": bus.Endpoints.node([ep]), "host": "127.0.0.1", "port": port}
    with running(run_monitor_view, **kw) as m:
        page = browser.new_page()
        page.set_viewport_size({"width": 1280, "height": 720})
        page.goto(address(port))
        page.get_by_text("no trial running").wait_for(timeout=30000)
        s.put(loop.keys.trial_scene, scene(DEVICES))
        loop.until(lambda: "pedestrian 3" in m.trial_md.content, GROUP, what="a group")
        loop.until(lambda: loop.seq % 90 == 0, GROUP)  # a second more, the page drawn
        img = shot(page, "monitor-group")
    r, g, b = (img[:, : int(1280 * 0.66), i] for i in range(3))  # left of the panel
    lit = r > 150
    keen = lit & (g > 0.35 * r) & (g < 0.7 * r) & (b < 0.25 * r)  # pedestrian 3, intention 1: orange
    halfway = lit & (g > 0.7 * r) & (g < 0.88 * r) & (b > 0.35 * r) & (b < 0.65 * r)  # pedestrian 2, 0.6: pale orange
    assert keen.sum() > 30 and halfway.sum() > 30, (keen.sum(), halfway.sum())
    assert np.median(np.nonzero(halfway)[0]) + 40 < np.median(np.nonzero(keen)[0])  # on kerbs apart
