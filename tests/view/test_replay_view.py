"""Replay in the browser: a golden recording played into the participant's page and the
monitor (their own processes, over Zenoh on loopback) in a real Chromium, with seek, pause,
speed and the monitor's buttons; the playback's arithmetic on its own; and what a replay of
a trial of several pedestrians tells the views (on the in-memory bus), beside one of one."""

import queue
import re
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from experiment.core.companions import make_group
from experiment.core.group import companion_ticks
from experiment.core.loop import trial_from_request
from experiment.core.people import closed_loop_ticks
from experiment.replay.recordings import load_golden
from experiment.replay.replay import Recording
from experiment.view.replay_view import Playback, Player, command, play
from experiment.wire import bus
from experiment.wire.memory import MemoryNetwork
from experiment.wire.messages import Walker, decode_json, decode_pedestrians, decode_tracker, decode_vehicle

from .conftest import shot, wait_for
from .test_participant_page import red_pixels

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden" / "rbdm_delayed_crossing.json.gz"


def test_playback_seeks_pauses_and_keeps_its_speed_within_a_quarter_and_four_times():
    p = Playback(duration=10.0)
    p.advance(1.0)
    assert p.position == 1.0 and not p.paused
    assert command(p, "x4") and p.speed == 4.0
    command(p, "+")
    assert p.speed == 4.0  # the fastest
    command(p, "----")
    assert p.speed == 0.25
    p.advance(2.0)
    assert p.position == 1.5
    command(p, ">>")
    command(p, "<")
    assert p.position == 2.5
    command(p, "7.25")
    assert p.position == 7.25
    command(p, "")
    p.advance(1.0)
    assert p.paused and p.position == 7.25
    command(p, "99")
    assert p.position == 10.0
    command(p, "")
    p.advance(1.0)
    assert p.position == 0.25 and not p.paused  # played to the end, play again from the start
    command(p, "x1")
    p.advance(20.0)
    assert p.position == 10.0 and p.paused  # stops at the end
    command(p, "play")
    assert p.position == 0.0 and not p.paused  # play says what it wants, at the end too
    command(p, "pause")
    command(p, "pause")
    assert p.paused  # twice paused is paused, where Enter would toggle
    for bad, says in (("x8", "0.25× to 4×"), ("fast", "not a command"), ("x0", "0.25× to 4×")):
        with pytest.raises(ValueError, match=says):
            command(p, bad)
    assert not command(p, "q")


def _shown(page) -> tuple[float, float]:
    """The monitor's trial time and x_veh as its panel prints them."""
    page.bring_to_front()  # a tab behind another is throttled
    text = page.inner_text("body")
    m = re.search(r"t\s+([\d.]+) s · \w+", text)
    x = re.search(r"x_veh (-?[\d.]+) m", text)
    return (float(m.group(1)), float(x.group(1))) if m and x else (-1.0, 0.0)


