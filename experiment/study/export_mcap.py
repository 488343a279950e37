"""MCAP export: one file per trial with its streams (inputs as consumed, vehicle, pedestrian,
decision, events) as JSON messages on ``jsonschema`` channels, so that it opens in Foxglove
next to other robotics data. Built from the same tidy tables as the CSV/Parquet export, so
what a blinded export hides stays hidden here too: a column the table left out is neither
in a message nor in a schema (docs/DATA.md)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable
from pathlib import Path

import pandas as pd

from ..wire.messages import json_safe
from .export import tables
from .store import Store

STREAMS = {  # channel topic: (schema name, the tick columns it may carry; blinded exports lack some)
    "/inputs": ("hil.Inputs", ("tracker_t", "tracker_x", "tracker_y", "joystick_t", "joystick", "stale")),
    "/vehicle": ("hil.Vehicle", ("x_veh", "v_veh", "a_veh", "a_cmd", "ehmi")),
    "/pedestrian": ("hil.Pedestrian", ("y_ped", "v_ped", "x_ped", "zone", "intention", "intention_star")),
    "/decision": ("hil.Decision", ("status", "decided", "solve_ms", "iterations", "fallback")),
}
EVENTS = "/events"
_TEXT = {"stale", "status"}
_FLAGS = {"decided", "fallback"}
_INTS = {"zone", "iterations", "ehmi"}


def schema(name: str, columns: Iterable[str]) -> bytes:
    """The JSON schema of one stream's messages: tick, trial time and ``columns`` (null where a value is missing)."""
    props: dict = {"tick": {"type": "integer"}, "t": {"type": "number", "description": "trial time [s]"}}
    for c in columns:
        kind = "string" if c in _TEXT else "boolean" if c in _FLAGS else "integer" if c in _INTS else "number"
        props[c] = {"type": [kind, "null"]}  # null: NaN, no sample yet
    return json.dumps({"title": name, "type": "object", "properties": props}).encode()


def write_mcap(store: Store, out: Path, unblind: bool = False) -> list[Path]:
    """One ``TRIAL_ID.mcap`` per recorded trial in ``out``, each written under a temporary name and renamed."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tabs = tables(store, unblind)
    trials = {r["trial_id"]: r for r in tabs["trials"].to_dict("records")}
    written = []
    for tid, ticks in tabs["ticks"].groupby("trial", sort=False):
        path = out / f"{tid}.mcap"
        _write_atomic(path, _write_trial, trials.get(tid, {}), ticks, tabs["events"][tabs["events"]["trial"] == tid])
        written.append(path)
    return written


def _write_trial(f, trial: dict, ticks: pd.DataFrame, events: pd.DataFrame) -> None:
    from mcap.writer import CompressionType, Writer

    t0 = 0.0 if _missing(trial.get("started_at")) else float(trial["started_at"])  # log times in Unix time
    w = Writer(f, compression=CompressionType.ZSTD)
    w.start(profile="", library="hil-experiment")
    channels = []
    for topic, (name, wanted) in STREAMS.items():
        cols = [c for c in wanted if c in ticks.columns]
        sid = w.register_schema(name=name, encoding="jsonschema", data=schema(name, cols))
        channels.append((w.register_channel(topic=topic, message_encoding="json", schema_id=sid), cols))
    event_schema = {"title": "hil.Event", "type": "object", "properties": {"event": {"type": "string"}}}
    eid = w.register_schema(name="hil.Event", encoding="jsonschema", data=json.dumps(event_schema).encode())
    ev_channel = w.register_channel(topic=EVENTS, message_encoding="json", schema_id=eid)
    for rec in ticks.to_dict("records"):
        stamp = round((t0 + rec["t"]) * 1e9)
        for ch, cols in channels:
            msg = {"tick": int(rec["tick"]), "t": rec["t"], **{c: _typed(c, rec[c]) for c in cols}}
            w.add_message(ch, log_time=stamp, publish_time=stamp, data=_json(msg), sequence=rec["tick"])
    for e in events.to_dict("records"):
        stamp = round((e["wall"] if _missing(e["t"]) else t0 + e["t"]) * 1e9)
        msg = {"t": e["t"], "event": e["event"], **json.loads(e["data"])}
        w.add_message(ev_channel, log_time=stamp, publish_time=stamp, data=_json(msg))
    w.add_metadata("trial", {k: "" if _missing(v) else str(v) for k, v in trial.items()})
    w.finish()


def _write_atomic(path: Path, write: Callable[..., None], *args: object) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f, *args)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _typed(column: str, v):
    """A value as its schema types it (the tables hold flags as 0/1 and integers as floats beside NaN)."""
    if _missing(v) or column in _TEXT:
        return v
    return bool(v) if column in _FLAGS else int(v) if column in _INTS else v


def _missing(v: object) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _json(msg: dict) -> bytes:
    return json.dumps(json_safe(msg)).encode()
