"""Answering at the wall: the gamepad's cursor and hold (pure), and a whole questionnaire
answered on the participant's page with simulated gamepad samples only — no mouse."""

import itertools
import threading
import time
from pathlib import Path

import pytest

from experiment.study.panel import PanelUI, SessionPanel
from experiment.study.protocol import load_protocol
from experiment.study.registry import create_participant
from experiment.study.session import SimExecutor, run_session
from experiment.study.store import open_participant
from experiment.view.gamepad import HOLD, PadChooser, moments
from experiment.view.participant import run_participant_view
from experiment.wire import bus
from experiment.wire.messages import JoystickMessage, PadMessage, WireError, decode_pad, encode_joystick, encode_pad

from .conftest import address, running, shot, wait_for

ROOT = Path(__file__).resolve().parents[2]
PILOT = load_protocol(ROOT / "protocols" / "pilot.yaml")
SCALE = {"type": "scale", "min": 0, "max": 15}


def drive(chooser: PadChooser, script, dt: float = 1 / 90, clock=[0.0]):  # noqa: B006 (one clock for all)
    """(seconds, right, trigger) steps at 90 Hz; the values chosen on the way."""
    chosen = []
    for seconds, right, trigger in script:
        for _ in range(round(seconds / dt)):
            clock[0] += dt
            if (v := chooser.step(clock[0], right, 0.0, trigger)) is not None:
                chosen.append(v)
    return chosen


def test_the_stick_moves_the_cursor_and_a_held_trigger_chooses_once():
    c = PadChooser.for_item(SCALE)
    assert c.options == tuple(range(16)) and c.cursor == 7
    assert drive(c, [(0.1, 1, 0), (0.1, 0, 0), (0.1, 1, 0), (0.1, 0, 0)]) == [] and c.cursor == 9  # two nudges
    assert drive(c, [(1.0, -1, 0)]) == [] and c.cursor == 4  # held aside: at once, then every 0.15 s after 0.45 s
    assert drive(c, [(3.0, 1, 0)]) == [] and c.cursor == 15  # never past the end
    assert drive(c, [(HOLD * 0.9, 0, 1), (0.2, 0, 0)]) == []  # let go too soon: nothing
    assert drive(c, [(HOLD + 0.1, 0, 1), (2.0, 0, 1)]) == [15]  # held: chosen once
    choice = PadChooser.for_item({"type": "choice", "options": ["red", "green", "blue"]})
    assert choice.cursor == 0 and drive(choice, [(0.1, 1, 0), (0.1, 0, 0), (1.2, 0, 1)]) == ["green"]
    assert PadChooser.for_item({"type": "text"}) is None


def test_a_trigger_held_from_the_trial_or_while_moving_never_answers():
    c = PadChooser.for_item(SCALE)
    assert drive(c, [(2.0, 0, 1)]) == []  # still pressed from the last trial: release first
    assert drive(c, [(0.1, 0, 0), (0.5, 0, 1), (0.1, 1, 1), (0.8, 0, 1)]) == []  # a move lets the hold go
    assert c.cursor == 8 and drive(c, [(0.1, 0, 0), (1.1, 0, 1)]) == [8]


def test_a_nudge_shorter_than_a_late_frame_still_moves_the_cursor():
    """A frame 0.3 s late sees a 70 ms nudge only in the samples it missed: stepping through
    them moves the cursor; the newest sample alone (stick centred) would not."""
    pads = [PadMessage(k, 10.0 + k / 90, 1.0 if k < 7 else 0.0, 0.0) for k in range(27)]
    triggers = [JoystickMessage(k, 10.0 + k / 90, 0.0) for k in range(27)]
    now = 500.0  # the view's clock: another process's
    steps = moments(pads + triggers, (-1.0, 0.0, 0.0, 0.0), now)
    assert len(steps) == 54 and steps[-1] == (now, 0.0, 0.0, 0.0)
    assert all(a[0] <= b[0] for a, b in itertools.pairwise(steps))  # time never runs back
    c = PadChooser.for_item(SCALE)
    for moment in steps:
        c.step(*moment)
    assert c.cursor == 8
    newest_only = PadChooser.for_item(SCALE)
    newest_only.step(now, 0.0, 0.0, 0.0)
    assert newest_only.cursor == 7
    assert moments([], steps[-1], now + 0.1) == [(now + 0.1, 0.0, 0.0, 0.0)]  # no sample: the inputs held


