"""Setting a rig up: the room→scene transform and the wall's corners, measured with a
(simulated) tracker over Zenoh, recovered within 1 cm and written into the lab's files."""

import math
import random
import threading
import time

import numpy as np
import pytest

from experiment.core.params import ConfigError
from experiment.core.rig_fit import fit_calibration, fit_wall, floor_marks
from experiment.core.scene import Calibration, Geometry
from experiment.lab.calibrate import marks_of
from experiment.study.protocol import load_protocol
from experiment.view.projection import load_screen
from experiment.wire import bus
from experiment.wire.messages import TrackerMessage, encode_tracker
from tests.conftest import ROOT, Running

FAST = ("--seconds", "0.5")  # samples averaged per point: 45 of 90 Hz, not 1.5 s of them
TRUE = Calibration(yaw=0.31, offset_x=1.27, offset_y=-0.64)  # the rig's unknown room→scene transform
WALL = {  # the rig's unknown wall, room frame [m]: 7.9 m × 4.4 m, not quite along an axis
    "lower left": (2.05, 4.70, 0.02),
    "lower right": (2.25, -3.20, 0.01),
    "upper right": (2.25, -3.20, 4.42),
    "upper left": (2.05, 4.70, 4.43),
}


def test_the_fits_recover_a_known_transform_and_wall_from_noisy_points():
    rng = np.random.default_rng(3)
    scene = list(floor_marks(Geometry()).values())
    room = [np.add(TRUE.to_room(*p), rng.normal(0, 0.003, 2)) for p in scene]
    fit = fit_calibration(room, scene)
    got = fit.value
    for p in [*scene, (0.0, 0.0), (-2.0, 5.0), (2.0, 5.0)]:  # within 1 cm over the room: marks, conflict point
        assert math.dist(got.to_scene(*TRUE.to_room(*p)), p) < 0.01
    assert fit.rms < 0.01 and len(fit.residuals) == 5
    noisy = [np.add(c, rng.normal(0, 0.003, 3)) for c in WALL.values()]
    ll, lr, ul = fit_wall(*noisy).value
    for got_c, want in zip((ll, lr, ul), (WALL["lower left"], WALL["lower right"], WALL["upper left"])):
        assert math.dist(got_c, want) < 0.01
    with pytest.raises(ValueError, match="one line"):
        fit_calibration([(0, 0), (1, 0), (2, 0)], [(0, 0), (1, 0), (2, 0)])


def test_the_marks_come_from_the_protocols_geometry_and_a_protocol_not_a_mapping_is_named(tmp_path):
    protocol = tmp_path / "study.yaml"
    protocol.write_text("geometry: {}\n")
    assert marks_of(None, str(protocol)) == floor_marks(Geometry())
    protocol.write_text("- geometry\n")  # a list: it used to end in an AttributeError's traceback
    with pytest.raises(ConfigError, match=f"{protocol}: expected a mapping at the top level"):
        marks_of(None, str(protocol))


class Tracker:
    """A tracker on a pole at 90 Hz, moved to where the experimenter is asked to put it."""

    def __init__(self, s, rig: str):
        self.pub = s.declare_publisher(bus.Keys(rig).tracker("vive"))
        self.at = (0.0, 0.0, 1.0)
        self.stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        seq, rng = 0, random.Random(5)
        while not self.stop.is_set():
            seq += 1
            x, y, z = (v + rng.gauss(0, 0.002) for v in self.at)
            self.pub.put(encode_tracker(TrackerMessage(seq, time.monotonic(), x, y, z, 1.0, 0.0, 0.0, 0.0)))
            time.sleep(1 / 90)


def follow_prompts(run: Running, tracker: Tracker, where: dict, timeout: float = 60.0) -> None:
    """The experimenter: for each prompt, the tracker onto the point it names, then Enter."""
    for i, (name, at) in enumerate(where.items(), start=1):
        run.wait_for(f"[{i}/{len(where)}] put the tracker on the {name}", timeout=timeout)
        tracker.at = at
        time.sleep(0.3)
        run.type("")


@pytest.fixture
def rig():
    name, endpoint = f"cal{random.randrange(1 << 30)}", f"tcp/127.0.0.1:{bus.free_port()}"
    with bus.session(bus.Endpoints.hub([endpoint]), say=lambda m: None) as hub:
        tracker = Tracker(hub, name)
        yield name, endpoint, tracker
        tracker.stop.set()


def test_calibrate_tracker_writes_the_transform_into_the_protocol_within_1_cm(rig, tmp_path):
    name, endpoint, tracker = rig
    protocol = tmp_path / "study.yaml"
    text = (ROOT / "protocols" / "pilot.yaml").read_text() + "calibration: {yaw: 0.0, offset_x: 0.0, offset_y: 0.0}\n"
    protocol.write_text(text)
    marks = floor_marks(Geometry())
    run = Running("calibrate", "tracker", "--rig", name, "--connect", endpoint, "--write", str(protocol), *FAST)
    try:
        follow_prompts(run, tracker, {n: (*TRUE.to_room(*p), 0.05) for n, p in marks.items()})
        assert run.p.wait(30) == 0, run.text()
    finally:
        if run.p.poll() is None:
            run.p.kill()
    assert "rms" in run.text() and f"written to {protocol}" in run.text()
    got = load_protocol(protocol).calibration  # the file loads as a protocol, its other keys as they were
    assert load_protocol(protocol).study == "pilot" and "# A short study" in protocol.read_text()
    for p in [*marks.values(), (0.0, 0.0), (-2.0, 5.0), (2.0, 5.0)]:
        assert math.dist(got.to_scene(*TRUE.to_room(*p)), p) < 0.01, got


def test_calibrate_screen_writes_the_wall_within_1_cm_and_a_moving_tracker_is_asked_again(rig, tmp_path):
    name, endpoint, tracker = rig
    screen = tmp_path / "screen.yaml"
    run = Running(
        "calibrate", "screen", "--screen", str(screen), "--no-page", "--rig", name, "--connect", endpoint, *FAST
    )  # fmt: skip
    try:
        run.wait_for("[1/4] put the tracker on the lower left corner", timeout=60)
        wobble = threading.Event()
        threading.Thread(target=_wobble, args=(tracker, wobble), daemon=True).start()
        run.type("")
        run.wait_for("the tracker moved")
        wobble.set()
        time.sleep(0.2)
        follow_prompts(run, tracker, {f"{k} corner": v for k, v in WALL.items()})
        assert run.p.wait(30) == 0, run.text()
    finally:
        if run.p.poll() is None:
            run.p.kill()
    s = load_screen(screen)
    for got_c, want in zip((s.lower_left, s.lower_right, s.upper_left), ("lower left", "lower right", "upper left")):
        assert math.dist(got_c, WALL[want]) < 0.01
    assert s.pixels == (1920, 1080) and "the wall: 7.90" in run.text() and "m × 4.41" in run.text()


def _wobble(tracker: Tracker, stop: threading.Event) -> None:
    while not stop.is_set():
        tracker.at = (2.0 + 0.1 * math.sin(time.monotonic() * 9), 4.7, 0.0)
        time.sleep(0.01)
