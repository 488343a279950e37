"""The session's panel over real Zenoh: answers are checked against their item, and a page
hears "stored" only once the answer is in the store; the monitor's commands reach the UI."""

import threading
import time
from pathlib import Path

import pytest

from experiment.study.panel import PanelUI, SessionPanel, check_answer, item_json
from experiment.study.protocol import load_protocol
from experiment.study.store import create_participant, open_participant
from experiment.wire import bus
from experiment.wire.messages import decode_json

ROOT = Path(__file__).resolve().parents[2]
PILOT = load_protocol(ROOT / "protocols" / "pilot.yaml")
SAFE = PILOT.questionnaires["quick"].items[0]
Q1 = PILOT.questionnaires["final"].items[0]


def test_answers_are_checked_against_their_item():
    assert check_answer(SAFE, 7) == 7
    assert check_answer(Q1, "blue") == "blue"
    for bad in (16, -1, 7.5, "7", True, None):
        with pytest.raises(ValueError, match="whole number from 0 to 15"):
            check_answer(SAFE, bad)
    with pytest.raises(ValueError, match="one of red, green, blue"):
        check_answer(Q1, "purple")
    shown = item_json(SAFE, "red", "How safe did you feel with the red vehicle?", PILOT.answer_table)
    assert shown["key"] == "safe:red" and shown["min"] == 0 and shown["max"] == 15 and shown["labels"][0][2]


@pytest.fixture
def rig():
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    quiet = {"say": lambda m: None}
    with bus.session(bus.Endpoints.hub([ep]), **quiet) as hub, bus.session(bus.Endpoints.node([ep]), **quiet) as page:
        yield hub, page, f"panel{time.monotonic_ns() % 100000}"


def test_a_page_hears_stored_only_after_the_commit_and_bad_answers_are_refused(rig, tmp_path):
    hub, page, name = rig
    keys = bus.Keys(name)
    pid = create_participant(tmp_path, PILOT, "A1")
    seen = page.declare_subscriber(keys.session_questionnaire, bus.fifo(64))
    panel = SessionPanel(hub, name, PILOT, pid)
    got = {}

    def session():  # what run_session does for one item
        got["value"] = panel.ask("quick", "After the block", 1, SAFE, "red", "How safe … red?", 1, 3)
        time.sleep(0.5)  # the commit takes its time; the page must wait for it
        with open_participant(tmp_path, pid) as store:
            store.add_answer("quick", 1, SAFE.id, "red", got["value"])
        got["stored_at"] = time.monotonic()
        panel.stored("safe:red")

    t = threading.Thread(target=session)
    t.start()
    msg = {"questionnaire": "quick", "block": 1, "item": "safe", "color": "red"}
    bad = bus.request(page, keys.session_answer, {**msg, "value": 99}, who="the session")
    assert not bad["ok"] and "0 to 15" in bad["error"]
    wrong = bus.request(page, keys.session_answer, {**msg, "color": "blue", "value": 3}, who="the session")
    assert not wrong["ok"] and "not asked now" in wrong["error"]
    reply = bus.request(page, keys.session_answer, {**msg, "value": 4}, who="the session")
    replied_at = time.monotonic()
    t.join(5)
    panel.close()
    assert reply == {"v": 1, "ok": True, "stored": "safe:red"} and got["value"] == 4
    assert replied_at >= got["stored_at"]
    with open_participant(tmp_path, pid, readonly=True) as store:
        assert [a["value"] for a in store.answers()] == [4]
    shown = []
    while (s := seen.try_recv()) is not None:
        shown.append(decode_json(s.payload.to_bytes()))
    assert any((m.get("item") or {}).get("key") == "safe:red" for m in shown)


def test_monitor_commands_answer_the_terminal_prompts(rig):
    hub, page, name = rig
    keys = bus.Keys(name)
    panel = SessionPanel(hub, name, PILOT, "M1")
    ui = PanelUI(PILOT, panel, auto_start=False, out=open("/dev/null", "w"))
    trial = {"trial_id": "M1-t000a1", "block": 1, "scenario": "crossing", "color": "red", "attempt": 1}
    actions = []
    t = threading.Thread(target=lambda: actions.append(ui.before_trial(trial, 0, 6, "Go.", 0.0)))
    t.start()
    time.sleep(0.3)
    assert bus.request(page, keys.session_command, {"command": "start"}, who="the session")["ok"]
    t.join(5)
    refused = bus.request(page, keys.session_command, {"command": "launch"}, who="the session")
    panel.close()
    assert actions == ["start"]
    assert not refused["ok"] and "allowed: start, repeat, pause, resume, quit" in refused["error"]