@pytest.mark.realtime  # playback speed is measured against the wall clock
def test_a_recorded_trial_plays_into_both_views_with_seek_pause_and_speed(browser):
    rec, _ = load_golden(GOLDEN)
    rec = rec._replace(info={"scenario": "delayed_crossing", "color": "red", "block": 1, "idx": 2, "total": 6})
    commands: queue.Queue = queue.Queue()
    urls: dict = {}
    said: list[str] = []
    ports = {"participant_port": bus.free_port(), "monitor_port": bus.free_port()}
    kw = {**ports, "commands": commands, "say": said.append, "on_ready": urls.update}
    player = threading.Thread(target=play, args=(rec,), kwargs=kw, daemon=True)
    player.start()
    try:
        wait_for(lambda: urls, 30, "the replay's views")
        commands.put("1")  # to 1 s, and hold there
        commands.put("")
        monitor = browser.new_page()
        monitor.goto(urls["monitor"])
        participant = browser.new_page()
        participant.goto(urls["participant"])
        participant.wait_for_function("window.__hil && window.__hil.configure && window.__hil.frames", timeout=30000)
        wait_for(lambda: _shown(monitor)[0] == 1.0, 30, "the monitor at t = 1.0 s")
        k = round(1.0 * 90)
        assert _shown(monitor)[1] == round(rec.ticks[k].x_veh, 1)  # the recorded tick, to the panel's 0.1 m
        assert "replay" in monitor.inner_text("body") and "red" in monitor.inner_text("body")
        time.sleep(1.0)
        participant.bring_to_front()
        far = shot(participant, "replay-participant-far")
        assert _shown(monitor)[0] == 1.0  # paused: the time stands
        commands.put("4.5")  # seek while paused: the car 7.7 m from the crossing
        wait_for(lambda: _shown(monitor)[0] == 4.5, 20, "the monitor at t = 4.5 s")
        participant.bring_to_front()
        time.sleep(1.0)
        near = shot(participant, "replay-participant")
        shot(monitor, "replay-monitor")
        assert red_pixels(near) > 3 * max(red_pixels(far), 1)  # the car came closer, as recorded
        commands.put("x4")
        commands.put("2")
        commands.put("")  # play at 4×
        wait_for(lambda: 2.0 < _shown(monitor)[0] < 4.0, 20, "the replay to play from 2 s")
        t1, w1 = _shown(monitor)[0], time.monotonic()
        time.sleep(1.2)
        t2, w2 = _shown(monitor)[0], time.monotonic()
        assert 2.5 < (t2 - t1) / (w2 - w1) < 5.5, (t1, t2)  # four times real time, give or take the panel's 5 Hz
        commands.put("x0.25")
        commands.put("3")
        commands.put("play")  # at 4× the end may have come (and paused) before the seek
        wait_for(lambda: 3.0 <= _shown(monitor)[0] < 3.2, 20, "the seek to 3 s")
        t1, w1 = _shown(monitor)[0], time.monotonic()
        time.sleep(2.0)
        t2, w2 = _shown(monitor)[0], time.monotonic()
        assert 0.1 < (t2 - t1) / (w2 - w1) < 0.45, (t1, t2)  # a quarter of real time
        monitor.get_by_role("button", name="Pause").click()  # the monitor's own buttons pause and quit
        time.sleep(0.5)
        held = _shown(monitor)[0]
        time.sleep(1.0)
        assert _shown(monitor)[0] == held
        monitor.get_by_role("button", name="Quit").click()
        player.join(20)
        assert not player.is_alive()
        with pytest.raises(urllib.error.URLError):  # the views' processes ended with it
            urllib.request.urlopen(urls["monitor"], timeout=2)
    finally:
        commands.put("q")
        player.join(20)
    assert any("participant's view" in m for m in said) and any("monitor" in m for m in said)


def test_view_options_out_of_range_are_refused_naming_what_is_allowed(cli, tmp_path):
    for extra, says in ((["--speed", "8"], "a playback speed from 0.25 to 4"), (["--all"], "not with --all")):
        p = cli("replay", "P1", "--trial", "0", "--view", *extra, "--data", str(tmp_path), check=False)
        assert p.returncode == 2 and says in p.stderr and "Traceback" not in p.stderr


PEDESTRIANS = [
    {"tracker": "vive-a", "joystick": "pad-a", "kerb": "near"},
    {"tracker": "vive-b", "joystick": "pad-b", "kerb": "opposite"},
]


def two_pedestrians() -> Recording:
    """A short headless trial of two pedestrians from both kerbs, recorded as the store keeps it."""
    request = {"command": "start", "trial_id": "two", "algorithm": "rbdm", "parameters": {}, "color": "blue",
               "scenario": "opposite_kerbs", "geometry": {"veh_start": 30.0}, "calibration": {},
               "trial": {"timeout": 20.0}, "pedestrians": PEDESTRIANS}  # fmt: skip
    trial, _ = trial_from_request(request)
    person, companions, kerbs = make_group("opposite_kerbs", 3, 2, trial.geometry)
    assert kerbs == ("opposite",)
    ticks, rows = [], []
    for tick in closed_loop_ticks(trial, person, companions=companions):
        ticks.append(tick.record)
        if tick.inputs is not None:
            rows += companion_ticks(tick.record.tick, tick.world.others, tick.inputs.others, trial.geometry)
    info = {"scenario": "opposite_kerbs", "color": "blue"}
    return Recording("P1", "two", request, ticks, "completed", info, tuple(rows))