def test_pad_samples_out_of_range_are_refused():
    assert decode_pad(encode_pad(PadMessage(1, 2.0, -1.0, 0.5))) == PadMessage(1, 2.0, -1.0, 0.5)
    for bad in (PadMessage(1, 2.0, 1.5, 0.0), PadMessage(1, float("nan"), 0.0, 0.0)):
        with pytest.raises(WireError):
            decode_pad(encode_pad(bad))


def test_a_whole_questionnaire_answered_with_the_gamepad_alone(hub, browser, tmp_path):
    s, ep, rig = hub
    keys = bus.Keys(rig)
    pid = create_participant(tmp_path, PILOT, "G1")
    panel = SessionPanel(s, rig, PILOT, pid)
    pad, trigger = s.declare_publisher(keys.pad("gamepad")), s.declare_publisher(keys.joystick("gamepad"))
    result, seq = [], [0]

    def session():  # trials headless, questionnaires on the page
        with open_participant(tmp_path, pid) as store:
            ui = PanelUI(PILOT, panel, auto_start=True, out=open("/dev/null", "w"))
            result.append(run_session(store, PILOT, SimExecutor(PILOT), ui, say=lambda m: None))

    def hold(seconds: float, right: float, value: float) -> None:  # the gamepad bridge, at 90 Hz
        for _ in range(round(seconds * 90)):
            seq[0] += 1
            t = time.monotonic()
            pad.put(encode_pad(PadMessage(seq[0], t, right, 0.0)))
            trigger.put(encode_joystick(JoystickMessage(seq[0], t, value)))
            time.sleep(1 / 90)

    def answer(expect: str, steps: int, page, n: int, name: str = "") -> None:
        page.get_by_text(expect).first.wait_for(timeout=60000)
        hold(0.3, 0.0, 0.0)
        for _ in range(abs(steps)):  # a nudge each: shorter than the stick's repeat
            hold(0.07, 1.0 if steps > 0 else -1.0, 0.0)
            hold(0.07, 0.0, 0.0)
        hold(0.5, 0.0, 1.0)
        if name:
            page.locator(".hil-pad-hold").wait_for(timeout=5000)
            shot(page, name)
        hold(0.8, 0.0, 1.0)
        hold(0.2, 0.0, 0.0)
        wait_for(lambda: len(stored(tmp_path, pid)) == n, what=f"answer {n} in the store")

    port = bus.free_port()
    with running(run_participant_view, rig=rig, endpoints=bus.Endpoints.node([ep]), host="127.0.0.1", port=port):
        page = browser.new_page()
        page.goto(address(port))
        threading.Thread(target=session, daemon=True).start()
        answer("How safe did you feel with the red vehicle?", 0, page, 1, "questionnaire-gamepad")  # 7
        answer("How safe did you feel with the green vehicle?", +3, page, 2)  # 10
        answer("How safe did you feel with the blue vehicle?", -7, page, 3)  # 0
        answer("Which vehicle behaved most appropriately?", +2, page, 4)  # blue
        answer("Can you imagine a red vehicle", +8, page, 5)  # 15
        answer("Can you imagine a green vehicle", -2, page, 6)  # 5
        answer("Can you imagine a blue vehicle", +1, page, 7)  # 8
        wait_for(lambda: result, timeout=30, what="the session to end")
    panel.close()
    assert result == ["done"]
    assert [a[1:] for a in stored(tmp_path, pid)] == [
        ("safe", "red", 7),
        ("safe", "green", 10),
        ("safe", "blue", 0),
        ("q1", "", "blue"),
        ("q2", "red", 15),
        ("q2", "green", 5),
        ("q2", "blue", 8),
    ]


def stored(data: Path, pid: str) -> list:
    with open_participant(data, pid, readonly=True) as st:
        return [(a["questionnaire"], a["item"], a["color"], a["value"]) for a in st.answers()]
