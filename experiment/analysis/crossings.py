"""Gap acceptance over a study whose trials had other road users: per condition and algorithm,
how often the participants crossed, into what gaps, how soon, how long they held the button,
and how many trials a road user was in conflict with them (export's ``crossings``, pooled)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

TICKS = ("t", "x_veh", "y_ped", "x_ped", "intention")  # what the crossing metrics read of a trial's ticks


def complete_trials(data_dir: Path, people: Sequence[dict[str, Any]]) -> Iterator[tuple[Any, str, dict]]:
    """Each included participant's store (open while the caller uses it), id, and complete
    trials by id."""
    from ..study.session import active_trials
    from ..study.store import open_participant

    for p in people:
        if p["excluded"]:
            continue
        with open_participant(Path(data_dir), p["id"], readonly=True) as st:
            yield st, p["id"], {t["trial_id"]: t for t in active_trials(st) if t["status"] == "complete"}


def crossing_tables(data_dir: Path, people: Sequence[dict[str, Any]]) -> dict[str, pd.DataFrame]:
    """``{"crossings": table}`` over the included participants' complete trials with road users;
    ``{}`` when no trial had any (the paper's study)."""
    from ..study.export import traffic_tables

    rows = []
    for st, pid, done in complete_trials(data_dir, people):
        if not any((st.request(tid) or {}).get("traffic") for tid in done):
            continue
        query = f"SELECT trial_id, {', '.join(TICKS)} FROM ticks ORDER BY trial_id, tick"
        ticks = pd.DataFrame(st.con.execute(query).fetchall(), columns=["trial", *TICKS])
        key = st.color_key()
        for r in traffic_tables(st, pid, ticks)["crossings"].itertuples():
            t = done.get(str(r.trial))
            if t is None:
                continue
            rows.append({
                "scenario": t["scenario"], "algorithm": key[t["color"]].upper(),
                "crossed": bool(pd.notna(r.crossing_start)), "accepted_gap": r.accepted_gap,
                "crossing_start": r.crossing_start, "button_held": r.button_held,
                "conflict": "traffic_conflict" in t["flags"],
            })  # fmt: skip
    if not rows:
        return {}
    table = (
        pd.DataFrame(rows)
        .groupby(["scenario", "algorithm"])
        .agg(
            trials=("crossed", "size"),
            crossed=("crossed", "sum"),
            accepted_gap_mean=("accepted_gap", "mean"),
            accepted_gap_sd=("accepted_gap", "std"),
            crossing_start_mean=("crossing_start", "mean"),
            button_held_mean=("button_held", "mean"),
            conflicts=("conflict", "sum"),
        )
        .reset_index()
    )
    return {"crossings": table}