class Heard:
    """Everything a view's session hears of a replay's rig, decoded."""

    def __init__(self, s, rig: str):
        k = bus.Keys(rig)
        what = {"vehicle": k.vehicle, "pedestrians": k.pedestrians, "scene": k.trial_scene, "tracker": k.tracker()}
        self.subs = {name: s.declare_subscriber(key, bus.fifo(100_000)) for name, key in what.items()}
        self.got: dict[str, list] = {name: [] for name in what}

    def drain(self) -> dict[str, list]:
        decode = {"vehicle": decode_vehicle, "pedestrians": decode_pedestrians, "scene": decode_json}
        for name, sub in self.subs.items():
            while (sample := sub.try_recv()) is not None:
                payload = sample.payload.to_bytes()
                if name == "tracker":
                    self.got[name].append((str(sample.key_expr).rsplit("/", 1)[-1], decode_tracker(payload)))
                else:
                    self.got[name].append(decode[name](payload))
        return self.got


def test_a_replay_of_two_pedestrians_tells_the_views_of_each_as_the_loop_node_did():
    rec = two_pedestrians()
    rows = {r.tick: r for r in rec.companions}
    net, rig = MemoryNetwork(), "replaytest"
    with net.session() as s, net.session() as view:
        heard = Heard(view, rig)
        p = Playback(duration=(len(rec.ticks) - 1) / 90.0)
        player = Player(s, rig, rec, p, "a study")
        scene = heard.drain()["scene"]
        assert len(scene) == 1 and scene[0]["running"] and scene[0]["pedestrians"] == PEDESTRIANS
        assert scene[0]["scene"] == player.frames.scene and scene[0]["scenario"] == "opposite_kerbs"
        for k in range(len(rec.ticks) + 10):  # one frame a tick at 1×, to the end and a little past
            player.frame(k, 100.0 + k / 90.0)
        got = heard.drain()
        assert p.paused and len(got["vehicle"]) == len(rec.ticks)  # every tick shown once, in order
        assert [m.tick for m in got["pedestrians"]] == [m.tick for m in got["vehicle"]] == list(range(len(rec.ticks)))
        for m, vm in zip(got["pedestrians"], got["vehicle"], strict=True):
            r, row = rec.ticks[m.tick], rows[m.tick]
            assert (m.seq, m.t_src) == (vm.seq, vm.t_src)  # sent with the tick's vehicle message
            assert m.pedestrians == (
                Walker(r.x_ped, r.y_ped, r.intention, "near"),
                Walker(row.x_ped, -row.y_ped, row.intention, "opposite"),  # drawn on the far kerb: mirrored
            )
        assert got["pedestrians"][0].pedestrians[1].y < 0 < got["pedestrians"][0].pedestrians[0].y
        trackers = {device: [(t.x, t.y) for d, t in got["tracker"] if d == device] for device in ("vive-a", "vive-b")}
        assert {d for d, _ in got["tracker"]} == {"vive-a", "vive-b"}  # each pedestrian's on their own device
        assert trackers["vive-a"] == [(r.tracker_x, r.tracker_y) for r in rec.ticks]
        assert trackers["vive-b"] == [(rows[r.tick].tracker_x, rows[r.tick].tracker_y) for r in rec.ticks]
        command(p, "2")  # a seek shows that tick's pedestrians
        player.frame(len(rec.ticks) + 10, 200.0)
        assert [m.tick for m in heard.drain()["pedestrians"][-1:]] == [180]
        asked = view.get(bus.Keys(rig).trial_scene, timeout=2.0)  # a view that joins asks for the scene
        player.frame(len(rec.ticks) + 11, 200.1)
        replies = [decode_json(r.ok.payload.to_bytes()) for r in asked]
        assert replies == scene


def test_a_replay_of_one_pedestrian_tells_nothing_more_than_before():
    rec, _ = load_golden(GOLDEN)
    net, rig = MemoryNetwork(), "replaytest"
    with net.session() as s, net.session() as view:
        heard = Heard(view, rig)
        player = Player(s, rig, rec, Playback(duration=(len(rec.ticks) - 1) / 90.0), "")
        for k in range(90):
            player.frame(k, 100.0 + k / 90.0)
        got = heard.drain()
        assert len(got["vehicle"]) == 90 and not got["pedestrians"] and not got["scene"]
        assert {d for d, _ in got["tracker"]} == {"replay"}
        assert not list(view.get(bus.Keys(rig).trial_scene, timeout=0.5))  # no one answers for a scene
