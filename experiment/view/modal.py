"""The participant's modal, one per page: an instruction, a break, or a questionnaire's item
with the input it takes, built on each page's own GUI (viser's ``client.gui``), so that no
page sees another's "Saving …" and a page that connects gets the modal shown now.

Every page shows the item with its buttons: the view cannot tell the wall's page from a
second tab (the experimenter peeking) — both open the same address with the same token, and
a reloaded wall page is a new client — so buttons on one chosen page could leave the wall
with none. The first page whose click sends an answer takes the item: the other pages'
modals close at once (their answer could only be refused, and would say "Not saved" on a
page where no one answered) and a page that connects meanwhile gets none, until the next
item; should the page that took it go away, the item is open to every page again. The
gamepad is the participant's, at the wall: its answer is said on every page showing the item.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..wire.messages import MAX_SCALE_STEPS, WireError
from .gamepad import PadChooser

NO_SESSION = "Not saved: the session does not answer. Please tell the experimenter."


@dataclass
class Page:
    """One page's modal, and what changes on it while it shows."""

    modal: Any
    status: Any = None  # the answer's acknowledgement
    pad: Any = None  # the gamepad's cursor and hold


def answer(q: dict, item: dict, value) -> dict:
    """The answer to the item asked (its nonce, questionnaire, block and id), as the session hears it."""
    return {
        "nonce": q.get("nonce"),
        "questionnaire": q.get("questionnaire"),
        "block": q.get("block"),
        "item": item.get("id"),
        "color": item.get("color", ""),
        "value": value,
    }


def scale_range(item: dict) -> tuple[int, int] | None:
    """A scale's lowest and highest value, if the page can offer them as buttons (None: it cannot)."""
    lo, hi = item.get("min", 0), item.get("max", 15)
    return (lo, hi) if isinstance(lo, int) and isinstance(hi, int) and 0 < hi - lo <= MAX_SCALE_STEPS else None


def say(pages: list[Page], text: str) -> None:
    for page in pages:
        try:
            if page.status is not None:
                page.status.content = text
        except RuntimeError:  # the session has moved on to the next item: this one's modal is gone
            pass


