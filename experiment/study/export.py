"""Tidy tables out of a participant store: trials, ticks, answers, events (CSV or Parquet;
MCAP, one file per trial, in :mod:`experiment.study.export_mcap`).

Blinded (the default), nothing in them names the algorithm behind a color: the ticks'
``status`` is the neutral code of :mod:`experiment.core.blinding` and the fields that
only describe how an algorithm decided are left out (docs/DATA.md). Each file is
written under a temporary name, flushed and renamed into place, so a crash never
leaves a truncated export behind (NOTES: Parquet written in place is)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pandas as pd

from ..core.blinding import DECISION_FIELDS, neutral_status
from ..core.group import group_metrics_of
from ..core.metrics import METRICS
from ..core.params import build
from ..core.scene import Geometry
from ..core.traffic import crossing_metrics, road_user_metrics, road_users_of
from .dictionary import columns, field_metadata
from .store import TICK_FIELDS, Store

TRIAL_COLUMNS = [
    "participant",
    "plan_index",
    "trial_number",
    "attempt",
    "trial_id",
    "block",
    "scenario",
    "color",
    "status",
    *METRICS,
    "end_reason",
    "flags",
    "ticks",
    "started_at",
    "ended_at",
]

UNBLINDED_EVENT_DATA = ("deadline_misses",)  # solver-heavy trials miss more: kept out of blinded events


def tables(store: Store, unblind: bool = False) -> dict[str, pd.DataFrame]:
    """The four tables of docs/DATA.md (experiment/study/dictionary.py), blinded unless ``unblind``,
    and two more, ``traffic`` and ``crossings``, when a trial had other road users."""
    pid = store.meta("participant")["id"]
    key = store.color_key() if unblind else {}
    trials = pd.DataFrame(
        [
            {
                **t,
                "participant": pid,
                "plan_index": t["idx"],
                "trial_number": t["idx"] + 1,
                "flags": ";".join(t["flags"]),
            }
            for t in store.trials()
        ],
        columns=[*TRIAL_COLUMNS, "idx", "run_order"],
    )
    trials = trials[TRIAL_COLUMNS]
    if unblind:
        trials.insert(_position(trials, "color") + 1, "algorithm", trials["color"].map(key))
    _add_utc(trials, "started_at", "ended_at")
    rows = store.con.execute(f"SELECT trial_id, {store.tick_columns()} FROM ticks ORDER BY trial_id, tick")
    ticks = pd.DataFrame(rows.fetchall(), columns=["trial", *TICK_FIELDS])
    ticks.insert(0, "participant", pid)
    ticks[["fallback", "decided"]] = ticks[["fallback", "decided"]].astype(bool)  # SQLite keeps them as 0/1
    if not unblind:
        ticks["status"] = [neutral_status(st, a) for st, a in zip(ticks["status"], ticks["a_veh"])]
        ticks = ticks.drop(columns=list(DECISION_FIELDS))
    given = store.answers()
    answers = pd.DataFrame(
        [{"participant": pid, **a} for a in given],
        columns=["participant", "questionnaire", "block", "item", "color", "answered_at"],
    )
    values = [a["value"] for a in given]  # a scale's number, or a choice's or text's words: one column each
    number = [float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan for v in values]
    text = [v if isinstance(v, str) else None if isinstance(v, (int, float)) else json.dumps(v) for v in values]
    at = _position(answers, "answered_at")
    answers.insert(at, "value_number", pd.Series(number, dtype="float64"))
    answers.insert(at + 1, "value_text", pd.Series(text, dtype="object"))
    if unblind:  # the color an item is about, and for a choice of color (Q1) the algorithm chosen
        answers.insert(_position(answers, "color") + 1, "algorithm", answers["color"].map(key))
        chosen = [key.get(v) if isinstance(v, str) else None for v in values]
        answers.insert(_position(answers, "value_text") + 1, "value_algorithm", pd.Series(chosen, dtype="object"))
    _add_utc(answers, "answered_at")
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
    _add_utc(events, "wall")
    out = {"trials": trials, "ticks": ticks, "answers": answers, "events": events}
    return {**out, **traffic_tables(store, pid, ticks), **group_tables(store, pid)}


def group_tables(store: Store, pid: str) -> dict[str, pd.DataFrame]:
    """For a participant whose trials had several pedestrians: ``companions``, the others' rows
    tick by tick, and ``pedestrian_metrics``, each pedestrian's metrics with the vehicle; none without."""
    rows, metrics = [], []
    for t in store.trials():
        own = store.companion_ticks(t["trial_id"])
        if not own:
            continue
        rows += [{"participant": pid, "trial": t["trial_id"], **r._asdict()} for r in own]
        g = build(Geometry, (store.request(t["trial_id"]) or {}).get("geometry"), "start.geometry")
        each = group_metrics_of(store.ticks(t["trial_id"]), own, g)["pedestrians"]
        metrics += [{"participant": pid, "trial": t["trial_id"], "pedestrian": n, **m} for n, m in enumerate(each, 1)]
    if not rows:
        return {}
    return {
        "companions": pd.DataFrame(rows, columns=columns("companions", unblind=True)),
        "pedestrian_metrics": pd.DataFrame(metrics, columns=columns("pedestrian_metrics", unblind=True)),
    }


