"""Opening a store file, and what its failures mean to the person at the terminal.

A damaged store (truncated, zeroed, overwritten) names itself and never blocks the
others; a store on read-only media (an archived copy) is still read; a full disk or an
I/O error says that what was committed before is safe (SQLite's journal)."""

from __future__ import annotations

import atexit
import shutil
import sqlite3
import tempfile
from pathlib import Path

SAFE = "everything committed before is safe in the store"


class StoreError(OSError):
    """A store that cannot be used; the message names it, says why and what to do."""


class DamagedStore(StoreError):
    """A file that is not (or no longer) a readable store."""


def damaged(path: Path, why: object) -> DamagedStore:
    return DamagedStore(
        f"{path}: not a readable store ({why}); no other store is affected — "
        f"restore it from a backup, or try `sqlite3 {path} .recover`"
    )


def store_error(path: Path, e: sqlite3.Error) -> StoreError:
    """The plain-words error for a failure of SQLite on ``path``."""
    msg = str(e)
    if any(w in msg for w in ("malformed", "not a database", "corrupt", "no such table", "no such column")):
        return damaged(path, msg)
    if "full" in msg:
        return StoreError(f"{path}: the disk is full ({msg}); {SAFE} — free space and run the same command again")
    if "I/O" in msg:
        return StoreError(f"{path}: the disk failed to read or write ({msg}); {SAFE} — check the disk, then resume")
    if "locked" in msg or "busy" in msg:
        return StoreError(f"{path}: held by another process too long ({msg}); {SAFE} — try again")
    if "readonly" in msg or ("unable to open" in msg and path.exists()):
        return StoreError(
            f"{path}: cannot write here: the store or its folder is read-only ({msg}); it can still be listed, "
            "exported and analysed — copy it to a writable place to run or change it"
        )
    return damaged(path, msg)


def connect(path: Path, readonly: bool = False) -> sqlite3.Connection:
    """A connection in WAL mode with a busy timeout (the loop's recorder and the session
    write the same file from different processes); read-only, it also opens a store on
    read-only media, where SQLite cannot make its shared-memory file."""
    try:
        if not readonly:
            con = sqlite3.connect(path, timeout=10.0)
            con.execute("PRAGMA journal_mode=WAL")
            con.execute("PRAGMA synchronous=NORMAL")  # survives an application crash; FULL only adds power loss
        else:
            con = _open_readonly(Path(path))
        con.execute("PRAGMA busy_timeout=10000")
        con.execute("SELECT count(*) FROM sqlite_master").fetchone()  # reads the header: garbage fails here
        return con
    except sqlite3.Error as e:
        raise store_error(Path(path), e) from e


def _open_readonly(path: Path) -> sqlite3.Connection:
    try:
        con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=10.0)
        con.execute("SELECT count(*) FROM sqlite_master").fetchone()
        return con
    except sqlite3.OperationalError as e:
        if "unable to open" not in str(e) and "readonly" not in str(e):
            raise
    wal = path.with_name(path.name + "-wal")
    if wal.exists() and wal.stat().st_size > 0:  # commits still in the journal: read them from a copy
        tmp = tempfile.mkdtemp(prefix="store-copy-")
        atexit.register(shutil.rmtree, tmp, True)
        copy = Path(tmp) / path.name
        shutil.copy2(path, copy)
        shutil.copy2(wal, copy.with_name(copy.name + "-wal"))
        return sqlite3.connect(f"{copy.as_uri()}?mode=ro", uri=True, timeout=10.0)
    return sqlite3.connect(f"{path.resolve().as_uri()}?immutable=1", uri=True)  # nothing changes it: no locks
