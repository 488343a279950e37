"""``experiment import-xdf``: a lab's XDF recording (LabRecorder: EEG, gaze, motion capture and the
rig's own LSL streams in one file) lined up with a participant's trials by the rig's markers, and
written as extra tables beside the participant's store (``<data>/<ID>/xdf/``); ``experiment export``
adds them to the participant's export (docs/DATA.md, "Other devices: XDF").

The rig's marker stream (``hil-<rig>-markers``, experiment/lab/lsl_out.py) stamps each trial's
start at its tick 0 and its end at its last trial time. A sample of another stream belongs to the
trial whose start and end markers enclose it, at trial time ``lsl_time − start``: the trial time of
the ticks (``ticks.t``). Every marker of the rig is kept with its trial and trial time, and the
trial's start and end are checked against the store's own events (``xdf_trials``: ``end_error_ms``).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .export import write_atomic
from .store import Store, open_participant

XDF_DIR = "xdf"  # beside store.sqlite: the imported tables, one file per table
FORMATS = ("csv", "parquet")


def run_import(path: Path, participant: str, data: Path, fmt: str, rig: str | None) -> int:
    """``experiment import-xdf``: the tables written, and a line on how well the trials lined up."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such XDF file")
    streams = load(path)
    with open_participant(data, participant, readonly=True) as store:
        tables = aligned(streams, store, rig)
        out = Path(store.path).parent / XDF_DIR
    out.mkdir(exist_ok=True)
    for old in out.iterdir():  # one recording's tables at a time: an import replaces the last
        if old.suffix in (".csv", ".parquet"):
            old.unlink()
    for name, df in tables.items():
        write_atomic(df, out / f"{name}.{fmt}", fmt)
        print(out / f"{name}.{fmt}")
    trials = tables["xdf_trials"]
    worst = trials["end_error_ms"].abs().max() if len(trials) else math.nan
    print(f"{len(trials)} trial(s) lined up; largest end mismatch against the store {worst:.3f} ms")
    return 0


def load(path: Path) -> list[dict[str, Any]]:
    """The file's streams (pyxdf: clocks synchronised by the file's offsets, time stamps as recorded)."""
    import pyxdf

    try:
        streams, _ = pyxdf.load_xdf(str(path), dejitter_timestamps=False)
    except Exception as e:  # pyxdf raises what its parser meets: a truncated or foreign file
        raise ValueError(f"{path}: not a readable XDF file ({type(e).__name__}: {e})") from e
    return streams


def _info(stream: dict[str, Any], key: str) -> str:
    value = stream["info"].get(key) or [""]
    return str(value[0] if isinstance(value, list) else value)


def rig_markers(streams: list[dict[str, Any]], rig: str | None) -> dict[str, Any]:
    """The rig's marker stream: ``hil-<rig>-markers`` (the one there is, without ``rig``)."""
    found = [s for s in streams if re.fullmatch(r"hil-[A-Za-z0-9_-]+-markers", _info(s, "name"))]
    if rig is not None:
        found = [s for s in found if _info(s, "name") == f"hil-{rig}-markers"]
    names = [_info(s, "name") for s in streams]
    if len(found) != 1:
        which = f"hil-{rig}-markers" if rig else "a stream hil-<rig>-markers"
        what = (
            "none" if not found else f"{len(found)} ({', '.join(_info(s, 'name') for s in found)}: name one with --rig)"
        )
        raise ValueError(f"the recording needs {which} (experiment lsl-out); found {what}; its streams: {names}")
    return found[0]


def trial_windows(markers: dict[str, Any]) -> tuple[dict[str, tuple[float, float]], list[dict[str, Any]]]:
    """Each trial's (start, end) LSL time by its markers, and every marker as a dict with its time."""
    rows = []
    for ts, value in zip(markers["time_stamps"], markers["time_series"]):
        try:
            fields = json.loads(value[0])
        except (ValueError, TypeError, IndexError):
            continue
        if isinstance(fields, dict):
            rows.append({"lsl_time": float(ts), **fields})
    starts = {r["trial_id"]: r["lsl_time"] for r in rows if r.get("marker") == "trial_start" and "trial_id" in r}
    ends = {r["trial_id"]: r["lsl_time"] for r in rows if r.get("marker") == "trial_end" and "trial_id" in r}
    return {tid: (t0, ends.get(tid, math.inf)) for tid, t0 in starts.items()}, rows


