"""The session's panel: answers are checked against their item, and a page hears "stored" only
once the answer is in the store; the monitor's commands reach the UI. On the in-process bus
(experiment.wire.memory); the panel over real Zenoh, asked by a page and a monitor, is
tests/lab/test_secure.py::test_the_views_hear_what_they_need_on_a_secure_rig_[...] (and
tests/view/test_questionnaire_page.py, a page's clicks stored)."""

import threading
import time
from pathlib import Path

import pytest

from experiment.core.outcome import TrialResult
from experiment.study.panel import PanelUI, SessionPanel, check_answer, item_json
from experiment.study.protocol import load_protocol
from experiment.study.registry import create_participant
from experiment.study.store import open_participant
from experiment.wire import bus
from experiment.wire.memory import MemoryNetwork
from experiment.wire.messages import decode_json
from tests.conftest import heard_nonce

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
def hub_and_page():
    """The session's bus and a page's, of one in-process network."""
    net = MemoryNetwork()
    with net.session() as hub, net.session() as page:
        yield hub, page, f"panel{time.monotonic_ns() % 100000}"


def test_a_page_hears_stored_only_after_the_commit_and_bad_answers_are_refused(hub_and_page, tmp_path):
    hub, page, name = hub_and_page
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
    nonce = heard_nonce(page, keys, "safe:red")  # the item is asked
    unheard = bus.request(page, keys.session_answer, {**msg, "value": 4}, who="the session")
    forged = bus.request(page, keys.session_answer, {**msg, "nonce": "0" * 16, "value": 4}, who="the session")
    assert not unheard["ok"] and not forged["ok"] and "nonce" in unheard["error"] + forged["error"]
    assert nonce not in str(unheard) + str(forged)  # a refusal never tells the nonce
    msg["nonce"] = nonce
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


def test_monitor_commands_answer_the_terminal_prompts(hub_and_page):
    hub, page, name = hub_and_page
    keys = bus.Keys(name)
    panel = SessionPanel(hub, name, PILOT, "M1")
    ui = PanelUI(PILOT, panel, auto_start=False, out=open("/dev/null", "w"))
    trial = {"trial_id": "M1-t001a1", "idx": 0, "block": 1, "scenario": "crossing", "color": "red", "attempt": 1}
    actions = []
    t = threading.Thread(target=lambda: actions.append(ui.before_trial(trial, 0, 6, "Go.", 0.0)))
    t.start()
    time.sleep(0.3)
    assert bus.request(page, keys.session_command, {"command": "start"}, who="the session")["ok"]
    again = bus.request(page, keys.session_command, {"command": "start"}, who="the session")  # pressed twice
    t.join(5)
    refused = bus.request(page, keys.session_command, {"command": "launch"}, who="the session")
    later = bus.request(page, keys.session_command, {"command": "repeat"}, who="the session")  # nobody asks
    panel.close()
    assert actions == ["start"] and not again["ok"] and not later["ok"] and panel.commands.empty()
    assert "not now" in again["error"] and "not now" in later["error"]
    assert not refused["ok"] and "allowed: start, repeat, pause, resume, quit" in refused["error"]


