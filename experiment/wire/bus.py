"""Zenoh: configuration (loopback only by default), key expressions, sessions.

The only module that imports zenoh. The loop node is the hub: a peer listening
on ``tcp/127.0.0.1:7447``; every other node (simulated participants, device
bridges, the session manager, views) connects to it as a client, so samples are
routed through the hub without scouting. A lab spread over machines uses Zenoh's
mutual TLS and access control (:mod:`experiment.wire.access`): the hub listens on
``tls/0.0.0.0:7447``, the others connect to ``tls/HOST:7447``, each with the lab's
CA and its own certificate, whose common name is its role. Plain TCP beyond
loopback is refused unless ``--insecure`` says otherwise.

:class:`Bus` is the part of a Zenoh session the rig uses and the code relies on; Zenoh's
session is one (mypy checks it), and so is :class:`~experiment.wire.memory.MemoryBus` (unit tests).
"""

from __future__ import annotations

import json
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, overload

import zenoh

from . import access
from .access import Tls
from .messages import decode_json, encode_json

if TYPE_CHECKING:
    import argparse
    from typing import Unpack

    from .access import Secure

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
SECURE_ENDPOINT = f"tls/127.0.0.1:{DEFAULT_PORT}"  # the default with TLS: still loopback until told otherwise
MODES = ("peer", "client", "router")
CongestionControl = zenoh.CongestionControl
Priority = zenoh.Priority
SampleKind = zenoh.SampleKind  # a liveliness sample is a PUT (a token declared) or a DELETE (withdrawn)
ZError = zenoh.ZError
Fifo = zenoh.handlers.FifoChannel  # what fifo() makes; a MemoryBus takes it too
# Fifo[Any]: what a fifo() carries (a Sample, a Query) is said by the declare it is given to

# -- the bus's interface: what the rig uses of a Zenoh session, and nothing more ---------------------
# A key expression given back (a sample's, a query's) is Zenoh's KeyExpr or a str: str() of it is the key.
_T = TypeVar("_T", covariant=True)


class Payload(Protocol):
    def to_bytes(self) -> bytes: ...


class Sample(Protocol):
    @property
    def key_expr(self) -> Any: ...
    @property
    def payload(self) -> Payload: ...
    @property
    def kind(self) -> Any: ...  # a SampleKind
    @property
    def attachment(self) -> Payload | None: ...


class Query(Protocol):
    @property
    def key_expr(self) -> Any: ...
    @property
    def payload(self) -> Payload | None: ...
    def reply(self, key_expr: Any, payload: bytes) -> None: ...
    def drop(self) -> None: ...


class Reply(Protocol):
    @property
    def ok(self) -> Sample | None: ...  # None: Zenoh's own error reply (a queryable that timed out)


class Declared(Protocol):
    """A liveliness token, or a subscriber with a callback."""

    def undeclare(self) -> None: ...


class Receiver(Declared, Protocol[_T]):
    """A subscriber or queryable with a :func:`fifo` channel."""

    def try_recv(self) -> _T | None: ...
    def recv(self) -> _T: ...


class Publisher(Declared, Protocol):
    def put(self, payload: bytes, *, attachment: bytes | None = None) -> None: ...
    @property
    def matching_status(self) -> Any: ...  # .matching: a subscriber hears it (Zenoh's stub says bool: it is not)


class Liveliness(Protocol):
    def declare_token(self, key_expr: str) -> Declared: ...
    def declare_subscriber(
        self, key_expr: str, handler: Fifo[Any], *, history: bool | None = None
    ) -> Receiver[Sample]: ...


class Bus(Protocol):
    """A session on the rig's bus."""

    def declare_publisher(
        self, key_expr: str, *, congestion_control: Any = None, priority: Any = None, express: bool | None = None
    ) -> Publisher: ...
    @overload
    def declare_subscriber(self, key_expr: str, handler: Fifo[Any]) -> Receiver[Sample]: ...
    @overload
    def declare_subscriber(self, key_expr: str, handler: Callable[[Sample], Any]) -> Declared: ...
    def declare_queryable(self, key_expr: str, handler: Fifo[Any]) -> Receiver[Query]: ...
    @overload
    def get(
        self,
        selector: str,
        *,
        payload: Any = None,
        timeout: float | None = None,
        target: Any = None,
        consolidation: Any = None,
    ) -> Iterable[Reply]: ...  # every reply, once all are in or the timeout passed
    @overload
    def get(
        self,
        selector: str,
        handler: Callable[[Reply], Any],
        *,
        payload: Any = None,
        timeout: float | None = None,
        target: Any = None,
        consolidation: Any = None,
    ) -> None: ...  # the replies, to the handler as they come
    def put(
        self, key_expr: str, payload: bytes, *, attachment: bytes | None = None, congestion_control: Any = None
    ) -> None: ...
    def liveliness(self) -> Liveliness: ...
    def close(self) -> None: ...


