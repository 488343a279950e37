"""How the lab's processes start, say that they are ready, and end.

A process that others wait for announces its readiness on the bus once it serves — the
loop node with its solvers warm, a view with its page answering, a bridge with its device
open, a simulated participant publishing — as a liveliness token on ``hil/<rig>/ready/<node>``
(docs/WIRE.md, "Readiness"). Whoever waits, waits for that token, never for a fixed time:
each process has a limit that scales with what it builds, and a process that dies or
overruns is named with its log file and the last line it wrote.

The processes a session starts die with it, however it ends: each runs in a session of its
own (the terminal's Ctrl-C reaches the session alone, which decides what it means) and asks
the kernel to be killed when its parent dies (``PR_SET_PDEATHSIG``). They hold no data —
the session stores everything — so nothing is lost by that.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the bus is imported where it is used: every command installs the signals, not all need Zenoh
    from ..wire import bus

PARENT_ENV = "HIL_PARENT"  # set for a child process: the pid it must not outlive
PR_SET_PDEATHSIG = 1
READY_BASE = 60.0  # [s] for any process to start and announce itself, on a busy machine
BUILD_TIME = 90.0  # [s] per solver build on top (compiling IAMPDM to C took 6-16 s here, unloaded)
WORD_EVERY = 15.0  # [s] between the words a long wait says


class Terminated(KeyboardInterrupt):
    """SIGTERM: a node ends as after Ctrl-C; a session ends as a whole (Ctrl-C aborts one trial)."""


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise Terminated


def install_signal_handlers() -> None:
    """SIGTERM (a service manager's stop, the parent session's) raises :class:`Terminated`;
    SIGINT raises KeyboardInterrupt even for a node started in the background (which
    inherits it ignored); a child of a session dies with it."""
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    die_with_parent()


def die_with_parent() -> None:
    """In a process a session started: be killed when the session's process dies (by
    SIGKILL too); if it is already gone, end now."""
    parent = os.environ.pop(PARENT_ENV, None)  # popped: this process's own children have their own parent
    if parent is None:
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the session's own shutdown still ends its children
        return
    if os.getppid() != int(parent):  # the parent died before the request was made
        os.kill(os.getpid(), signal.SIGKILL)


def last_line(log: Path | None) -> str:
    """The last non-empty line a process wrote to its log ('' if none)."""
    if log is None:
        return ""
    try:
        with open(log, "rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - 4096))
            lines = [ln.strip() for ln in f.read().decode(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1] if lines else ""


def ready_within(builds: int = 0) -> float:
    """[s] how long a process may take to announce itself, with ``builds`` solver builds to make."""
    return READY_BASE + BUILD_TIME * builds


@dataclass
class Child:
    """A process others wait for: its node name on the bus, what it is in words, its log."""

    node: str
    what: str
    log: Path | None = None
    proc: subprocess.Popen | None = None  # None: a process started elsewhere (``--connect``)
    within: float = READY_BASE  # [s] to be ready, from ``started``
    started: float = field(default_factory=time.monotonic)
    ready: bool = False

    def where(self) -> str:
        """Where to look: its log and the last line it wrote."""
        if self.log is None:
            return ""
        line = last_line(self.log)
        return f"; its log {self.log} ends: “{line}”" if line else f"; its log {self.log} is empty"

    def failure(self) -> str | None:
        """Why waiting for it is vain (it ended), or None."""
        if self.proc is None or self.proc.poll() is None:
            return None
        return f"{self.what} ended (exit {self.proc.returncode}) before it was ready{self.where()}"


class Children:
    """The processes a session (or the demo, or a replay in the views) starts, ended with it."""

    def __init__(self, say: Callable[[str], None] = print):
        self.say = say
        self.started: list[Child] = []

    def start(
        self, node: str, what: str, args: list[str], log: Path, within: float = READY_BASE, env: dict | None = None
    ) -> Child:
        """``experiment ARGS`` in a process of its own, writing to ``log``; ``env`` added to its
        environment (a secret that must not show in ``ps``)."""
        env = {**os.environ, **(env or {}), PARENT_ENV: str(os.getpid())}
        with open(log, "a") as out:  # the child keeps its own descriptor
            proc = subprocess.Popen(
                [sys.executable, "-m", "experiment", *args],
                stdout=out,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
            )
        child = Child(node, what, log, proc, within)
        self.started.append(child)
        return child

    def failure(self) -> str | None:
        """Why the session cannot go on: a child that ended."""
        return next((why for c in self.started if (why := c.failure())), None)

    def wait_ready(
        self, s, keys: bus.Keys, waiting: Iterable[Child], on_ready: Callable[[Child], None] | None = None
    ) -> None:
        """Until every one of ``waiting`` has announced itself on the bus; RuntimeError naming the
        first that ended or overran its limit, with its log's last line."""
        from ..wire import bus

        pending = {c.node: c for c in waiting if not c.ready}
        sub = bus.readiness(s, keys)
        try:
            word = time.monotonic() + WORD_EVERY
            while pending:
                for node, up in bus.ready_changes(sub):
                    if up and node in pending:
                        child = pending.pop(node)
                        child.ready = True
                        if on_ready is not None:
                            on_ready(child)
                now = time.monotonic()
                for c in pending.values():
                    if why := c.failure():
                        raise RuntimeError(why)
                    if now - c.started > c.within:
                        raise RuntimeError(f"{c.what} was not ready after {c.within:.0f} s{c.where()}")
                if pending and now >= word:
                    word = now + WORD_EVERY
                    for c in pending.values():
                        self.say(f"  … waiting for {c.what} ({now - c.started:.0f} s){c.where()}")
                time.sleep(0.05)
        finally:
            sub.undeclare()

    def stop(self, timeout: float = 10.0) -> None:
        """SIGTERM to every child (each ends as after Ctrl-C), then SIGKILL to any still alive."""
        procs = [c.proc for c in self.started if c.proc is not None and c.proc.poll() is None]
        for p in procs:
            p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for p in procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def __enter__(self) -> Children:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