def traffic_tables(store: Store, pid: str, ticks: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """For a participant whose trials had other road users: ``traffic``, per trial and road
    user its script and metrics (core.traffic.road_user_metrics), and ``crossings``, per such
    trial its gap-acceptance metrics (core.traffic.crossing_metrics); none without any."""
    road, crossings = [], []
    by_trial = dict(tuple(ticks.groupby("trial"))) if len(ticks) else {}
    for t in store.trials():
        req = store.request(t["trial_id"]) or {}
        if not req.get("traffic") or t["trial_id"] not in by_trial:
            continue
        g = build(Geometry, req.get("geometry"), "start.geometry")
        users = road_users_of(req["traffic"], "start.traffic", g)
        tk, at = by_trial[t["trial_id"]], {"participant": pid, "trial": t["trial_id"]}
        for i, (u, m) in enumerate(zip(users, road_user_metrics(users, tk.t, tk.x_ped, tk.y_ped, g), strict=True)):
            script = {"lane": u.lane, "direction": u.direction, "distance": u.distance, "speed": u.speed}
            road.append({**at, "road_user": i, **script, "yields": u.yields, **m})
        crossings.append({**at, **crossing_metrics(users, list(tk.itertuples()), g)})
    if not road:
        return {}
    return {
        "traffic": pd.DataFrame(road, columns=columns("traffic", unblind=True)),
        "crossings": pd.DataFrame(crossings, columns=columns("crossings", unblind=True)),
    }


def _position(df: pd.DataFrame, column: str) -> int:
    """Where ``column`` is among the table's columns: one place, the names being distinct."""
    return df.columns.tolist().index(column)


def _add_utc(df: pd.DataFrame, *epoch_columns: str) -> None:
    """Beside each Unix-time column, the same moment as ISO 8601 UTC text (empty where none)."""
    for c in epoch_columns:
        stamps = pd.to_datetime(pd.to_numeric(df[c], errors="coerce"), unit="s", utc=True)
        text = stamps.map(lambda ts: ts.isoformat(timespec="milliseconds").replace("+00:00", "Z"), na_action="ignore")
        df.insert(_position(df, c) + 1, f"{c}_utc", text.astype("object"))


def write_atomic(df: pd.DataFrame, path: Path, fmt: str, table: str | None = None) -> None:
    """``df`` as CSV or Parquet at ``path``, renamed into place; Parquet fields carry the
    unit and description of ``table``'s columns (the data dictionary)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        if fmt == "csv":
            df.to_csv(tmp, index=False)
        else:
            _write_parquet(df, tmp, table)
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


def _write_parquet(df: pd.DataFrame, path: Path, table: str | None) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    t = pa.Table.from_pandas(df, preserve_index=False)
    meta = field_metadata(table) if table else {}
    kinds = {b"number": pa.float64(), b"text": pa.string()}  # an all-empty column keeps its type

    def typed(f: pa.Field) -> pa.Field:
        m = meta.get(f.name, {})
        kind = kinds.get(m.get(b"type", b""))
        return (f.with_type(kind) if kind is not None and f.type == pa.null() else f).with_metadata(m)

    schema = pa.schema([typed(f) for f in t.schema], metadata=t.schema.metadata)
    pq.write_table(t.cast(schema), path)


def export(store: Store, fmt: str, out: Path, unblind: bool = False) -> list[Path]:
    """The store's four tables as ``out/NAME.csv`` or ``.parquet``, and the tables ``import-xdf``
    wrote beside the store (``xdf_*``: other devices' streams lined up with the trials)."""
    if fmt not in ("csv", "parquet"):
        raise ValueError(f"--format {fmt!r} is not allowed; allowed: csv, parquet (mcap: export_mcap.write_mcap)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, df in tables(store, unblind).items():
        path = out / f"{name}.{fmt}"
        write_atomic(df, path, fmt, name)
        written.append(path)
    for name, df in xdf_tables(store).items():
        path = out / f"{name}.{fmt}"
        write_atomic(df, path, fmt)
        written.append(path)
    return written


def xdf_tables(store: Store) -> dict[str, pd.DataFrame]:
    """The tables ``experiment import-xdf`` wrote beside the store, by name (none: empty)."""
    folder = Path(store.path).parent / "xdf"
    found = sorted(folder.glob("xdf_*.csv")) + sorted(folder.glob("xdf_*.parquet")) if folder.is_dir() else []
    return {p.stem: pd.read_csv(p) if p.suffix == ".csv" else pd.read_parquet(p) for p in found}