@dataclass(frozen=True)
class Keys:
    """The key expressions of one rig (ARCHITECTURE, wire conventions)."""

    rig: str = "lab"

    def tracker(self, device: str = "*") -> str:
        return f"hil/{self.rig}/tracker/{device}"

    def joystick(self, device: str = "*") -> str:
        return f"hil/{self.rig}/joystick/{device}"

    def pad(self, device: str = "*") -> str:
        """A gamepad's stick or d-pad, for answering the questionnaires at the wall."""
        return f"hil/{self.rig}/pad/{device}"

    @property
    def vehicle(self) -> str:
        return f"hil/{self.rig}/vehicle"

    @property
    def pedestrians(self) -> str:  # every pedestrian of a trial of several, with each vehicle message
        return f"hil/{self.rig}/pedestrians"

    @property
    def trial_control(self) -> str:
        return f"hil/{self.rig}/trial/control"

    @property
    def trial_events(self) -> str:
        return f"hil/{self.rig}/trial/events"

    @property
    def trial_scene(self) -> str:
        """The running trial's street, as a view draws it, also to one that joins later (never the algorithm)."""
        return f"hil/{self.rig}/trial/scene"

    @property
    def trial_ticks(self) -> str:
        return f"hil/{self.rig}/trial/ticks"

    def health(self, node: str = "*") -> str:
        return f"hil/{self.rig}/health/{node}"

    def ready(self, node: str = "*") -> str:
        """A node's liveliness token once it serves: solvers warm, page answering (WIRE.md, "Readiness")."""
        return f"hil/{self.rig}/ready/{node}"

    @property
    def session_state(self) -> str:
        """What the session is doing, for the views (never the color key)."""
        return f"hil/{self.rig}/session/state"

    @property
    def session_questionnaire(self) -> str:
        """The questionnaire item the participant's page shows."""
        return f"hil/{self.rig}/session/questionnaire"

    @property
    def session_answer(self) -> str:
        """Queryable of the session: an answer from the participant's page, acknowledged once stored."""
        return f"hil/{self.rig}/session/answer"

    @property
    def session_command(self) -> str:
        """Queryable of the session: start, repeat, pause, resume, quit from the experimenter's monitor."""
        return f"hil/{self.rig}/session/command"

    @property
    def session_progress(self) -> str:
        """For the experimenter's monitor only: the trials done so far and the questionnaire's progress."""
        return f"hil/{self.rig}/session/progress"

    @property
    def session_unblinded(self) -> str:
        """The algorithm behind the running trial's color: published only when the experimenter unblinds."""
        return f"hil/{self.rig}/session/unblinded"


@dataclass(frozen=True)
class Endpoints:
    """Where a node listens and what it connects to, and as what."""

    mode: str = "client"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    extra: dict[str, Any] = field(default_factory=dict)  # more of Zenoh's configuration (JSON)
    tls: Tls | None = None  # mutual TLS, and access control where this node listens
    roles: dict[str, dict[str, list[str]]] | None = None  # the lab's roles (None: access.ROLES)
    insecure: bool = False  # plain TCP beyond loopback, knowingly

    @staticmethod
    def hub(
        listen: Sequence[str] = (), connect: Sequence[str] = (), mode: str = "peer", **secure: Unpack[Secure]
    ) -> Endpoints:
        default = SECURE_ENDPOINT if secure.get("tls") else DEFAULT_ENDPOINT
        return Endpoints(mode, tuple(listen) or (default,), tuple(connect), **secure)

    @staticmethod
    def node(
        connect: Sequence[str] = (), listen: Sequence[str] = (), mode: str = "client", **secure: Unpack[Secure]
    ) -> Endpoints:
        default = SECURE_ENDPOINT if secure.get("tls") else DEFAULT_ENDPOINT
        return Endpoints(mode, tuple(listen), tuple(connect) or (default,), **secure)

    @staticmethod
    def from_flags(args: argparse.Namespace, hub: bool) -> Endpoints:
        """From a command's --listen/--connect/--mode, --lab and --tls-* and --insecure flags."""
        mode = args.mode or ("peer" if hub else "client")
        tls, roles = access.load_lab(args.lab) if getattr(args, "lab", None) else (None, None)
        ca, cert, key = (getattr(args, f"tls_{k}", None) for k in ("ca", "cert", "key"))
        if ca or cert or key:
            tls = access.tls_from(ca, cert, key)
        secure: Secure = {"tls": tls, "roles": roles, "insecure": bool(getattr(args, "insecure", False))}
        if hub:
            return Endpoints.hub(args.listen or (), args.connect or (), mode, **secure)
        return Endpoints.node(args.connect or (), args.listen or (), mode, **secure)


