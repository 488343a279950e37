"""The participant's modal per page (experiment/view/modal.py), on stand-ins for viser's
per-client GUI: one answer per item however many pages click, and an item taken by a page
that goes away open to every page again. No browser."""

import threading
from types import SimpleNamespace

from experiment.view.modal import Modals

Q = {"nonce": "0123456789abcdef", "questionnaire": "quick", "block": 1}
ITEM = {"id": "safe", "key": "safe:red", "type": "scale", "min": 0, "max": 15, "color": "red", "text": "How safe?"}


class Element(SimpleNamespace):
    def on_click(self, cb):
        self.click = lambda value: cb(SimpleNamespace(target=SimpleNamespace(value=value)))


class Gui:
    """What a page's ``client.gui`` is asked for, as elements that remember it."""

    def __init__(self):
        self.modals: list[Element] = []
        self.buttons: list[Element] = []

    def add_modal(self, title):
        modal = Element(title=title, open=True)
        modal.close = lambda: setattr(modal, "open", False)
        self.modals.append(modal)
        return Opened(modal)

    def add_markdown(self, content):
        return Element(content=content)

    add_html = add_markdown

    def add_button_group(self, label, options):
        self.buttons.append(Element(options=options))
        return self.buttons[-1]


class Opened:
    def __init__(self, modal):
        self.modal = modal

    def __enter__(self):
        return self.modal

    def __exit__(self, *exc):
        return False


def page(cid: int):
    return SimpleNamespace(client_id=cid, gui=Gui())


def test_pages_clicking_at_once_send_one_answer_and_the_others_modals_close():
    sent, gate = [], threading.Event()

    def request(msg):
        sent.append(msg)
        gate.wait(5)
        return {"ok": True}

    modals = Modals(request)
    pages = [page(i) for i in range(3)]
    for p in pages:
        modals.connect(p)
    modals.show(("item", "quick", 1, "safe:red"), "Quick — 1 of 3", [], item=(Q, ITEM))
    clicks = [threading.Thread(target=p.gui.buttons[-1].click, args=("7",)) for p in pages]
    for t in clicks:
        t.start()
    for t in clicks:
        t.join(0.5)
    gate.set()
    for t in clicks:
        t.join(5)
    assert sent == [{**Q, "item": "safe", "color": "red", "value": 7}]
    assert sum(p.gui.modals[-1].open for p in pages) == 1  # the page that answered keeps its "✓ Saved"
    late = page(9)
    modals.connect(late)
    assert late.gui.modals == []  # taken: a page opened now shows no item


def test_an_item_taken_by_a_page_that_goes_away_is_open_to_every_page_again():
    modals = Modals(lambda msg: {"ok": False, "error": "not stored"})
    wall, peek = page(1), page(2)
    modals.connect(wall)
    modals.connect(peek)
    modals.show(("item", "quick", 1, "safe:red"), "Quick", [], item=(Q, ITEM))
    wall.gui.buttons[-1].click("7")
    assert not peek.gui.modals[-1].open and modals.taken == 1
    modals.gone(wall)  # the wall's page reloads: a new client
    assert modals.taken is None and peek.gui.modals[-1].open and len(peek.gui.modals) == 2
    again = page(3)
    modals.connect(again)
    assert again.gui.modals[-1].open and again.gui.buttons[-1].options[7] == "7"
