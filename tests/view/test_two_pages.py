"""Two pages open on the participant's view (the wall's and a second tab, the experimenter
peeking): each has its own modal, and an item answered on one is answered once — the other
page's modal closes (experiment/view/modal.py says why it closes rather than never having
buttons), a page opened meanwhile shows none, and the next item shows on every page."""

import threading
import time
from pathlib import Path

from experiment.study.panel import SessionPanel
from experiment.study.protocol import load_protocol
from experiment.view.participant import run_participant_view
from experiment.wire import bus

from .conftest import address, running

ROOT = Path(__file__).resolve().parents[2]
PILOT = load_protocol(ROOT / "protocols" / "pilot.yaml")


class Counted:
    """The session's answer queryable, counting the answers that reach it."""

    def __init__(self, queryable):
        self.queryable, self.n = queryable, 0

    def try_recv(self):
        q = self.queryable.try_recv()
        self.n += q is not None
        return q

    def undeclare(self):
        self.queryable.undeclare()


def open_page(browser, port: int):
    page = browser.new_page()
    page.goto(address(port))
    page.wait_for_function("window.__hil && window.__hil.configure && window.__hil.frames", timeout=30000)
    return page


def test_an_item_answered_on_one_page_is_answered_once_and_closes_on_the_other(hub, browser):
    s, ep, rig = hub
    panel = SessionPanel(s, rig, PILOT, "T1")
    counted = panel._answers_in = Counted(panel._answers_in)
    q = PILOT.questionnaires["quick"]
    item = q.items[0]
    asked: list = []

    def ask(color: str, position: int) -> None:  # the session's thread: one item, answered on a page
        text = item.text.replace("{color}", color)
        asked.append(panel.ask(q.id, q.title, 1, item, color, text, position, 3))
        panel.stored(f"{item.id}:{color}")

    port = bus.free_port()
    with running(run_participant_view, rig=rig, endpoints=bus.Endpoints.node([ep]), host="127.0.0.1", port=port):
        wall, peek = open_page(browser, port), open_page(browser, port)
        panel.state("questionnaire", questionnaire=q.id, block=1)
        threading.Thread(target=ask, args=("red", 1), daemon=True).start()
        red = "How safe did you feel with the red vehicle?"
        for page in (wall, peek):
            page.get_by_text(red).wait_for(timeout=30000)
            page.get_by_role("button", name="7", exact=True).wait_for(timeout=10000)
        wall.get_by_role("button", name="7", exact=True).click()
        wall.get_by_text("✓ Saved").wait_for(timeout=10000)
        peek.get_by_text(red).wait_for(state="detached", timeout=10000)
        assert peek.get_by_role("button", name="7", exact=True).count() == 0
        late = open_page(browser, port)  # a page opened while the item is taken
        time.sleep(1.0)
        assert late.get_by_text(red).count() == 0
        assert asked == [7] and counted.n == 1
        assert peek.get_by_text("Saving").count() == 0 and peek.get_by_text("Saved").count() == 0
        threading.Thread(target=ask, args=("green", 2), daemon=True).start()
        green = "How safe did you feel with the green vehicle?"
        for page in (wall, peek, late):  # the next item on every page, each with its buttons
            page.get_by_text(green).wait_for(timeout=30000)
            page.get_by_role("button", name="9", exact=True).wait_for(timeout=10000)
        peek.get_by_role("button", name="9", exact=True).click()
        peek.get_by_text("✓ Saved").wait_for(timeout=10000)
        for page in (wall, late):
            page.get_by_text(green).wait_for(state="detached", timeout=10000)
        assert asked == [7, 9] and counted.n == 2
    panel.close()
