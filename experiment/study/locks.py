"""Locks between processes of one data directory: one session per participant at a time,
and one participant created at a time (so that counterbalancing indices are never shared).

``flock`` locks belong to the open file: the operating system drops them when the
holding process ends, however it ends (``kill -9`` included), so a crashed session
never leaves a stale lock behind.
"""

from __future__ import annotations

import fcntl
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

SESSION_LOCK = "session.lock"  # in the participant's folder, naming the holder


class Busy(RuntimeError):
    """Another process holds the lock."""


@contextmanager
def exclusive(path: Path, what: str, wait: float = 0.0) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (a file, created if missing, or a directory) while
    the block runs.

    Without ``wait`` a held lock raises :class:`Busy` at once, naming the holder; with
    it, the lock is awaited up to ``wait`` seconds."""
    directory = Path(path).is_dir()
    fd = os.open(path, os.O_RDONLY) if directory else os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + wait
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    holder = "" if directory else os.pread(fd, 200, 0).decode(errors="replace").strip()
                    raise Busy(f"{what} ({holder or 'held by another process'})") from None
                time.sleep(0.01)
        if directory:
            yield
            return
        os.ftruncate(fd, 0)
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        os.pwrite(fd, f"held by process {os.getpid()} on {socket.gethostname()} since {stamp}\n".encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # releases the lock


def session_lock(data: Path, pid: str):
    """One session of participant ``pid`` at a time: a second ``run`` is refused."""
    return exclusive(
        Path(data) / pid / SESSION_LOCK,
        f"participant '{pid}' is already in a session; only one session per participant runs at a time",
    )


def create_lock(data: Path):
    """Participants are created one at a time, so each gets an index of its own (the lock
    is on the data directory itself: no file is left in it)."""
    Path(data).mkdir(parents=True, exist_ok=True)
    return exclusive(Path(data), f"participants are being created in {data}", wait=60.0)
