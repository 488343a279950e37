"""The participant store: one SQLite file per participant, in WAL mode, so that every
commit survives a crash of any process at any instant (SQLite's journal, not ours).

Tables: ``meta`` (participant record, protocol and its hash, plan), ``color_key``
(kept apart from the plan), ``trials`` (status and metrics of each attempt),
``ticks`` (every tick of every trial: inputs as consumed, state, decision, timing),
``events`` and ``answers``. Writes are small transactions; a reader never sees a
half-written trial because a trial's status changes only after its ticks are in.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .loop import TickRecord
from .messages import json_safe

SCHEMA_VERSION = 1
TICK_FIELDS = TickRecord._fields
_TICK_TYPES = {"tick": "INTEGER", "zone": "INTEGER", "iterations": "INTEGER", "fallback": "INTEGER",
               "decided": "INTEGER", "status": "TEXT", "stale": "TEXT"}

SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS color_key (color TEXT PRIMARY KEY, algorithm TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
    trial_id TEXT PRIMARY KEY, idx INTEGER NOT NULL, attempt INTEGER NOT NULL, block INTEGER NOT NULL,
    scenario TEXT NOT NULL, color TEXT NOT NULL, status TEXT NOT NULL, started_at REAL, ended_at REAL,
    end_reason TEXT, T_end REAL, TTC_avg REAL, DST_avg REAL, flags TEXT NOT NULL DEFAULT '[]',
    ticks INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS ticks (
    trial_id TEXT NOT NULL, {", ".join(f"{f} {_TICK_TYPES.get(f, 'REAL')}" for f in TICK_FIELDS)},
    PRIMARY KEY (trial_id, tick)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY, trial_id TEXT, t REAL, wall REAL NOT NULL, event TEXT NOT NULL, data TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS answers (
    questionnaire TEXT NOT NULL, block INTEGER NOT NULL, item TEXT NOT NULL, color TEXT NOT NULL,
    value TEXT NOT NULL, answered_at REAL NOT NULL, PRIMARY KEY (questionnaire, block, item, color));
"""


def connect(path: Path, readonly: bool = False) -> sqlite3.Connection:
    """A connection in WAL mode with a busy timeout (the loop's recorder and the session
    write the same file from different processes)."""
    if readonly:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=10.0)
    else:
        con = sqlite3.connect(path, timeout=10.0)
        con.execute("PRAGMA journal_mode=WAL")
        con.execute("PRAGMA synchronous=NORMAL")  # survives an application crash; FULL only adds power loss
    con.execute("PRAGMA busy_timeout=10000")
    return con


class Store:
    """One participant's store file."""

    def __init__(self, path: Path, create: bool = False):
        self.path = Path(path)
        if not create and not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such store")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.con = connect(self.path)
        with self.con:
            self.con.executescript(SCHEMA)
            self.con.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))

    def close(self) -> None:
        self.con.close()

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- meta --------------------------------------------------------------------------
    def set_meta(self, key: str, value: Any) -> None:
        with self.con:
            self.con.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(json_safe(value))))

    def meta(self, key: str, default: Any = None) -> Any:
        row = self.con.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return json.loads(row[0]) if row else default

    # -- ticks and events (written by the recorder) --------------------------------------
    def add_ticks(self, trial_id: str, fields: Sequence[str], rows: Iterable[Sequence[Any]]) -> int:
        """Insert tick rows (a batch from the loop); a repeated batch is ignored."""
        fields = list(fields)
        unknown = [f for f in fields if f not in TICK_FIELDS]
        if unknown:
            raise ValueError(f"unknown tick field '{unknown[0]}'")
        cols = ", ".join(["trial_id", *fields])
        marks = ", ".join("?" * (len(fields) + 1))
        rows = [(trial_id, *r) for r in rows]
        with self.con:
            self.con.executemany(f"INSERT OR IGNORE INTO ticks ({cols}) VALUES ({marks})", rows)
        return len(rows)

    def add_event(self, event: str, trial_id: str | None = None, t: float | None = None, **data) -> None:
        with self.con:
            self.con.execute("INSERT INTO events (trial_id, t, wall, event, data) VALUES (?, ?, ?, ?, ?)",
                             (trial_id, t, time.time(), event, json.dumps(json_safe(data))))

    def events(self, trial_id: str | None = None) -> list[dict]:
        q = "SELECT trial_id, t, wall, event, data FROM events"
        args: tuple = ()
        if trial_id is not None:
            q, args = q + " WHERE trial_id = ?", (trial_id,)
        return [{"trial_id": r[0], "t": r[1], "wall": r[2], "event": r[3], **json.loads(r[4])}
                for r in self.con.execute(q + " ORDER BY id", args)]

    def ticks(self, trial_id: str) -> list[TickRecord]:
        rows = self.con.execute(f"SELECT {', '.join(TICK_FIELDS)} FROM ticks WHERE trial_id = ? ORDER BY tick",
                                (trial_id,)).fetchall()
        return [TickRecord(*_tick_types(r)) for r in rows]


def _tick_types(row: Sequence[Any]) -> tuple:
    """SQLite gives back 0/1 for booleans and None for NaN: restore the record's types."""
    out = []
    for f, v in zip(TICK_FIELDS, row):
        if f in ("fallback", "decided"):
            out.append(bool(v))
        elif v is None and _TICK_TYPES.get(f, "REAL") == "REAL":
            out.append(float("nan"))
        else:
            out.append(v)
    return tuple(out)
