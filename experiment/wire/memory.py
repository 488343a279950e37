"""An in-process bus for unit tests: the :class:`~experiment.wire.bus.Bus` a Zenoh session is,
between sessions of one :class:`MemoryNetwork` — as httpx's ``MockTransport`` stands for HTTP.

    net = MemoryNetwork()
    with net.session() as hub, net.session() as page:
        ...  # what one puts, the other hears at once; no socket, no thread but the timers of get()

As Zenoh does (tests/wire/test_memory.py runs one scenario on both and compares): keys meet
by Zenoh's rules (:mod:`experiment.wire.keyexpr`); a session hears its own samples and
answers its own queries; a query that matched a queryable and was not answered in time gets
one error reply ("Timeout"); a liveliness subscriber with ``history`` hears the tokens
declared before it; a session that closes withdraws its tokens; an invalid key, or anything
done on a closed session or undeclared entity, raises Zenoh's ``ZError``.

Unlike Zenoh: a callback runs on the thread that put the sample or sent the reply (no network
thread); a channel never fills (Zenoh's blocks its sender); every get is sent to every
queryable and never consolidated (what :func:`~experiment.wire.bus.query` asks of Zenoh);
priorities and congestion control are accepted and mean nothing in one process; a token let
go stays declared (Zenoh withdraws it: hold it, as :func:`~experiment.wire.bus.announce`'s
callers do).
"""

from __future__ import annotations

import sys
import threading
import traceback
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from .bus import SampleKind, ZError
from .keyexpr import check_key, intersects

if TYPE_CHECKING:
    from .bus import Bus

DEFAULT_TIMEOUT = 10.0  # [s] Zenoh's, for a get without one
_Declared = TypeVar("_Declared", "_Entity", "_Token")  # what a session declares, kept in a list of its kind


# -- what travels --------------------------------------------------------------------------------------
class Bytes(bytes):
    """A payload or attachment, as Zenoh's ZBytes is read."""

    def to_bytes(self) -> bytes:
        return bytes(self)

    def to_string(self) -> str:
        return self.decode()


def _bytes(payload: Any) -> Bytes:
    if isinstance(payload, str):
        return Bytes(payload.encode())
    if isinstance(payload, bytes | bytearray | memoryview):
        return Bytes(payload)
    raise TypeError(f"a payload is bytes or str, not {type(payload).__name__}")


@dataclass(frozen=True)
class MemorySample:
    key_expr: str
    payload: Bytes
    kind: Any  # a SampleKind
    attachment: Bytes | None = None


@dataclass(frozen=True)
class MemoryReplyError:
    payload: Bytes


@dataclass(frozen=True)
class MemoryReply:
    ok: MemorySample | None = None
    err: MemoryReplyError | None = None


class _Channel:
    """What a fifo() handler becomes here: drained with try_recv()/recv(), or iterated until closed."""

    def __init__(self, closed_says: str = "Undeclared subscriber"):
        # samples, queries or replies: Any, as one _Entity stands for Receiver[Sample] and Receiver[Query]
        self._items: deque[Any] = deque()
        self._ready = threading.Condition()
        self._closed, self._closed_says = False, closed_says

    def send(self, item: Any) -> None:
        with self._ready:
            if not self._closed:
                self._items.append(item)
                self._ready.notify_all()

    def close(self) -> None:
        with self._ready:
            self._closed = True
            self._ready.notify_all()

    def _take(self, block: bool) -> Any:
        with self._ready:
            if block:
                self._ready.wait_for(lambda: self._items or self._closed)
            if self._items:
                return self._items.popleft()
            if self._closed:
                raise ZError(self._closed_says)
            return None

    def try_recv(self) -> Any:
        return self._take(False)

    def recv(self) -> Any:
        return self._take(True)

    def __iter__(self) -> Iterator[Any]:
        while True:
            try:
                yield self._take(True)
            except ZError:  # closed
                return


def _deliver(to: Callable[[Any], Any], item: Any) -> None:
    try:
        to(item)
    except Exception:  # as Zenoh does: a callback's error is told, and the sender never sees it
        traceback.print_exc(file=sys.stderr)


