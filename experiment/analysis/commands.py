"""Commands of the paper's analysis: one trial's metrics and the statistics (SPEC §11)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..wire.messages import json_safe


def print_json(obj) -> None:
    print(json.dumps(json_safe(obj), indent=2))


def metrics(args) -> int:
    from ..core.metrics import METRICS, metrics_of_ticks
    from ..replay.trialfile import read_ticks

    geometry = _geometry(args.protocol)
    m = metrics_of_ticks(read_ticks(Path(args.file), args.trial), geometry)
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
