"""Several pedestrians in one interaction (issue 25): over a study whose trials had companions,
each pedestrian's metrics with the vehicle per condition and algorithm (export's
``pedestrian_metrics``, pooled) — the trials' own metrics, in the paper's tables, are the group's."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from ..core.metrics import METRICS
from .crossings import complete_trials

PEDESTRIANS = "Several pedestrians: each one's metrics with the vehicle (1: the participant)"


def pedestrian_tables(data_dir: Path, people: Sequence[dict[str, Any]]) -> dict[str, pd.DataFrame]:
    """``{"pedestrians": table}`` over the included participants' complete trials of several
    pedestrians: per condition, algorithm and pedestrian (1 the participant) the trials and each
    metric's mean and SD; ``{}`` when no trial had companions."""
    from ..study.export import group_tables

    rows = []
    for st, pid, done in complete_trials(data_dir, people):
        each = group_tables(st, pid).get("pedestrian_metrics")
        if each is None:
            continue
        key = st.color_key()
        for r in each.to_dict("records"):
            if (t := done.get(str(r["trial"]))) is not None:
                metrics = {m: r[m] for m in METRICS}
                rows.append({"scenario": t["scenario"], "algorithm": key[t["color"]].upper(),
                             "pedestrian": int(r["pedestrian"]), **metrics})  # fmt: skip
    if not rows:
        return {}
    spread = {f"{m}_{s}": (m, "mean" if s == "mean" else "std") for m in METRICS for s in ("mean", "sd")}
    table = pd.DataFrame(rows).groupby(["scenario", "algorithm", "pedestrian"]).agg(trials=("T_end", "size"), **spread)
    return {"pedestrians": table.reset_index()}
