"""Zenoh's key expressions, checked and matched, for the in-process bus (:mod:`experiment.wire.memory`).

A key is chunks between slashes; in a key expression ``*`` is one chunk, ``**`` any run of
chunks (none too: ``a/**`` matches ``a``), ``$*`` any run of characters inside a chunk. Two
expressions *intersect* when some key matches both: how Zenoh decides that a subscriber hears
a put, a queryable a get, and that a reply's key may answer a query.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from itertools import pairwise
from typing import Any

from .bus import ZError


def check_key(key: str) -> str:
    """``key`` if Zenoh would take it as a key expression (in canon form), else ZError."""
    chunks = key.split("/")
    if not key or "" in chunks:
        raise ZError(f"Invalid Key Expr `{key}`: empty chunks are forbidden, as well as leading and trailing slashes")
    if "#" in key or "?" in key:
        raise ZError(f"Invalid Key Expr `{key}`: `#` and `?` are forbidden characters")
    for chunk in chunks:
        if chunk not in ("*", "**") and "*" in chunk.replace("$*", ""):
            raise ZError(f"Invalid Key Expr `{key}`: `*` may only be preceded by `/` or `$`")
        if chunk in ("$*", "**$*", "$**") or "$*$*" in chunk:
            raise ZError(f"Invalid Key Expr `{key}`: not in canon form")
    for pair, canon in ((("**", "**"), "**"), (("**", "*"), "*/**")):
        if pair in pairwise(chunks):
            raise ZError(
                f"Invalid Key Expr `{key}`: `{'/'.join(pair)}` must be replaced by `{canon}` to reach canon-form"
            )
    return key


def _meet(a: tuple[object, ...], b: tuple[object, ...], star: object, same: Callable[[Any, Any], bool]) -> bool:
    """Whether two patterns, sequences of items in which ``star`` stands for any run of items
    (none too), match one sequence in common; ``same`` tells whether two other items may be one."""

    @cache
    def meet(i: int, j: int) -> bool:
        if i == len(a) or j == len(b):  # what is left of the other must be able to be nothing
            return all(x == star for x in a[i:]) and all(y == star for y in b[j:])
        if a[i] == star and (meet(i + 1, j) or meet(i, j + 1)):  # a's star is nothing more, or takes b's item
            return True
        if b[j] == star and (meet(i, j + 1) or meet(i + 1, j)):
            return True
        return a[i] != star and b[j] != star and same(a[i], b[j]) and meet(i + 1, j + 1)

    return meet(0, 0)


_ANY = object()  # ``$*`` in a chunk: any run of characters


def _chunk(chunk: str) -> tuple[object, ...]:
    parts = chunk.split("$*")
    return tuple(c for i, part in enumerate(parts) for c in ((_ANY,) if i else ()) + tuple(part))


def _chunks_meet(x: str, y: str) -> bool:
    if x == "*" or y == "*":  # one chunk, whatever it is
        return True
    return _meet(_chunk(x), _chunk(y), _ANY, str.__eq__)


def intersects(a: str, b: str) -> bool:
    """Whether some key matches both key expressions."""
    return _meet(tuple(a.split("/")), tuple(b.split("/")), "**", _chunks_meet)
