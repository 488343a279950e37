"""Recorded trials, read from a participant store or a golden file, for replay and inspection.

A store keeps each trial's start request apart from its ticks (like the color key: it
names the algorithm); a store made before requests were kept rebuilds it from the
participant's protocol and color key, exactly as the session built it.
"""

from __future__ import annotations

import gzip
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..core.loop import TickRecord
from ..wire.messages import json_safe, trial_number
from .replay import FIELDS, Recording

GOLDEN_FORMAT = "hil-golden/1"
GOLDEN_COMMAND = ".venv/bin/python tests/data/make_golden.py"  # the only way golden files are made


def pick_trial(store, which: str) -> dict:
    """The trial ``which`` names: a trial number as ``experiment plan`` and the terminal print it
    (plan index + 1; its latest attempt that has ticks), or a trial id (P01-t003a2)."""
    trials = store.trials()
    for t in trials:
        if t["trial_id"] == which:
            return t
    if which.isdigit():
        attempts = [t for t in trials if trial_number(t["idx"]) == int(which)]
        recorded = [t for t in attempts if t["ticks"] or t["status"] in ("complete", "aborted")]
        if recorded or attempts:
            return max(recorded or attempts, key=lambda t: t["attempt"])
    pid = (store.meta("participant") or {}).get("id", "")
    some = ", ".join(t["trial_id"] for t in trials[:3])
    numbers = [trial_number(t["idx"]) for t in trials] or [0]
    raise ValueError(
        f"--trial {which}: no such trial of {pid or store.path}; give a trial number {min(numbers)}..{max(numbers)} "
        f"(see experiment plan {pid}) or a trial id, e.g. {some}"
    )


def request_of(store, trial: dict) -> dict:
    """The start request a stored trial ran with (rebuilt for stores older than replay)."""
    req = store.request(trial["trial_id"])
    if req is not None:
        return req
    from ..study.session import participant_protocol
    from ..study.trials import trial_request

    try:
        protocol = participant_protocol(store)
    except (FileNotFoundError, ValueError) as e:
        raise ValueError(
            f"{trial['trial_id']}: its start request was not stored, and the participant's protocol cannot "
            f"rebuild it ({e})"
        ) from e
    return trial_request(protocol, store.color_key(), trial)


def from_store(store, which: str | dict) -> Recording:
    """One recorded trial of a participant store."""
    t = which if isinstance(which, dict) else pick_trial(store, which)
    ticks = store.ticks(t["trial_id"])
    if not ticks:
        raise ValueError(f"{t['trial_id']}: no ticks recorded (status {t['status']}); nothing to replay")
    pid = (store.meta("participant") or {}).get("id", "")
    info = {**t, "events": store.events(t["trial_id"])}
    companions = tuple(store.companion_ticks(t["trial_id"]))
    return Recording(pid, t["trial_id"], request_of(store, t), ticks, t.get("end_reason") or "", info, companions)


def recorded_trials(store) -> Iterator[dict]:
    """Every attempt with ticks, in session order (complete, aborted and invalid ones alike)."""
    for t in store.trials():
        if t["ticks"] or t["status"] in ("complete", "aborted", "invalid"):
            yield t


# -- golden recordings --------------------------------------------------------------------------------


def save_golden(path: Path, rec: Recording, description: str) -> None:
    """Write a golden recording: gzipped JSON, floats in their exact decimal form, NaN as null; the
    solver's wall time, never compared, is stored as 0 (it would only make the files larger)."""
    doc = {
        "format": GOLDEN_FORMAT,
        "made_by": GOLDEN_COMMAND,
        "description": description,
        "trial": rec.trial_id,
        "end": rec.end,
        "request": rec.request,
        "fields": list(FIELDS),
        "rows": [list(r._replace(solve_ms=0.0)) for r in rec.ticks],
    }
    data = json.dumps(json_safe(doc), separators=(",", ":"), allow_nan=False).encode()
    path.write_bytes(gzip.compress(data, mtime=0))


def load_golden(path: Path) -> tuple[Recording, str]:
    """A golden recording and its description; a file of another layout is refused by name."""
    try:
        doc = json.loads(gzip.decompress(Path(path).read_bytes()))
    except (OSError, EOFError, ValueError) as e:
        raise ValueError(f"{path}: not a golden recording ({e}); make it with {GOLDEN_COMMAND}") from e
    if doc.get("format") != GOLDEN_FORMAT:
        raise ValueError(f"{path}: format {doc.get('format')!r}, expected {GOLDEN_FORMAT!r}")
    if doc["fields"] != list(FIELDS):
        missing = sorted(set(FIELDS) - set(doc["fields"])) or sorted(set(doc["fields"]) - set(FIELDS))
        raise ValueError(
            f"{path}: made with other tick fields ({', '.join(missing)} differ); the tick record changed — "
            f"regenerate the golden recordings: {GOLDEN_COMMAND}"
        )
    ticks = [TickRecord(*_restore(row)) for row in doc["rows"]]
    return Recording("golden", doc["trial"], doc["request"], ticks, doc["end"]), doc["description"]


_BOOLS = {FIELDS.index("fallback"), FIELDS.index("decided")}
_INTS = {FIELDS.index(f) for f in ("tick", "zone", "iterations", "ehmi") if f in FIELDS}


def _restore(row: list[Any]) -> tuple:
    out: list[Any] = []
    for i, v in enumerate(row):
        if v is None:
            out.append(math.nan)
        elif i in _BOOLS:
            out.append(bool(v))
        elif i in _INTS or isinstance(v, str):
            out.append(v)
        else:
            out.append(float(v))
    return tuple(out)


def golden_failure(path: Path, result, description: str) -> str:
    """What a golden replay that departs from its recording says: where, how, and what to do."""
    d = result.first
    return (
        f"golden recording {path} ({description}) no longer replays identically:\n"
        f"  first differing tick {d.tick} (t = {d.t:.3f} s), field {d.field}: "
        f"recorded {d.recorded!r}, replayed {d.replayed!r}\n"
        f"  {result.differing_ticks} of {result.ticks} ticks differ; fields: {', '.join(result.differing_fields)}; "
        f"max |Δ| {result.max_abs_diff:.3g}\n"
        f"If this change of behaviour is intended, regenerate the golden recordings and commit them with it:\n"
        f"  {GOLDEN_COMMAND}"
    )
