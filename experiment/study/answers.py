"""What an answer is: a questionnaire item as the participant's page shows it, an answer
checked against its item, and against the item the session asks now (the nonce's check)."""

from __future__ import annotations

from typing import Any

from ..wire.messages import MAX_ANSWER_TEXT
from .protocol import Item


def item_key(item: Item, color: str) -> str:
    return f"{item.id}:{color}" if color else item.id


def item_json(item: Item, color: str, text: str, answer_table) -> dict:
    """An item as the page shows it: its text as asked, the input it takes, its labels."""
    out: dict[str, Any] = {"key": item_key(item, color), "id": item.id, "color": color, "type": item.type, "text": text}
    if item.type == "scale":
        out.update(min=item.min, max=item.max, labels=[list(r) for r in answer_table])
    elif item.type == "choice":
        out["options"] = list(item.options)
    return out


def check_answer(item: Item, value: Any):
    """A page's answer as stored, or ValueError saying what is allowed (typed values, not text)."""
    if item.type == "scale":
        if isinstance(value, bool) or not isinstance(value, int) or not item.min <= value <= item.max:
            raise ValueError(f"expected a whole number from {item.min} to {item.max}")
        return value
    if item.type == "choice":
        if value not in item.options:
            raise ValueError(f"expected one of {', '.join(item.options)}")
        return value
    if not isinstance(value, str) or len(value) > MAX_ANSWER_TEXT:
        raise ValueError(f"expected a text of at most {MAX_ANSWER_TEXT} characters")
    return value.strip()


def not_asked(asked: dict | None, msg: dict) -> str | None:
    """Why an answer is not one to the item asked now (None: it is). The reason names the item
    asked, never its nonce: only the questionnaire's listeners may learn that."""
    if asked is None:
        return "this item is not asked now; no item is asked now"
    shown = {k: v for k, v in asked.items() if k != "nonce"}
    if {k: msg.get(k) for k in shown} != shown:
        return f"this item is not asked now; the page should show {shown}"
    if msg.get("nonce") != asked["nonce"]:
        return "this answer's nonce is not the one of the item asked now (answer the questionnaire message you heard)"
    return None
