"""Zenoh: configuration (loopback only by default), key expressions, sessions.

The only module that imports zenoh. The loop node is the hub: a peer listening
on ``tcp/127.0.0.1:7447``; every other node (simulated participants, device
bridges, the session manager, views) connects to it as a client, so samples are
routed through the hub without scouting. For a lab spread over machines, give
the hub ``--listen tcp/0.0.0.0:7447`` and the others ``--connect tcp/HOST:7447``,
or run ``--mode router`` nodes: only endpoints change.
"""

from __future__ import annotations

import json
import socket
import sys
import time
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import zenoh

from .messages import decode_json, encode_json

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
MODES = ("peer", "client", "router")


@dataclass(frozen=True)
class Keys:
    """The key expressions of one rig (ARCHITECTURE, wire conventions)."""

    rig: str = "lab"

    def tracker(self, device: str = "*") -> str:
        return f"hil/{self.rig}/tracker/{device}"

    def joystick(self, device: str = "*") -> str:
        return f"hil/{self.rig}/joystick/{device}"

    @property
    def vehicle(self) -> str:
        return f"hil/{self.rig}/vehicle"

    @property
    def trial_control(self) -> str:
        return f"hil/{self.rig}/trial/control"

    @property
    def trial_events(self) -> str:
        return f"hil/{self.rig}/trial/events"

    @property
    def trial_ticks(self) -> str:
        return f"hil/{self.rig}/trial/ticks"

    def health(self, node: str = "*") -> str:
        return f"hil/{self.rig}/health/{node}"


@dataclass(frozen=True)
class Endpoints:
    """Where a node listens and what it connects to, and as what."""

    mode: str = "client"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    extra: dict = field(default_factory=dict)

    @staticmethod
    def hub(listen: Sequence[str] = (), connect: Sequence[str] = (), mode: str = "peer") -> Endpoints:
        return Endpoints(mode, tuple(listen) or (DEFAULT_ENDPOINT,), tuple(connect))

    @staticmethod
    def node(connect: Sequence[str] = (), listen: Sequence[str] = (), mode: str = "client") -> Endpoints:
        return Endpoints(mode, tuple(listen), tuple(connect) or (DEFAULT_ENDPOINT,))

    @staticmethod
    def from_flags(args, hub: bool) -> Endpoints:
        """From a command's --listen/--connect/--mode flags."""
        mode = args.mode or ("peer" if hub else "client")
        if hub:
            return Endpoints.hub(args.listen or (), args.connect or (), mode)
        return Endpoints.node(args.connect or (), args.listen or (), mode)

    def exposed(self) -> list[str]:
        """Listen endpoints that reach beyond this machine (worth a warning)."""
        return [e for e in self.listen if not any(h in e for h in ("127.0.0.1", "localhost", "[::1]"))]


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
        **ep.extra,
    }
    return zenoh.Config.from_json5(json.dumps(conf))


@contextmanager
def session(ep: Endpoints, wait: float = 10.0, say=None):
    """An open Zenoh session, closed on exit; a client waits up to ``wait`` seconds
    for the hub to appear (start order of the nodes does not matter)."""
    say = say or (lambda msg: print(msg, file=sys.stderr))
    for e in ep.exposed():
        say(f"warning: listening on {e}: reachable from other machines")
    deadline = time.monotonic() + wait
    told = False
    while True:
        try:
            s = zenoh.open(zenoh_config(ep))
            break
        except zenoh.ZError as e:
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


def fifo(capacity: int = 1024):
    """A bounded channel handler: drained with ``try_recv()`` by the loop, so no Python
    callback thread touches loop state (and the interpreter exits promptly)."""
    return zenoh.handlers.FifoChannel(capacity)


def wait_matching(publisher, timeout: float) -> bool:
    """Wait until a subscriber matches: samples put before are lost."""
    deadline = time.monotonic() + timeout
    while not publisher.matching_status.matching:
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.005)
    return True


def query(s, key: str, payload: bytes, timeout: float = 5.0) -> list[bytes]:
    """A request over a queryable; the payloads of every reply. Sent to every queryable
    and never consolidated: Zenoh's default keeps one reply per key, which may be an
    impostor's."""
    out = []
    replies = s.get(key, payload=payload, timeout=timeout, target=zenoh.QueryTarget.ALL, consolidation=_NONE)
    for reply in replies:
        if reply.ok is not None:
            out.append(reply.ok.payload.to_bytes())
        else:
            out.append(reply.err.payload.to_bytes())
    return out


def free_port() -> int:
    """A free TCP port on loopback (Zenoh cannot report the one it picked for :0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def ask(s, keys: Keys, command: dict, timeout: float = 5.0) -> dict:
    """One request to the loop node's queryable; retried while the node is not yet
    known to this session (a queryable declared moments ago). Two answers mean a second
    node serves the rig's trial control — another loop node, or an impostor — and
    neither is trusted."""
    deadline = time.monotonic() + timeout
    while True:
        replies = query(s, keys.trial_control, encode_json(command), min(1.0, timeout))
        if len(replies) > 1:
            raise ConnectionError(
                f"{len(replies)} nodes answer on {keys.trial_control}: only the rig's loop node may; stop the "
                "other (a second loop node of this rig, or an impostor; a secure lab's access control prevents it)"
            )
        if replies:
            return decode_json(replies[0])
        if time.monotonic() >= deadline:
            raise ConnectionError(f"no reply from the loop node on {keys.trial_control}")
        time.sleep(0.05)


_NONE = zenoh.ConsolidationMode.NONE
CongestionControl = zenoh.CongestionControl
Priority = zenoh.Priority
