"""Commands of the paper's analysis: one trial's metrics and the statistics (SPEC §11)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..wire.messages import json_safe


def print_json(obj) -> None:
    print(json.dumps(json_safe(obj), indent=2))


def add_metrics(sub) -> None:
    m = sub.add_parser("metrics", help="T_end, TTC_avg and DST_avg of one trial's ticks (CSV or Parquet)")
    m.add_argument("file", help="ticks with at least the columns t, x_veh, v_veh, y_ped, v_ped")
    m.add_argument("--protocol", help="protocol YAML whose geometry to use (SPEC defaults without)")
    m.add_argument("--trial", help="the trial's rows of an export holding many (its 'trial' column)")
    m.add_argument("--json", action="store_true", help="one JSON object with T_end, TTC_avg, DST_avg")
    m.set_defaults(func=metrics)


def metrics(args) -> int:
    from ..core.metrics import METRICS, metrics_of_ticks
    from ..replay.trialfile import read_ticks

    geometry = _geometry(args.protocol)
    df = read_ticks(Path(args.file), args.trial)
    m = metrics_of_ticks({c: df[c] for c in df.columns}, geometry)
    if args.json:
        print(json.dumps(json_safe(m)))
    else:
        for k in METRICS:
            v = m[k]
            print(f"{k:8s} {'n/a (no agent left the collision zone)' if math.isnan(v) else f'{v:.3f}'}")
    return 0


def _geometry(protocol: str | None):
    from ..core.scene import Geometry

    if protocol is None:
        return Geometry()
    from ..study.protocol import load_geometry

    return load_geometry(Path(protocol))


def add_analyze(sub) -> None:
    a = sub.add_parser("analyze", help="statistics of the paper (SPEC §11): from the store, or from a CSV")
    asub = a.add_subparsers(dest="analysis", required=True)
    ad = asub.add_parser(
        "store",
        help="the paper's tables, tests and plots from a participant data directory "
        "(also: experiment analyze DATA_DIR --out DIR)",
    )
    ad.add_argument("data_dir", help="participant data directory (e.g. participants/)")
    ad.add_argument("--out", required=True, help="directory for tables, plots, summary.json and report.html")
    ad.set_defaults(func=analyze_store)
    ar = asub.add_parser("ratings", help="ratings per algorithm: CSV with participant, algorithm, score")
    ar.add_argument("file")
    ar.add_argument("--scale", default="0:15", metavar="LO:HI", help="the rating scale; scores outside it are errors")
    ar.add_argument("--json", action="store_true")
    ar.set_defaults(func=analyze_ratings)
    at = asub.add_parser(
        "trials", help="objective metrics: CSV with participant, scenario, algorithm, T_end, TTC_avg, DST_avg"
    )
    at.add_argument("file")
    at.add_argument("--per-participant", action="store_true", help="analyse participant means, not trials")
    at.add_argument("--json", action="store_true")
    at.set_defaults(func=analyze_trials)


def analyze_store(args) -> int:
    from .report import analyze_store

    summary = analyze_store(Path(args.data_dir), Path(args.out), progress=sys.stderr)
    print(
        f"report: {Path(args.out) / 'report.html'} ({summary['participants']} participants, "
        f"{summary['excluded']} excluded from the subjective analysis)"
    )
    for s in summary["skipped"]:  # a damaged store: the others are analysed, and the exit says so
        print(f"experiment: error: skipped {s}", file=sys.stderr)
    return 1 if summary["skipped"] else 0


def analyze_ratings(args) -> int:
    from . import analysis

    lo, sep, hi = args.scale.partition(":")
    try:
        scale = (float(lo), float(hi))
    except ValueError:
        sep = ""
    if not sep or not scale[0] < scale[1]:
        raise ValueError(f"--scale {args.scale!r}: expected LO:HI with LO < HI, e.g. 0:15")
    result = analysis.ratings(Path(args.file), scale)
    print_json(result) if args.json else print(analysis.format_ratings(result))
    return 0


def analyze_trials(args) -> int:
    from . import analysis

    result = analysis.trials(Path(args.file), per_participant=args.per_participant)
    print_json(result) if args.json else print(analysis.format_trials(result))
    return 0