# -- the network and its sessions ------------------------------------------------------------------------
class MemoryNetwork:
    """The sessions that hear one another: what one session of it declares, the others meet."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.subscribers: list[_Entity] = []
        self.queryables: list[_Entity] = []
        self.watchers: list[_Entity] = []  # liveliness subscribers
        self.tokens: list[_Token] = []

    def session(self) -> MemoryBus:
        return MemoryBus(self)

    def meeting(self, entities: list[_Declared], key: str) -> list[_Declared]:
        with self.lock:
            return [e for e in entities if intersects(e.key_expr, key)]


class MemoryBus:
    """One session on a :class:`MemoryNetwork`: a :class:`~experiment.wire.bus.Bus`."""

    def __init__(self, net: MemoryNetwork):
        self.net, self._closed = net, False
        self._declared: list[_Entity | _Token] = []

    def __enter__(self) -> MemoryBus:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _open(self) -> MemoryNetwork:
        if self._closed:
            raise ZError("session closed")
        return self.net

    def _declare(self, entity: _Declared, where: list[_Declared]) -> _Declared:
        with self._open().lock:
            where.append(entity)
            self._declared.append(entity)
        return entity

    def declare_publisher(self, key_expr: str, **qos: Any) -> MemoryPublisher:
        self._open()
        return MemoryPublisher(self, check_key(str(key_expr)))

    def declare_subscriber(self, key_expr: str, handler: Any = None) -> _Entity:
        return self._declare(_Entity(self, key_expr, handler, "Undeclared subscriber"), self.net.subscribers)

    def declare_queryable(self, key_expr: str, handler: Any = None) -> _Entity:
        return self._declare(_Entity(self, key_expr, handler, "Undeclared queryable"), self.net.queryables)

    def put(self, key_expr: str, payload: Any, *, attachment: Any = None, **qos: Any) -> None:
        key = check_key(str(key_expr))
        sample = MemorySample(key, _bytes(payload), SampleKind.PUT, None if attachment is None else _bytes(attachment))
        for sub in self._open().meeting(self.net.subscribers, key):
            sub.hear(sample)

    def get(
        self, selector: str, handler: Any = None, *, payload: Any = None, timeout: float | None = None, **how: Any
    ) -> Any:
        """The replies to a query sent to every queryable whose key meets ``selector``: with no
        ``handler``, a channel iterated until every query was dropped or ``timeout`` passed;
        with one, None, and the replies go to it as they come."""
        key = check_key(str(selector).split("?", 1)[0])
        queryables = self._open().meeting(self.net.queryables, key)
        channel = None if callable(handler) else _Channel("the get's replies are all in")
        asked = _Get(handler if channel is None else channel.send, channel, len(queryables), timeout)
        body = None if payload is None else _bytes(payload)
        for q in queryables:
            q.hear(MemoryQuery(key, body, asked))
        return channel

    def liveliness(self) -> MemoryLiveliness:
        return MemoryLiveliness(self)

    def close(self) -> None:
        """Undeclare everything this session declared (its tokens are withdrawn); then nothing more."""
        if self._closed:
            return
        for thing in list(reversed(self._declared)):
            thing.undeclare()
        self._closed = True

    def forget(self, thing: _Declared, where: list[_Declared]) -> bool:
        """Undeclared: whether it was still declared."""
        with self.net.lock:
            if thing not in where:
                return False
            where.remove(thing)
            self._declared.remove(thing)
            return True


class _Entity:
    """A subscriber, queryable or liveliness subscriber: its key, and what it hears, to a
    callback or a channel (a fifo() handler, or none)."""

    def __init__(self, session: MemoryBus, key_expr: str, handler: Any, undeclared: str):
        self.session, self.key_expr = session, check_key(str(key_expr))
        if isinstance(handler, tuple):
            raise TypeError("a (callback, handler) pair is not part of the rig's bus")
        self._channel = None if callable(handler) else _Channel(undeclared)
        self._to = handler if self._channel is None else self._channel.send

    def hear(self, item: Any) -> None:
        _deliver(self._to, item)

    def _receiving(self) -> _Channel:
        if self._channel is None:
            raise ZError("declared with a callback: nothing to receive")
        return self._channel

    def try_recv(self) -> Any:
        return self._receiving().try_recv()

    def recv(self) -> Any:
        return self._receiving().recv()

    def __iter__(self) -> Iterator[Any]:
        return iter(self._receiving())

    def undeclare(self) -> None:
        net = self.session.net
        for where in (net.subscribers, net.queryables, net.watchers):
            if self in where:
                self.session.forget(self, where)
        if self._channel is not None:
            self._channel.close()


class MemoryPublisher:
    def __init__(self, session: MemoryBus, key_expr: str):
        self.session, self.key_expr, self._live = session, key_expr, True

    def put(self, payload: Any, *, attachment: Any = None) -> None:
        if not self._live:
            raise ZError("Undeclared publisher")
        self.session.put(self.key_expr, payload, attachment=attachment)

    @property
    def matching_status(self) -> Matching:
        return Matching(bool(self.session.net.meeting(self.session.net.subscribers, self.key_expr)))

    def undeclare(self) -> None:
        self._live = False


@dataclass(frozen=True)
class Matching:
    matching: bool  # a subscriber hears the publisher


class _Get:
    """One get(): its replies go out until every query it sent is dropped, or its timeout passes
    (then an error reply, "Timeout", if a query was left unanswered)."""

    def __init__(self, to: Callable[[Any], Any], channel: _Channel | None, queries: int, timeout: float | None):
        self._to, self._channel, self._pending = to, channel, queries
        self._lock, self._over = threading.RLock(), False
        self._timer = threading.Timer(DEFAULT_TIMEOUT if timeout is None else timeout, self._expire)
        self._timer.daemon = True
        if queries:
            self._timer.start()
        else:
            self._finish()

    def reply(self, reply: MemoryReply) -> None:
        with self._lock:  # held while delivering: no reply after the end
            if not self._over:
                _deliver(self._to, reply)

    def dropped(self) -> None:
        with self._lock:
            self._pending -= 1
            if self._pending == 0 and not self._over:
                self._finish()

    def _expire(self) -> None:
        with self._lock:
            if not self._over:
                _deliver(self._to, MemoryReply(err=MemoryReplyError(Bytes(b"Timeout"))))
                self._finish()

    def _finish(self) -> None:
        self._over = True
        self._timer.cancel()
        if self._channel is not None:
            self._channel.close()


class MemoryQuery:
    """A query as a queryable receives it; dropped (explicitly, or when no one holds it any more)
    it is answered, and the get ends once all its queries are."""

    def __init__(self, key_expr: str, payload: Bytes | None, asked: _Get):
        self.key_expr = self.selector = key_expr
        self.payload, self._asked, self._dropped = payload, asked, False

    def reply(self, key_expr: Any, payload: Any, *, attachment: Any = None, **_qos: Any) -> None:
        key = check_key(str(key_expr))
        if not intersects(key, self.key_expr):
            raise ZError(f"Attempted to reply on `{key}`, which does not intersect with query `{self.key_expr}`")
        tag = None if attachment is None else _bytes(attachment)
        self._asked.reply(MemoryReply(ok=MemorySample(key, _bytes(payload), SampleKind.PUT, tag)))

    def drop(self) -> None:
        if not self._dropped:
            self._dropped = True
            self._asked.dropped()

    def __del__(self) -> None:
        self.drop()


@dataclass(frozen=True)
class MemoryLiveliness:
    session: MemoryBus

    def declare_token(self, key_expr: str) -> _Token:
        token = _Token(self.session, check_key(str(key_expr)))
        net = self.session.net
        with self.session._open().lock:
            self.session._declare(token, net.tokens)
            watchers = net.meeting(net.watchers, token.key_expr)
        for w in watchers:
            w.hear(MemorySample(token.key_expr, Bytes(), SampleKind.PUT))
        return token

    def declare_subscriber(self, key_expr: str, handler: Any = None, *, history: bool | None = None) -> _Entity:
        """Hears a PUT for each token declared (those declared before it, with ``history``), a DELETE
        for each withdrawn."""
        net = self.session.net
        with self.session._open().lock:  # no token declared between the history and the subscription
            watcher = _Entity(self.session, key_expr, handler, "Undeclared subscriber")
            for token in net.meeting(net.tokens, watcher.key_expr) if history else ():
                watcher.hear(MemorySample(token.key_expr, Bytes(), SampleKind.PUT))
            return self.session._declare(watcher, net.watchers)


@dataclass(eq=False)
class _Token:
    session: MemoryBus
    key_expr: str

    def undeclare(self) -> None:
        net = self.session.net
        with net.lock:
            if not self.session.forget(self, net.tokens):
                return
            watchers = net.meeting(net.watchers, self.key_expr)
        for w in watchers:
            w.hear(MemorySample(self.key_expr, Bytes(), SampleKind.DELETE))


if TYPE_CHECKING:

    def _is_a_bus(s: MemoryBus) -> Bus:  # mypy checks that a MemoryBus is one
        return s