class Modals:
    """What the modals show, and each connected page's; ``request`` sends an answer to the
    session and returns its reply (only the reply says "saved")."""

    def __init__(self, request: Callable[[dict], dict]):
        self.request = request
        self.shown: Any = None  # what the modals show: a phase, or an item key
        self.chooser: PadChooser | None = None  # the gamepad's cursor over the item shown
        self.taken: int | None = None  # the page whose click answered the item shown
        self._spec: tuple[str, list[str], tuple[dict, dict] | None] | None = None  # title, paragraphs, (q, item)
        self._pages: dict[int, Page] = {}
        self._clients: dict[int, Any] = {}  # the pages connected, by client id
        self._pad_shown: tuple = ()
        self._lock = threading.Lock()

    # -- pages come and go ------------------------------------------------------------------------
    def connect(self, client) -> None:
        with self._lock:
            self._clients[client.client_id] = client
            if self._spec is not None and self.taken is None and client.client_id not in self._pages:
                self._pages[client.client_id] = self._build(client)

    def gone(self, client) -> None:
        with self._lock:
            self._clients.pop(client.client_id, None)
            self._pages.pop(client.client_id, None)
            if self.taken == client.client_id and self._spec is not None:  # open to every page again
                self.taken = None
                for cid, other in self._clients.items():
                    if cid not in self._pages:
                        self._pages[cid] = self._build(other)

    # -- what they show ---------------------------------------------------------------------------
    def show(self, key, title: str, paragraphs: list[str], item: tuple[dict, dict] | None = None) -> None:
        """Every page's modal: ``paragraphs``, and the item ``(questionnaire message, item)`` if any."""
        with self._lock:
            if key == self.shown:
                return
            self._close_all()
            self.shown, self._spec, self.taken = key, (title or " ", paragraphs, item), None
            usable = item is not None and (item[1].get("type") != "scale" or scale_range(item[1]) is not None)
            self.chooser = PadChooser.for_item(item[1]) if item is not None and usable else None
            self._pad_shown = (self.chooser.cursor, 0.0) if self.chooser is not None else ()
            for cid, client in self._clients.items():
                self._pages[cid] = self._build(client)

    def close(self) -> None:
        with self._lock:
            self._close_all()
            self.shown = self._spec = self.chooser = self.taken = None

    def _close_all(self) -> None:
        for page in self._pages.values():
            page.modal.close()
        self._pages.clear()

    def _build(self, client) -> Page:
        assert self._spec is not None
        title, paragraphs, item = self._spec
        gui = client.gui
        with gui.add_modal(title) as modal:
            page = Page(modal)
            for p in paragraphs:
                gui.add_markdown(f"## {p}")
            if item is not None:
                self._inputs(gui, page, client.client_id, *item)
        return page

    def _inputs(self, gui, page: Page, cid: int, q: dict, item: dict) -> None:
        """The item's text and the input it takes; a click sends the answer to the session,
        and only its acknowledgement (the answer is stored) says "saved"."""
        gui.add_markdown(f"## {item.get('text', '')}")
        key = self.shown

        def send(value) -> None:
            self._click(key, cid, page, q, item, value)

        kind = item.get("type")
        if kind == "scale":
            if (span := scale_range(item)) is None:
                lo, hi = item.get("min", 0), item.get("max", 15)
                gui.add_markdown(
                    f"## This question cannot be shown (a scale {lo!r} to {hi!r}): please tell the experimenter."
                )
                return
            lo, hi = span
            buttons = gui.add_button_group(" ", [str(v) for v in range(lo, hi + 1)])

            def scale(ev) -> None:  # a value the buttons never offered comes only from a forged frame
                value = str(ev.target.value)
                if value.lstrip("-").isdigit() and lo <= int(value) <= hi:
                    send(int(value))
                else:
                    say([page], f"Not saved: {value[:20]!r} is not a value of this scale")

            buttons.on_click(scale)
            labels = [
                f"**{a}**" + (f"–**{b}**" if b != a else "") + f" {label}" for a, b, label in item.get("labels", [])
            ]
            if labels:
                gui.add_markdown(" · ".join(labels))
        elif kind == "choice":
            buttons = gui.add_button_group(" ", [str(o) for o in item.get("options", [])])
            buttons.on_click(lambda ev: send(str(ev.target.value)))  # the session checks it is an option
        else:
            text = gui.add_text(" ", initial_value="", multiline=True)
            done = gui.add_button("Done")
            done.on_click(lambda ev: send(text.value))
        if self.chooser is not None:  # the same item answered with the gamepad
            page.pad = gui.add_html(pad_row(self.chooser, self._pad_shown[1]))
        page.status = gui.add_markdown(" ")

    # -- answers ----------------------------------------------------------------------------------
    def _click(self, key, cid: int, page: Page, q: dict, item: dict, value) -> None:
        with self._lock:
            if key == self.shown:
                if self.taken not in (None, cid):
                    return  # another page answered it first: this page's modal is closing
                self.taken = cid
                for other in [c for c in self._pages if c != cid]:
                    self._pages.pop(other).modal.close()
        self._send(q, item, value, [page])

    def pad(self, now: float, right: float, up: float, trigger: float) -> None:
        """The stick moves the cursor, the trigger held chooses (experiment/view/gamepad.py)."""
        with self._lock:
            chooser, spec = self.chooser, self._spec
            if chooser is None or spec is None or spec[2] is None:
                return
            value = chooser.step(now, right, up, trigger)
            shown = (chooser.cursor, round(chooser.hold(now), 1))
            if shown != self._pad_shown:
                self._pad_shown = shown
                for page in self._pages.values():
                    if page.pad is not None:
                        page.pad.content = pad_row(chooser, shown[1])
            pages = list(self._pages.values())
        if value is not None:  # never on the frame's thread
            threading.Thread(target=self._send, args=(*spec[2], value, pages), daemon=True).start()

    def _send(self, q: dict, item: dict, value, pages: list[Page]) -> None:
        say(pages, "Saving …")
        try:
            reply = self.request(answer(q, item, value))
        except (ConnectionError, WireError):
            say(pages, NO_SESSION)
            return
        say(pages, "✓ Saved" if reply.get("ok") else f"Not saved: {reply.get('error', '')}")


def pad_row(chooser: PadChooser, hold: float) -> str:
    """The gamepad's cursor on one of the item's buttons, and the hold's progress under them."""
    return (
        "<style>.mantine-Modal-body .mantine-Flex-root:has(> button) > button:nth-of-type("
        f"{chooser.cursor + 1}){{background:#ffd43b!important;border-color:#ffd43b!important}}"
        f".mantine-Modal-body .mantine-Flex-root:has(> button) > button:nth-of-type({chooser.cursor + 1}) *"
        "{color:#111!important}</style>"
        f'<div class="hil-pad-hold" data-cursor="{chooser.cursor}"><div style="width:{100 * hold:.0f}%"></div></div>'
        '<p class="hil-pad-hint">stick or d-pad: move · hold the trigger: choose</p>'
    )
