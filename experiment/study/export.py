"""Tidy tables out of a participant store: trials, ticks, answers, events (CSV or Parquet;
MCAP, one file per trial, in :mod:`experiment.study.export_mcap`).

Blinded (the default), nothing in them names the algorithm behind a color: the ticks'
``status`` is the neutral code of :mod:`experiment.core.blinding` and the fields that
only describe how an algorithm decided are left out (docs/DATA.md). Each file is
written under a temporary name, flushed and renamed into place, so a crash never
leaves a truncated export behind (NOTES: Parquet written in place is)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd

from ..core.blinding import DECISION_FIELDS, neutral_status
from .store import TICK_FIELDS, Store

TRIAL_COLUMNS = [
    "participant",
    "index",
    "attempt",
    "trial_id",
    "block",
    "scenario",
    "color",
    "status",
    "T_end",
    "TTC_avg",
    "DST_avg",
    "end_reason",
    "flags",
    "ticks",
    "started_at",
    "ended_at",
]

UNBLINDED_EVENT_DATA = ("deadline_misses",)  # solver-heavy trials miss more: kept out of blinded events


def tables(store: Store, unblind: bool = False) -> dict[str, pd.DataFrame]:
    pid = store.meta("participant")["id"]
    key = store.color_key() if unblind else {}
    trials = pd.DataFrame(
        [{**t, "participant": pid, "index": t["idx"], "flags": ";".join(t["flags"])} for t in store.trials()],
        columns=[*TRIAL_COLUMNS, "idx", "run_order"],
    )
    trials = trials[TRIAL_COLUMNS]
    if unblind:
        trials.insert(trials.columns.get_loc("color") + 1, "algorithm", trials["color"].map(key))
    rows = store.con.execute(f"SELECT trial_id, {store.tick_columns()} FROM ticks ORDER BY trial_id, tick")
    ticks = pd.DataFrame(rows.fetchall(), columns=["trial", *TICK_FIELDS])
    ticks.insert(0, "participant", pid)
    if not unblind:
        ticks["status"] = [neutral_status(st, a) for st, a in zip(ticks["status"], ticks["a_veh"])]
        ticks = ticks.drop(columns=list(DECISION_FIELDS))
    answers = pd.DataFrame(
        [{"participant": pid, **a} for a in store.answers()],
        columns=["participant", "questionnaire", "block", "item", "color", "value", "answered_at"],
    )
    if unblind:  # the color an item is about, and for a choice of color (Q1) the algorithm chosen
        answers.insert(answers.columns.get_loc("color") + 1, "algorithm", answers["color"].map(key))
        answers["value_algorithm"] = answers["value"].map(lambda v: key.get(v) if isinstance(v, str) else None)
    answers["value"] = answers["value"].map(lambda v: v if isinstance(v, str) else json.dumps(v))
    events = pd.DataFrame(
        [
            {
                "participant": pid,
                "trial": e.pop("trial_id"),
                "t": e.pop("t"),
                "wall": e.pop("wall"),
                "event": e.pop("event"),
                "data": json.dumps(e if unblind else {k: v for k, v in e.items() if k not in UNBLINDED_EVENT_DATA}),
            }
            for e in store.events()
        ],
        columns=["participant", "trial", "t", "wall", "event", "data"],
    )
    return {"trials": trials, "ticks": ticks, "answers": answers, "events": events}


def write_atomic(df: pd.DataFrame, path: Path, fmt: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        if fmt == "csv":
            df.to_csv(tmp, index=False)
        else:
            df.to_parquet(tmp, index=False)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    finally:
        tmp.unlink(missing_ok=True)


def export(store: Store, fmt: str, out: Path, unblind: bool = False) -> list[Path]:
    """The store's four tables as ``out/NAME.csv`` or ``.parquet``."""
    if fmt not in ("csv", "parquet"):
        raise ValueError(f"--format {fmt!r} is not allowed; allowed: csv, parquet (mcap: export_mcap.write_mcap)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, df in tables(store, unblind).items():
        path = out / f"{name}.{fmt}"
        write_atomic(df, path, fmt)
        written.append(path)
    return written
