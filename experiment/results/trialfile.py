"""Reading one trial's ticks from CSV or Parquet, with errors that say what is wrong."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

REQUIRED = ("t", "x_veh", "v_veh", "y_ped", "v_ped")


def read_ticks(path: Path) -> pd.DataFrame:
    """The ticks of one trial; at least the columns ``t, x_veh, v_veh, y_ped, v_ped``.

    Rows must be in time order with finite numbers; the row numbers in errors count
    data rows from 1 (the CSV header is not a row)."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    suffix = path.suffix.lower()
    try:
        if suffix in (".parquet", ".pq"):
            df = pd.read_parquet(path)
        elif suffix in (".csv", ".txt", ""):
            df = pd.read_csv(path)
        else:
            raise ValueError(f"{path}: unknown file type '{suffix}'; allowed: .csv, .parquet")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, OSError) as e:
        raise ValueError(f"{path}: cannot read: {e}") from e
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise ValueError(
            f"{path}: missing column '{missing[0]}'; required: {', '.join(REQUIRED)}; "
            f"present: {', '.join(map(str, df.columns))}"
        )
    for c in REQUIRED:
        values = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"{path}: row {bad[0] + 1}, column '{c}': {df[c].iloc[bad[0]]!r} is not a finite number")
        df[c] = values
    if df.shape[0] and np.any(np.diff(df["t"].to_numpy()) <= 0):
        k = int(np.flatnonzero(np.diff(df["t"].to_numpy()) <= 0)[0]) + 2
        raise ValueError(f"{path}: row {k}, column 't': time does not increase")
    return df
