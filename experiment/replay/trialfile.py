"""Reading one trial's ticks from CSV or Parquet, with errors that say what is wrong."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

REQUIRED = ("t", "x_veh", "v_veh", "y_ped", "v_ped")


def read_ticks(path: Path, trial: str | None = None) -> pd.DataFrame:
    """The ticks of one trial; at least the columns ``t, x_veh, v_veh, y_ped, v_ped``.

    An export holding many trials (a ``trial`` column, as ``experiment export`` writes)
    needs ``trial`` to choose one. Rows must be in time order with finite numbers; the row
    numbers in errors count data rows from 1 (the CSV header is not a row)."""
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
    df = _one_trial(df, path, trial)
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
            raise ValueError(
                f"{path}: row {int(df.index[bad[0]]) + 1}, column '{c}': {df[c].iloc[bad[0]]!r} is not a finite number"
            )
        df[c] = values
    if df.shape[0] and np.any(np.diff(df["t"].to_numpy()) <= 0):
        k = int(df.index[int(np.flatnonzero(np.diff(df["t"].to_numpy()) <= 0)[0]) + 1]) + 1
        raise ValueError(f"{path}: row {k}, column 't': time does not increase")
    return df


def _one_trial(df: pd.DataFrame, path: Path, trial: str | None) -> pd.DataFrame:
    """The rows of one trial: all of them in a one-trial file, those of ``trial`` in an export."""
    if "trial" not in df.columns:
        if trial is not None:
            raise ValueError(f"{path}: --trial {trial}: the file has no 'trial' column (it holds one trial)")
        return df
    ids = list(dict.fromkeys(df["trial"].astype(str)))
    if trial is None:
        if len(ids) == 1:
            return df
        raise ValueError(
            f"{path}: holds {len(ids)} trials; choose one with --trial, e.g. {', '.join(ids[:3])}"
            + (" ..." if len(ids) > 3 else "")
        )
    if trial not in ids:
        raise ValueError(
            f"{path}: no trial '{trial}'; the file holds {', '.join(ids[:5])}{' ...' if len(ids) > 5 else ''}"
        )
    return df[df["trial"].astype(str) == trial].copy()  # keeps the file's row numbers for errors