def test_every_message_of_a_session_is_what_its_schema_says(hub_and_page):
    """docs/schemas/session.schema.json, against what a panel publishes and replies in every
    phase: the contract a game engine standing in for the page would be written from."""
    import json

    import jsonschema

    hub, page, name = hub_and_page
    keys = bus.Keys(name)
    schema = json.loads((ROOT / "docs" / "schemas" / "session.schema.json").read_text())

    def check(kind: str, msg: dict) -> None:
        jsonschema.validate(msg, {**schema, "$ref": f"#/$defs/{kind}"})

    kinds = ("state", "questionnaire", "progress", "unblinded")
    subs = {k: page.declare_subscriber(getattr(keys, f"session_{k}"), bus.fifo(256)) for k in kinds}
    panel = SessionPanel(hub, name, PILOT, "S1", unblind={"red": "rbdm"})
    ui = PanelUI(PILOT, panel, auto_start=True, out=open("/dev/null", "w"))
    trial = {"trial_id": "S1-t001a1", "idx": 0, "block": 1, "scenario": "crossing", "color": "red", "attempt": 1}
    time.sleep(0.3)  # the subscribers are matched
    for phase in ("preflight", "joystick_check"):
        panel.state(phase)
    assert ui.before_trial(trial, 0, 6, "You want to cross.", 0.0) == "start"
    ui.paused(trial, True)
    ui.paused(trial, False)
    ui.after_trial(trial, TrialResult("complete", {"T_end": 9.1}, (), 820))
    done = {"number": 1, "attempt": 1, "scenario": "crossing", "color": "red", "status": "complete"}
    ui.trials_done([{**done, "end": "both_passed", "T_end": 9.1, "flags": ["conflict"]}])
    quick = PILOT.questionnaires["quick"]
    ui.questionnaire_start(quick, 1, len(quick.items))
    got = {}
    t = threading.Thread(target=lambda: got.update(value=ui.answer(SAFE, "red", "How safe … red?", 1)))
    t.start()
    answer = {"v": 1, "questionnaire": "quick", "block": 1, "item": SAFE.id, "color": "red", "value": 99}
    answer["nonce"] = heard_nonce(page, keys, "safe:red")
    replies = [bus.request(page, keys.session_answer, answer, who="the session")]
    command = {"v": 1, "command": "pause"}
    replies_c = [bus.request(page, keys.session_command, command, who="the session")]
    replies_c.append(bus.request(page, keys.session_command, {"v": 1, "command": "launch"}, who="the session"))
    check("answer", answer)
    check("command", command)
    answer["value"] = 6
    ask = threading.Thread(target=lambda: replies.append(bus.request(page, keys.session_answer, answer, who="x")))
    ask.start()
    t.join(5)
    ui.answered(SAFE, "red", got["value"])
    ask.join(5)
    ui.finished("done")
    time.sleep(1.2)  # one republish
    panel.close()
    for reply in replies:
        check("answer_reply", reply)
    for reply in replies_c:
        check("command_reply", reply)
    assert [r["ok"] for r in replies] == [False, True] and [r["ok"] for r in replies_c] == [False, False]
    assert "pause: not now; the session (questionnaire) waits for no command" in replies_c[0]["error"]
    seen: dict[str, list] = {k: [] for k in subs}
    for kind, sub in subs.items():
        while (s := sub.try_recv()) is not None:
            msg = decode_json(s.payload.to_bytes())
            check(kind, msg)
            seen[kind].append(msg)
    phases = {m["phase"] for m in seen["state"]}
    assert {"idle", "preflight", "joystick_check", "instruction", "trial", "paused", "after_trial"} <= phases
    assert {"questionnaire", "done"} <= phases
    assert any(m["item"] for m in seen["questionnaire"]) and any(not m["item"] for m in seen["questionnaire"])
    assert seen["unblinded"] and all(m["algorithm"] == "rbdm" for m in seen["unblinded"])
    assert any(m["trials"] for m in seen["progress"]) and any(m["questionnaire"] for m in seen["progress"])
    assert seen["progress"][-1]["questionnaire"] == {"title": "After the block", "block": 1, "answered": 1, "count": 1}
    for bad in ({**seen["state"][0], "phase": "rest"}, {**seen["state"][0], "algorithm": "rbdm"}):
        with pytest.raises(jsonschema.ValidationError):
            check("state", bad)


def test_an_answer_out_of_its_phase_is_refused_at_once_and_never_stored_later(hub_and_page):
    hub, page, name = hub_and_page
    keys = bus.Keys(name)
    panel = SessionPanel(hub, name, PILOT, "O1")
    ui = PanelUI(PILOT, panel, auto_start=True, out=open("/dev/null", "w"))
    time.sleep(0.3)
    early = {"v": 1, "questionnaire": "quick", "block": 1, "item": SAFE.id, "color": "red", "value": 3}
    before = bus.request(page, keys.session_answer, early, timeout=3.0, who="the session")  # during a trial
    assert not before["ok"] and "no item is asked now" in before["error"]
    quick = PILOT.questionnaires["quick"]
    ui.questionnaire_start(quick, 1, len(quick.items))
    got = {}
    t = threading.Thread(target=lambda: got.update(value=ui.answer(SAFE, "red", "How safe … red?", 1)))
    t.start()
    time.sleep(0.5)
    assert not got  # the early answer was not kept for the item asked now
    early["nonce"] = heard_nonce(page, keys, "safe:red")
    replies: list = []
    send = lambda value: replies.append(  # noqa: E731
        bus.request(page, keys.session_answer, {**early, "value": value}, timeout=3.0, who="the session")
    )
    asking = threading.Thread(target=send, args=(9,))
    asking.start()
    t.join(5)
    ui.answered(SAFE, "red", got["value"])  # stored: only now does the page hear "saved"
    asking.join(5)
    send(10)  # the same item again
    panel.close()
    assert got["value"] == 9 and replies[0] == {"v": 1, "ok": True, "stored": "safe:red"}
    assert not replies[1]["ok"] and "no item is asked now" in replies[1]["error"]


def test_a_repeat_names_the_trial_it_repeats_and_counts_once(hub_and_page):
    hub, page, name = hub_and_page
    keys = bus.Keys(name)
    panel = SessionPanel(hub, name, PILOT, "R1")
    done = {"attempt": 1, "scenario": "crossing", "color": "red", "status": "complete", "end": "both_passed"}
    panel.progress(
        trials=[{**done, "number": 2, "T_end": 8.0, "flags": []}, {**done, "number": 3, "T_end": 9.0, "flags": []}]
    )
    panel.listen(("repeat", "start"))
    ask = lambda msg: bus.request(page, keys.session_command, msg, who="the session")  # noqa: E731
    unnamed, stale = ask({"command": "repeat"}), ask({"command": "repeat", "trial": 2})
    right = ask({"command": "repeat", "trial": 3})
    again = ask({"command": "repeat", "trial": 3})
    panel.close()
    assert not unnamed["ok"] and not stale["ok"] and '"trial": 3, the last that ended' in stale["error"]
    assert right == {"v": 1, "ok": True, "command": "repeat"} and not again["ok"] and "not now" in again["error"]
    assert panel.commands.get_nowait() == "repeat" and panel.commands.empty()  # one repeat, one trial marked
