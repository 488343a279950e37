"""Questionnaires in the participant's browser: clicked answers end up in the store, and a
page reloaded in the middle resumes at the first unanswered item."""

import threading
import time
from pathlib import Path

from experiment.study.panel import PanelUI, SessionPanel
from experiment.study.protocol import load_protocol
from experiment.study.registry import create_participant
from experiment.study.session import SimExecutor, run_session
from experiment.study.store import open_participant
from experiment.view.participant import run_participant_view
from experiment.wire import bus

from .conftest import address, running, shot, wait_for

ROOT = Path(__file__).resolve().parents[2]
PILOT = load_protocol(ROOT / "protocols" / "pilot.yaml")


def answers(data: Path, pid: str) -> list:
    with open_participant(data, pid, readonly=True) as st:
        return [(a["questionnaire"], a["item"], a["color"], a["value"]) for a in st.answers()]


def test_clicked_answers_are_stored_and_a_reload_resumes_at_the_first_unanswered_item(hub, browser, tmp_path):
    s, ep, rig = hub
    pid = create_participant(tmp_path, PILOT, "Q1")
    panel = SessionPanel(s, rig, PILOT, pid)
    result = []

    def session():  # the session manager's thread: trials headless, questionnaires on the page
        with open_participant(tmp_path, pid) as store:
            ui = PanelUI(PILOT, panel, auto_start=True, out=open("/dev/null", "w"))
            result.append(run_session(store, PILOT, SimExecutor(PILOT), ui, say=lambda m: None))

    port = bus.free_port()
    with running(run_participant_view, rig=rig, endpoints=bus.Endpoints.node([ep]), host="127.0.0.1", port=port):
        page = browser.new_page()
        page.goto(address(port))
        threading.Thread(target=session, daemon=True).start()

        def click(label: str, expect: str) -> None:
            page.get_by_text(expect).first.wait_for(timeout=60000)
            page.get_by_role("button", name=label, exact=True).click()

        click("7", "How safe did you feel with the red vehicle?")
        wait_for(lambda: len(answers(tmp_path, pid)) == 1, what="the first answer in the store")
        page.get_by_text("How safe did you feel with the green vehicle?").wait_for(timeout=20000)
        shot(page, "questionnaire")
        page.reload()  # mid-questionnaire: the page comes back at the first unanswered item
        click("9", "How safe did you feel with the green vehicle?")
        click("11", "How safe did you feel with the blue vehicle?")
        click("blue", "Which vehicle behaved most appropriately?")
        for color, label in (("red", "12"), ("green", "5"), ("blue", "8")):
            click(label, f"Can you imagine a {color} vehicle")
        wait_for(lambda: result, timeout=30, what="the session to end")
        page.get_by_text("The session is complete.").wait_for(timeout=20000)
    panel.close()
    assert result == ["done"]
    assert answers(tmp_path, pid) == [
        ("quick", "safe", "red", 7),
        ("quick", "safe", "green", 9),
        ("quick", "safe", "blue", 11),
        ("final", "q1", "", "blue"),
        ("final", "q2", "red", 12),
        ("final", "q2", "green", 5),
        ("final", "q2", "blue", 8),
    ]
    time.sleep(0.1)