def aligned(streams: list[dict[str, Any]], store: Store, rig: str | None) -> dict[str, pd.DataFrame]:
    """The extra tables: ``xdf_trials`` (each trial's window and its check against the store),
    ``xdf_markers`` (the rig's markers, each with its trial and trial time) and one ``xdf_<stream>``
    per other stream (its samples within a trial, at trial time)."""
    pid = store.meta("participant")["id"]
    markers = rig_markers(streams, rig)
    windows, rows = trial_windows(markers)
    known = {t["trial_id"] for t in store.trials()}
    windows = {tid: w for tid, w in windows.items() if tid in known}
    if not windows:
        raise ValueError(
            f"no trial of participant {pid} is marked in the recording (its trials: {', '.join(sorted(known))})"
        )
    events = {(e["trial_id"], e["event"]): e for e in store.events() if e["trial_id"] in windows}
    trials = []
    for tid, (t0, t1) in sorted(windows.items(), key=lambda kv: kv[1][0]):
        ended = events.get((tid, "trial_ended"), {})
        started = events.get((tid, "trial_started"), {})
        t_end = ended.get("t")
        trials.append({
            "participant": pid, "trial": tid, "lsl_start": t0, "lsl_end": t1 if math.isfinite(t1) else None,
            "duration": t1 - t0 if math.isfinite(t1) else None, "store_end_t": t_end,
            "end_error_ms": (t1 - t0 - t_end) * 1e3 if t_end is not None and math.isfinite(t1) else None,
            "clock_offset_ms": (t0 - started["monotonic"]) * 1e3 if "monotonic" in started else None,
        })  # fmt: skip
    tables = {"xdf_trials": pd.DataFrame(trials)}
    tables["xdf_markers"] = _markers_table(pid, rows, windows)
    for s in streams:
        if s is markers or _info(s, "name").startswith("hil-"):
            continue  # the rig's own state is in the store's ticks, at full precision
        tables[f"xdf_{_table_name(_info(s, 'name'))}"] = _stream_table(pid, s, windows)
    return tables


def _which_trial(
    ts: np.ndarray, windows: dict[str, tuple[float, float]], slack: float = 0.0
) -> tuple[list[str | None], np.ndarray]:
    """Each time stamp's trial and trial time; ``slack`` widens the windows (a marker stamped on its tick)."""
    trial: list[str | None] = [None] * len(ts)
    t = np.full(len(ts), np.nan)
    for tid, (t0, t1) in windows.items():
        inside = np.flatnonzero((ts >= t0 - slack) & (ts <= t1 + slack))
        for i in inside:
            trial[i] = tid
        t[inside] = ts[inside] - t0
    return trial, t


def _markers_table(pid: str, rows: list[dict[str, Any]], windows: dict[str, tuple[float, float]]) -> pd.DataFrame:
    ts = np.array([r["lsl_time"] for r in rows], dtype=float)
    trial, t = _which_trial(ts, windows, slack=5e-4)  # the rig's own markers: on its ticks, ±0.5 ms
    return pd.DataFrame({
        "participant": pid, "trial": trial, "t": t, "lsl_time": ts,
        "marker": [r.get("marker", "") for r in rows],
        "data": [json.dumps({k: v for k, v in r.items() if k not in ("lsl_time", "marker")}) for r in rows],
    })  # fmt: skip


def _stream_table(pid: str, s: dict[str, Any], windows: dict[str, tuple[float, float]]) -> pd.DataFrame:
    ts = np.asarray(s["time_stamps"], dtype=float)
    values = s["time_series"]
    trial, t = _which_trial(ts, windows)
    keep = [i for i, tid in enumerate(trial) if tid is not None]
    labels = _channel_labels(s, len(values[0]) if len(values) else int(_info(s, "channel_count") or 0))
    df = pd.DataFrame({"participant": pid, "trial": [trial[i] for i in keep], "t": t[keep], "lsl_time": ts[keep]})
    data = np.asarray(values, dtype=object if _info(s, "channel_format") == "string" else float)
    for c, label in enumerate(labels):
        df[label] = data[keep, c] if len(keep) else []
    return df


def _channel_labels(s: dict[str, Any], n: int) -> list[str]:
    """The stream's channel labels (its description's), else ch0, ch1, ...; never a fixed column's name."""
    labels = []
    try:
        for ch in s["info"]["desc"][0]["channels"][0]["channel"]:
            labels.append(str(ch["label"][0]))
    except (KeyError, IndexError, TypeError):
        labels = []
    if len(labels) != n or len(set(labels)) != n:
        labels = [f"ch{i}" for i in range(n)]
    return [f"ch_{x}" if x in ("participant", "trial", "t", "lsl_time") else x for x in labels]


def _table_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_").lower() or "stream"
