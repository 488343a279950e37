"""Which reading of the paper its data support, asked of a calibrated cohort's held-out
participants (issue 24): DST_avg as each reading of its formula gives it
(core.metrics.DST_READINGS), and RBDM as each reading of its rules drives
(core.algorithms.rbdm's ``rules``), beside the paper's RBDM rows and with who crosses first."""

from __future__ import annotations

import dataclasses
import math

from ..analysis.analysis import describe
from ..core.metrics import DST_READINGS
from .target import agreement, cells, loss

RBDM_READINGS = ("spec", "paper")  # core.algorithms.rbdm: SPEC §5, and the paper's prose read literally


def with_rbdm_rules(protocol, rules: str):
    """``protocol`` with its RBDM reading the paper's rules as ``rules``."""
    algorithms = dict(protocol.algorithms)
    algorithms["rbdm"] = dataclasses.replace(algorithms["rbdm"], rules=rules)
    return dataclasses.replace(protocol, algorithms=algorithms)


def dst_readings_cells(rows: list[dict], target: dict) -> dict[str, dict[str, tuple[float, float, int]]]:
    """Each DST reading's DST_avg cells of the target: (mean, SD, n) after IQR outlier removal,
    of rows with ``DST_avg:<reading>`` (power.participant_trials' ``readings``)."""
    out: dict[str, dict[str, tuple[float, float, int]]] = {}
    for reading in DST_READINGS:
        for sc, alg, m in target:
            if m != "DST_avg":
                continue
            values = [r[f"DST_avg:{reading}"] for r in rows if r["scenario"] == sc and r["algorithm"] == alg]
            g = describe(v for v in values if math.isfinite(v))
            out.setdefault(reading, {})[f"{sc}/{alg}"] = (g["mean"], g["std"], g["n"])
    return out


def rbdm_readings(studies: dict[str, list[dict]], target: dict, fit: dict | None = None) -> dict[str, dict]:
    """For each RBDM reading's study (rows with ``pedestrian_first``) its RBDM cells of the
    target, their loss over the cells of ``fit`` (default: all) and issue 24's counts, and per
    scenario the share of RBDM trials in which the pedestrian crossed first."""
    rows_of = {k: v for k, v in target.items() if k[1] == "rbdm"}
    fitted = {k: v for k, v in (fit or target).items() if k[1] == "rbdm"}
    out = {}
    for reading, rows in studies.items():
        cells_of = cells(rows, rows_of)
        rbdm = [r for r in rows if r["algorithm"] == "rbdm"]
        first = {
            sc: sum(r["pedestrian_first"] for r in rbdm if r["scenario"] == sc) / n
            for sc in sorted({r["scenario"] for r in rbdm})
            if (n := sum(r["scenario"] == sc for r in rbdm))
        }
        out[reading] = {
            "cells": {f"{sc}/{m}": cells_of[sc, a, m] for sc, a, m in rows_of},
            "loss": loss(cells_of, fitted),
            "agreement": agreement(cells_of, rows_of),
            "pedestrian_first": first,
        }
    return out


def format_readings(r: dict) -> list[str]:
    """The report's readings, as the command prints them."""
    out = []
    if r.get("dst_readings"):
        dst = r["dst_readings"]
        out.append(
            "DST_avg of the fitted cohort as each reading of the paper's DST gives it (core.metrics.DST_READINGS):"
        )
        out.append(f"{'cell':32s}  {'target':14s}  " + "  ".join(f"{k:>10s}" for k in dst))
        for cell in next(iter(dst.values())):
            mu, sd = r["target"][f"{cell}/DST_avg"]
            out.append(f"{cell:32s}  {mu:5.2f} ± {sd:<5.2f}  " + "  ".join(f"{dst[k][cell][0]:10.2f}" for k in dst))
    if r.get("rbdm_readings"):
        rb = r["rbdm_readings"]
        out.append("RBDM as each reading of its rules drives the fitted cohort (rbdm.rules):")
        out.append(f"{'cell':32s}  {'target':14s}  " + "  ".join(f"{k:>14s}" for k in rb))
        for cell in next(iter(rb.values()))["cells"]:
            mu, sd = r["target"][f"{cell.split('/')[0]}/rbdm/{cell.split('/')[1]}"]
            values = "  ".join(f"{v['cells'][cell][0]:6.2f} ± {v['cells'][cell][1]:<5.2f}" for v in rb.values())
            out.append(f"{'rbdm ' + cell:32s}  {mu:5.2f} ± {sd:<5.2f}  {values}")
        for sc in next(iter(rb.values()))["pedestrian_first"]:
            shares = "  ".join(f"{v['pedestrian_first'].get(sc, math.nan):14.2f}" for v in rb.values())
            out.append(f"{'pedestrian first, ' + sc:32s}  {'':14s}  {shares}")
        out.append(
            f"{'loss on its rows (' + ', '.join(r['metrics']) + ')':32s}  {'':14s}  "
            + "  ".join(f"{v['loss']:14.1f}" for v in rb.values())
        )
    return out
