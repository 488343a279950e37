"""The participant store: one SQLite file per participant, in WAL mode, so that every
commit survives a crash of any process at any instant (SQLite's journal, not ours).

Tables: ``meta`` (participant record, protocol and its hash, plan), ``color_key``
(kept apart from the plan), ``requests`` (each attempt's start request, which names
its algorithm: kept apart like the key, for replay), ``trials`` (status and metrics of each attempt),
``ticks`` (every tick of every trial: inputs as consumed, state, decision, timing), for a trial
of several pedestrians ``companion_ticks`` (the others' states and inputs), ``events`` and
``answers``. Writes are small transactions; a reader never sees a half-written trial because a
trial's status changes only after its ticks are in.
"""

from __future__ import annotations

import json
import math
import re
import sqlite3
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, TypedDict, cast

from ..core.group import CompanionTick
from ..core.loop import TickRecord
from ..wire.messages import json_safe
from .storefile import DamagedStore, StoreError, connect, damaged, store_error

SCHEMA_VERSION = 1
STORE_FILE = "store.sqlite"
DEMOGRAPHICS_FILE = "demographics.json"  # kept apart from the data, never exported with it
ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}\Z")
STATUSES = ("planned", "running", "complete", "aborted", "invalid")
TICK_FIELDS = TickRecord._fields
_TICK_TYPES = {
    "tick": "INTEGER",
    "zone": "INTEGER",
    "iterations": "INTEGER",
    "fallback": "INTEGER",
    "decided": "INTEGER",
    "status": "TEXT",
    "stale": "TEXT",
    "ehmi": "INTEGER",
}
_TICK_DEFAULTS = {"ehmi": 0}  # fields added after schema 1: what older stores hold
COMPANION_FIELDS = CompanionTick._fields
_COMPANION_TYPES = {"tick": "INTEGER", "pedestrian": "INTEGER", "zone": "INTEGER"}

SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS color_key (color TEXT PRIMARY KEY, algorithm TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS requests (trial_id TEXT PRIMARY KEY, request TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
    trial_id TEXT PRIMARY KEY, idx INTEGER NOT NULL, attempt INTEGER NOT NULL, block INTEGER NOT NULL,
    scenario TEXT NOT NULL, color TEXT NOT NULL, run_order REAL NOT NULL, status TEXT NOT NULL,
    started_at REAL, ended_at REAL, end_reason TEXT, T_end REAL, TTC_avg REAL, DST_avg REAL,
    flags TEXT NOT NULL DEFAULT '[]', ticks INTEGER NOT NULL DEFAULT 0, UNIQUE (idx, attempt));
CREATE TABLE IF NOT EXISTS ticks (
    trial_id TEXT NOT NULL, {", ".join(f"{f} {_TICK_TYPES.get(f, 'REAL')}" for f in TICK_FIELDS)},
    PRIMARY KEY (trial_id, tick)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS companion_ticks (
    trial_id TEXT NOT NULL, {", ".join(f"{f} {_COMPANION_TYPES.get(f, 'REAL')}" for f in COMPANION_FIELDS)},
    PRIMARY KEY (trial_id, tick, pedestrian)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY, trial_id TEXT, t REAL, wall REAL NOT NULL, event TEXT NOT NULL, data TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS answers (
    questionnaire TEXT NOT NULL, block INTEGER NOT NULL, item TEXT NOT NULL, color TEXT NOT NULL,
    value TEXT NOT NULL, answered_at REAL NOT NULL, PRIMARY KEY (questionnaire, block, item, color));
"""


class TrialRow(TypedDict):
    """One attempt of a trial as ``Store.trials`` gives it: a row of the trials table, its flags decoded."""

    trial_id: str
    idx: int
    attempt: int
    block: int
    scenario: str
    color: str
    run_order: float
    status: str  # one of STATUSES
    started_at: float | None
    ended_at: float | None
    end_reason: str | None
    T_end: float | None
    TTC_avg: float | None
    DST_avg: float | None
    flags: list[str]
    ticks: int


# every store has these; a missing one is damage (older stores lack the LATER ones)
LATER = ("requests", "companion_ticks")
TABLES = tuple(t for t in re.findall(r"CREATE TABLE IF NOT EXISTS (\w+)", SCHEMA) if t not in LATER)


class Store:
    """One participant's store file."""

    def __init__(self, path: Path, create: bool = False, readonly: bool = False):
        self.path = Path(path)
        if not create and not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such store")
        if readonly:  # readers (export, analysis, listings) never write, so archived copies work too
            self.con = connect(self.path, readonly=True)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.con = connect(self.path)
        try:
            tables = {r[0] for r in self.con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if tables and "meta" not in tables:  # someone else's database: never add our tables to it
                raise damaged(self.path, f"an SQLite database, but not a store: tables {', '.join(sorted(tables))}")
            if not tables and not (create and not readonly):
                raise damaged(self.path, "empty: no tables")
            missing = [t for t in TABLES if t not in tables]
            if tables and missing:  # never recreated empty: that would hide what was lost
                raise damaged(self.path, f"its table{'s' * (len(missing) > 1)} {', '.join(missing)} missing")
            if not readonly:
                with self.con:
                    self.con.executescript(SCHEMA)
                    self.con.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
                    self._add_tick_columns()
            self._tick_columns = {r[1] for r in self.con.execute("PRAGMA table_info(ticks)")}
            self._companions = bool(self.con.execute("PRAGMA table_info(companion_ticks)").fetchall())
        except sqlite3.Error as e:
            self.con.close()
            raise store_error(self.path, e) from e
        except DamagedStore:
            self.con.close()
            raise

    def _add_tick_columns(self) -> None:
        """A store made before a tick field existed gets its column, holding the field's default."""
        have = {r[1] for r in self.con.execute("PRAGMA table_info(ticks)")}
        for f in TICK_FIELDS:
            if f not in have:
                kind = _TICK_TYPES.get(f, "REAL")
                self.con.execute(f"ALTER TABLE ticks ADD COLUMN {f} {kind} DEFAULT {_TICK_DEFAULTS.get(f, 'NULL')}")

    def close(self) -> None:
        self.con.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, kind, e, tb) -> None:
        self.close()
        if isinstance(e, sqlite3.Error) and not isinstance(e, sqlite3.IntegrityError):
            raise store_error(self.path, e) from e  # damage or a full disk found mid-way: say which store

    def _json(self, text: str, what: str) -> Any:
        """A stored JSON text; one that does not parse makes the store damaged, named."""
        try:
            return json.loads(text)
        except (TypeError, ValueError) as e:
            raise damaged(self.path, f"{what} is not JSON ({e})") from e

    # -- meta --------------------------------------------------------------------------
    def set_meta(self, key: str, value: Any) -> None:
        with self.con:
            self.con.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(json_safe(value))))

    def meta(self, key: str, default: Any = None) -> Any:
        row = self.con.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return self._json(row[0], f"meta {key!r}") if row else default

    # -- trials ------------------------------------------------------------------------
    def trials(self) -> list[TrialRow]:
        """Every attempt of every trial, in session order."""
        cur = self.con.execute("SELECT * FROM trials ORDER BY run_order, attempt")
        cols = [d[0] for d in cur.description]
        flags = cols.index("flags")
        rows = [{**dict(zip(cols, r)), "flags": self._json(r[flags], f"trial {r[0]}'s flags")} for r in cur]
        return cast(list[TrialRow], rows)

    def new_trial_id(self, idx: int, attempt: int) -> str:
        """The id of a new attempt: numbered as the store's first trials were (stores made
        before trial numbers began at 1 keep their 0-based ids, so one store never mixes both)."""
        pid, first = self.meta("participant")["id"], self.meta("first_trial_number", 0)
        return trial_id(pid, idx, attempt, first)

    def trial(self, trial_id: str) -> TrialRow:
        for t in self.trials():
            if t["trial_id"] == trial_id:
                return t
        raise KeyError(trial_id)

    def add_trial(
        self, trial_id: str, idx: int, attempt: int, block: int, scenario: str, color: str, run_order: float
    ) -> None:
        with self.con:
            self.con.execute(
                "INSERT INTO trials (trial_id, idx, attempt, block, scenario, color, run_order, status)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, 'planned')",
                (trial_id, idx, attempt, block, scenario, color, run_order),
            )

    def set_trial(self, trial_id: str, status: str, **fields) -> None:
        """Change a trial's status (and its metrics, end reason, flags ...) in one commit."""
        if status not in STATUSES:
            raise ValueError(f"status {status!r}; allowed: {', '.join(STATUSES)}")
        if "flags" in fields:
            fields["flags"] = json.dumps(list(fields["flags"]))
        sets = ", ".join(["status = ?", *(f"{k} = ?" for k in fields)])
        with self.con:
            n = self.con.execute(
                f"UPDATE trials SET {sets} WHERE trial_id = ?", (status, *json_safe(list(fields.values())), trial_id)
            ).rowcount
        if n != 1:
            raise KeyError(trial_id)

    # -- answers -------------------------------------------------------------------------
    def add_answer(self, questionnaire: str, block: int, item: str, color: str, value: Any) -> None:
        """Commit one answer the moment it is given; a second answer to the same item is refused."""
        with self.con:
            self.con.execute(
                "INSERT INTO answers VALUES (?, ?, ?, ?, ?, ?)",
                (questionnaire, block, item, color, json.dumps(value), time.time()),
            )

    def answers(self) -> list[dict]:
        cur = self.con.execute(
            "SELECT questionnaire, block, item, color, value, answered_at FROM answers ORDER BY answered_at"
        )
        return [
            {
                "questionnaire": r[0],
                "block": r[1],
                "item": r[2],
                "color": r[3],
                "value": self._json(r[4], f"answer {r[2]}:{r[3]} of {r[0]}"),
                "answered_at": r[5],
            }
            for r in cur
        ]

    def set_exclusion(self, reason: str | None) -> None:
        """Exclude the participant from the subjective analysis, with the reason (None: undo)."""
        if reason is None:
            self.set_meta("exclusion", None)
            self.add_event("exclusion_removed")
            return
        if not reason.strip():
            raise ValueError("an exclusion needs a reason (it is recorded with the data)")
        self.set_meta("exclusion", {"subjective": True, "reason": reason.strip()})
        self.add_event("excluded", reason=reason.strip())

    def color_key(self) -> dict[str, str]:
        return dict(self.con.execute("SELECT color, algorithm FROM color_key").fetchall())

    def set_request(self, trial_id: str, request: dict) -> None:
        """Keep the start request a trial ran with (its algorithm, parameters, geometry, timing)."""
        with self.con:
            self.con.execute(
                "INSERT OR REPLACE INTO requests VALUES (?, ?)", (trial_id, json.dumps(json_safe(request)))
            )

    def request(self, trial_id: str) -> dict | None:
        """The start request a trial ran with; None if it was not kept (stores older than replay)."""
        try:
            row = self.con.execute("SELECT request FROM requests WHERE trial_id = ?", (trial_id,)).fetchone()
        except sqlite3.OperationalError:  # an older store opened read-only: no such table
            return None
        return self._json(row[0], f"trial {trial_id}'s request") if row else None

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

    def add_companion_ticks(self, trial_id: str, fields: Sequence[str], rows: Iterable[Sequence[Any]]) -> int:
        """Insert the further pedestrians' rows of a tick batch (a trial of several); repeats are ignored."""
        if list(fields) != list(COMPANION_FIELDS):
            raise ValueError(f"companion tick fields {list(fields)}; expected {list(COMPANION_FIELDS)}")
        marks = ", ".join("?" * (len(COMPANION_FIELDS) + 1))
        rows = [(trial_id, *r) for r in rows]
        with self.con:
            self.con.executemany(f"INSERT OR IGNORE INTO companion_ticks VALUES ({marks})", rows)
        return len(rows)

    def companion_ticks(self, trial_id: str) -> list[CompanionTick]:
        """The further pedestrians' rows of a trial, by tick then pedestrian ([] for one pedestrian)."""
        q = f"SELECT {', '.join(COMPANION_FIELDS)} FROM companion_ticks WHERE trial_id = ? ORDER BY tick, pedestrian"
        rows = self.con.execute(q, (trial_id,)) if self._companions else []
        return [CompanionTick._make(math.nan if v is None else v for v in r) for r in rows]

    def add_event(self, event: str, trial_id: str | None = None, t: float | None = None, **data) -> None:
        with self.con:
            self.con.execute(
                "INSERT INTO events (trial_id, t, wall, event, data) VALUES (?, ?, ?, ?, ?)",
                (trial_id, t, time.time(), event, json.dumps(json_safe(data))),
            )

    def events(self, trial_id: str | None = None) -> list[dict]:
        q = "SELECT trial_id, t, wall, event, data FROM events"
        args: tuple = ()
        if trial_id is not None:
            q, args = q + " WHERE trial_id = ?", (trial_id,)
        return [
            {"trial_id": r[0], "t": r[1], "wall": r[2], "event": r[3], **self._json(r[4], f"event {r[3]}")}
            for r in self.con.execute(q + " ORDER BY id", args)
        ]

    def tick_columns(self) -> str:
        """The SELECT list of every tick field, with defaults for fields an older store lacks."""
        return ", ".join(
            f if f in self._tick_columns else f"{_TICK_DEFAULTS.get(f, 'NULL')} AS {f}" for f in TICK_FIELDS
        )

    def ticks(self, trial_id: str) -> list[TickRecord]:
        rows = self.con.execute(
            f"SELECT {self.tick_columns()} FROM ticks WHERE trial_id = ? ORDER BY tick", (trial_id,)
        ).fetchall()
        return [TickRecord(*_tick_types(r)) for r in rows]


def _tick_types(row: Sequence[Any]) -> tuple:
    """SQLite gives back 0/1 for booleans and None for NaN: restore the record's types."""
    real = [_TICK_TYPES.get(f, "REAL") == "REAL" for f in TICK_FIELDS]
    flags = [f in ("fallback", "decided") for f in TICK_FIELDS]
    return tuple(bool(v) if b else math.nan if v is None and r else v for v, b, r in zip(row, flags, real))


# -- participants -----------------------------------------------------------------------------


def check_id(pid: str) -> str:
    if not isinstance(pid, str) or not ID_PATTERN.match(pid):
        raise ValueError(
            f"participant id {pid!r} is not allowed: use 1-32 letters, digits, '-' or '_', "
            "starting with a letter or digit (no path separators)"
        )
    return pid


def participants(data: Path) -> list[str]:
    """The participant ids in a data directory, in the order they were created."""
    data = Path(data)
    if not data.is_dir():
        return []
    found = [d for d in data.iterdir() if (d / STORE_FILE).is_file() and ID_PATTERN.match(d.name)]

    def index(d: Path) -> int:
        try:
            with Store(d / STORE_FILE, readonly=True) as st:
                return (st.meta("participant") or {}).get("index", 1 << 30)
        except StoreError:  # damaged: listed last, and reported by whoever reads it
            return 1 << 30

    return [d.name for d in sorted(found, key=index)]


def open_participant(data: Path, pid: str, readonly: bool = False) -> Store:
    path = Path(data) / check_id(pid) / STORE_FILE
    if not path.is_file():
        known = participants(data)
        raise FileNotFoundError(f"no participant '{pid}' in {data}" + (f"; known: {', '.join(known)}" if known else ""))
    store = Store(path, readonly=readonly)
    try:
        if (why := _incomplete(store)) is not None:
            raise damaged(path, why)
    except (sqlite3.Error, ValueError) as e:  # ValueError: a record that is not JSON
        store.close()
        raise e if isinstance(e, StoreError) else damaged(path, e) from e
    return store


def _incomplete(store: Store) -> str | None:
    """What a participant's store lacks of what every command reads, or None."""
    p, plan, protocol = store.meta("participant"), store.meta("plan"), store.meta("protocol")
    if not isinstance(p, dict):
        return "it has no participant record"
    if missing := [k for k in ("id", "index", "seed") if k not in p]:
        return f"its participant record has no {', '.join(missing)}"
    if not isinstance(plan, list) or not all(isinstance(t, dict) and set(t) >= PLAN_KEYS for t in plan):
        return f"its meta 'plan' is missing or not a list of trials with {', '.join(sorted(PLAN_KEYS))}"
    if not isinstance(protocol, dict) or not isinstance(protocol.get("text"), str):
        return "its meta 'protocol' is missing or has no text"
    return None


PLAN_KEYS = frozenset({"index", "block", "scenario", "color"})


def trial_id(pid: str, idx: int, attempt: int, first: int = 1) -> str:
    """<participant>-t<trial number, 3 digits>a<attempt>, e.g. P01-t001a1 for plan index 0."""
    return f"{pid}-t{idx + first:03d}a{attempt}"