def zenoh_config(ep: Endpoints) -> zenoh.Config:
    """Explicit endpoints; multicast and gossip scouting off, so nothing reaches the
    network unless an endpoint says so."""
    if ep.mode not in MODES:
        raise ValueError(f"zenoh mode '{ep.mode}' is not allowed; allowed: {', '.join(MODES)}")
    conf = {
        "mode": ep.mode,
        "listen": {"endpoints": list(ep.listen)},
        "connect": {"endpoints": list(ep.connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    if ep.tls is not None:
        conf["transport"] = access.tls_config(ep.tls, bool(ep.listen), bool(ep.connect))
        if ep.listen:  # where others connect, their certificate's role says what they may do
            conf["access_control"] = access.acl_config(ep.roles or access.ROLES)
    return zenoh.Config.from_json5(json.dumps({**conf, **ep.extra}))


@contextmanager
def session(
    ep: Endpoints,
    wait: float = 10.0,
    say: Callable[[str], object] | None = None,
    give_up: Callable[[], str | None] | None = None,
) -> Iterator[Bus]:
    """An open Zenoh session, closed on exit; a client waits up to ``wait`` seconds
    for the hub to appear (start order of the nodes does not matter), or until
    ``give_up`` says why waiting is vain (the hub's process it started has died)."""
    say = say or (lambda msg: print(msg, file=sys.stderr))
    for warning in access.check_endpoints(ep.listen, ep.connect, ep.tls, ep.insecure):
        say(warning)
    deadline = time.monotonic() + wait
    told = False
    while True:
        try:
            s: Bus = zenoh.open(zenoh_config(ep))
            break
        except zenoh.ZError as e:
            why = give_up() if give_up is not None else None
            if why:
                raise ConnectionError(why) from e
            if time.monotonic() >= deadline:
                raise ConnectionError(f"cannot reach {', '.join(ep.connect) or 'anything'}: {e}") from e
            if not told:
                say(f"waiting for {', '.join(ep.connect)} ...")
                told = True
            time.sleep(0.1)
    try:
        yield s
    finally:
        s.close()


def announce(s: Bus, keys: Keys, node: str) -> Declared:
    """Say on the bus that ``node`` is ready, for as long as this session lives: a liveliness
    token, which Zenoh withdraws when the process ends, however it ends."""
    return s.liveliness().declare_token(keys.ready(node))


def readiness(s: Bus, keys: Keys) -> Receiver[Sample]:
    """A subscriber to the rig's readiness tokens, those declared before it included."""
    return s.liveliness().declare_subscriber(keys.ready("*"), fifo(256), history=True)


def ready_changes(sub: Receiver[Sample]) -> list[tuple[str, bool]]:
    """What a ``readiness`` subscriber heard since last asked: (node, ready) in order."""
    out = []
    while (sample := sub.try_recv()) is not None:
        out.append((str(sample.key_expr).rsplit("/", 1)[-1], sample.kind == SampleKind.PUT))
    return out


def fifo(capacity: int = 1024) -> Fifo[Any]:
    """A bounded channel handler: drained with ``try_recv()`` by the loop, so no Python
    callback thread touches loop state (and the interpreter exits promptly)."""
    return zenoh.handlers.FifoChannel(capacity)


def wait_matching(publisher: Publisher, timeout: float) -> bool:
    """Wait until a subscriber matches: samples put before are lost."""
    deadline = time.monotonic() + timeout
    while not publisher.matching_status.matching:
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.005)
    return True


def query(s: Bus, key: str, payload: bytes, timeout: float = 5.0) -> list[bytes]:
    """A request over a queryable; the payloads of every reply. Sent to every queryable
    and never consolidated: Zenoh's default keeps one reply per key, which may be an
    impostor's. Zenoh's own error replies (a queryable that timed out) are not answers."""
    replies = s.get(key, payload=payload, timeout=timeout, target=zenoh.QueryTarget.ALL, consolidation=_NONE)
    return [reply.ok.payload.to_bytes() for reply in replies if reply.ok is not None]


def free_port() -> int:
    """A free TCP port on loopback (Zenoh cannot report the one it picked for :0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]  # (host, port) of an AF_INET socket
        return port


def request(
    s: Bus, key: str, message: dict[str, Any], timeout: float = 5.0, who: str = "the loop node", hint: str = ""
) -> dict[str, Any]:
    """One JSON request to a queryable and its reply; retried while the queryable is not
    yet known to this session (one declared moments ago). Two answers mean a second
    node serves the key — another node of this rig, or an impostor — and neither is
    trusted."""
    deadline = time.monotonic() + timeout
    while True:
        replies = query(s, key, encode_json(message), min(1.0, timeout))
        if len(replies) > 1:
            raise ConnectionError(
                f"{len(replies)} nodes answer on {key}: only {who} may; stop the other (a second node "
                "of this rig, or an impostor; a secure lab's access control prevents it)"
            )
        if replies:
            return decode_json(replies[0])
        if time.monotonic() >= deadline:
            raise ConnectionError(f"no reply from {who} on {key}: is it running?{hint}")
        time.sleep(0.05)


_NONE = zenoh.ConsolidationMode.NONE


def ask(s: Bus, keys: Keys, command: dict[str, Any], timeout: float = 5.0) -> dict[str, Any]:
    """One request to the loop node's trial control."""
    hint = f" (rig '{keys.rig}'; in a secure lab, only the session's certificate may use trial control)"
    return request(s, keys.trial_control, command, timeout, hint=hint)
