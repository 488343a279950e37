"""Replay in the browser: a golden recording played into the participant's page and the
monitor (their own processes, over Zenoh on loopback) in a real Chromium, with seek, pause,
speed and the monitor's buttons; and the playback's arithmetic on its own."""

import queue
import re
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from experiment.replay.recordings import load_golden
from experiment.view.replay_view import Playback, command, play
from experiment.wire import bus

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
