"""Commands of the results: the headless demo table, one trial's metrics, the paper's analysis."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..wire.messages import json_safe


def _print_json(obj) -> None:
    print(json.dumps(json_safe(obj), indent=2))


def demo(args) -> int:
    from .demo import demo_table, format_table, run_demo

    rows = run_demo(
        runs=args.runs,
        algorithms=args.algorithm,
        scenarios=args.scenario,
        seed=args.seed,
        progress=None if args.json else sys.stderr,
    )
    table = demo_table(rows)
    if args.json:
        _print_json(table)
    else:
        print(format_table(table, args.runs))
    return 0


def metrics(args) -> int:
    from ..core.metrics import trial_metrics
    from .trialfile import read_ticks

    geometry = _geometry(args.protocol)
    df = read_ticks(Path(args.file))
    m = trial_metrics(df["t"], df["x_veh"], df["v_veh"], df["y_ped"], df["v_ped"], geometry)
    if args.json:
        print(json.dumps(json_safe(m)))
    else:
        for k in ("T_end", "TTC_avg", "DST_avg"):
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
    return 0


def analyze_ratings(args) -> int:
    from . import analysis

    result = analysis.ratings(Path(args.file))
    _print_json(result) if args.json else print(analysis.format_ratings(result))
    return 0


def analyze_trials(args) -> int:
    from . import analysis

    result = analysis.trials(Path(args.file), per_participant=args.per_participant)
    _print_json(result) if args.json else print(analysis.format_trials(result))
    return 0


def _engine(args) -> dict:
    if args.workers < 1:
        raise ValueError(f"--workers {args.workers}: expected at least 1")
    if args.scheduler and args.engine != "dask":
        raise ValueError("--scheduler needs --engine dask")
    return {"workers": args.workers, "engine": args.engine, "scheduler": args.scheduler}


def simulate_study(args) -> int:
    from .virtual import simulate_study

    r = simulate_study(
        Path(args.protocol), args.participants, Path(args.data), seed=args.seed, progress=sys.stderr, **_engine(args)
    )
    rate = 60.0 * r["trials_run"] / r["seconds"] if r["seconds"] > 0 else float("nan")
    print(
        f"{r['participants']} participants in {r['data']}: {r['run_now']} run now, {r['skipped']} already done; "
        f"{r['trials_run']} trials in {r['seconds']:.1f} s ({rate:.0f} trials/min, {args.workers} workers, "
        f"engine {args.engine})"
    )
    print(f"next: experiment analyze {r['data']} --out {Path(r['data']) / 'report'}")
    return 0
