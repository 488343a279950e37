"""The ``experiment`` command: argument parsing only; the work is in the modules."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import yaml

from .config import ConfigError


def _json_safe(obj):
    """NaN and inf are not JSON: they become null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def print_json(obj) -> None:
    print(json.dumps(_json_safe(obj), indent=2))


def cmd_demo(args) -> int:
    from .demo import demo_table, format_table, run_demo

    rows = run_demo(runs=args.runs, algorithms=args.algorithm, scenarios=args.scenario, seed=args.seed,
                    progress=None if args.json else sys.stderr)
    table = demo_table(rows)
    if args.json:
        print_json(table)
    else:
        print(format_table(table, args.runs))
    return 0


def cmd_metrics(args) -> int:
    from .metrics import trial_metrics
    from .trialfile import read_ticks

    geometry = _geometry(args.protocol)
    df = read_ticks(Path(args.file))
    m = trial_metrics(df["t"], df["x_veh"], df["v_veh"], df["y_ped"], df["v_ped"], geometry)
    if args.json:
        print(json.dumps(_json_safe(m)))
    else:
        for k in ("T_end", "TTC_avg", "DST_avg"):
            v = m[k]
            print(f"{k:8s} {'n/a (no agent left the collision zone)' if math.isnan(v) else f'{v:.3f}'}")
    return 0


def _geometry(protocol: str | None):
    from .scene import Geometry

    if protocol is None:
        return Geometry()
    from .protocol import load_geometry

    return load_geometry(Path(protocol))


def cmd_bench_loop(args) -> int:
    from .bench import bench_loop

    from .algorithms import parameters

    values = {}
    if args.params:
        from .protocol import load_parameter_file

        values = dataclasses.asdict(load_parameter_file(Path(args.params), args.algorithm))
    for item in args.param or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--param {item!r}: expected KEY=VALUE")
        values[key.strip()] = yaml.safe_load(value)
    r = bench_loop(args.algorithm, args.ticks, parameters(args.algorithm, values, "--param"), seed=args.seed)
    if args.json:
        print(json.dumps({k: r[k] for k in ("algorithm", "ticks", "tick_ms", "deadline_misses",
                                             "solver_failures", "fallbacks")}))
    else:
        t = r["tick_ms"]
        print(f"algorithm        {r['algorithm']}")
        print(f"ticks            {r['ticks']}  ({r['interacting_ticks']} inside an interaction, {r['trials']} trials)")
        print(f"tick compute ms  median {t['median']:.3f}   p99 {t['p99']:.3f}   max {t['max']:.3f}")
        print(f"deadline misses  {r['deadline_misses']}  (compute > {1000 / 90:.1f} ms)")
        print(f"solver failures  {r['solver_failures']}")
        print(f"fallbacks        {r['fallbacks']}  ({100 * r['fallbacks'] / r['ticks']:.3f} % of ticks)")
    return 0


def cmd_analyze_ratings(args) -> int:
    from . import analysis

    result = analysis.ratings(Path(args.file))
    print_json(result) if args.json else print(analysis.format_ratings(result))
    return 0


def cmd_analyze_trials(args) -> int:
    from . import analysis

    result = analysis.trials(Path(args.file), per_participant=args.per_participant)
    print_json(result) if args.json else print(analysis.format_trials(result))
    return 0


def parser() -> argparse.ArgumentParser:
    from .algorithms import NAMES
    from .simulate import SCENARIOS

    p = argparse.ArgumentParser(prog="experiment", description=(
        "Runtime for human-in-the-loop pedestrian–automated-vehicle crossing experiments."))
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="closed-loop demo: every algorithm in every scenario with simulated pedestrians")
    d.add_argument("--runs", type=int, default=30, help="simulated pedestrians per algorithm × scenario (default 30)")
    d.add_argument("--algorithm", action="append", choices=NAMES, help="only this algorithm (repeatable)")
    d.add_argument("--scenario", action="append", choices=SCENARIOS, help="only this scenario (repeatable)")
    d.add_argument("--seed", type=int, default=0, help="first simulated person's seed")
    d.add_argument("--json", action="store_true", help="print the table as JSON")
    d.set_defaults(func=cmd_demo)

    m = sub.add_parser("metrics", help="T_end, TTC_avg and DST_avg of one trial's ticks (CSV or Parquet)")
    m.add_argument("file", help="ticks with at least the columns t, x_veh, v_veh, y_ped, v_ped")
    m.add_argument("--protocol", help="protocol YAML whose geometry to use (SPEC defaults without)")
    m.add_argument("--json", action="store_true", help="one JSON object with T_end, TTC_avg, DST_avg")
    m.set_defaults(func=cmd_metrics)

    b = sub.add_parser("bench", help="benchmarks")
    bsub = b.add_subparsers(dest="bench", required=True)
    bl = bsub.add_parser("loop", help="time the decision loop's ticks in closed loop, headless")
    bl.add_argument("--algorithm", choices=NAMES, required=True)
    bl.add_argument("--ticks", type=int, default=54000, help="ticks to run (default 54000 = 10 min at 90 Hz)")
    bl.add_argument("--params", help="YAML parameter file for the algorithm")
    bl.add_argument("--param", action="append", metavar="KEY=VALUE",
                    help="override one parameter, e.g. --param solver=ipopt (repeatable)")
    bl.add_argument("--seed", type=int, default=0)
    bl.add_argument("--json", action="store_true")
    bl.set_defaults(func=cmd_bench_loop)

    a = sub.add_parser("analyze", help="statistics of the paper (SPEC §11)")
    asub = a.add_subparsers(dest="analysis", required=True)
    ar = asub.add_parser("ratings", help="ratings per algorithm: CSV with participant, algorithm, score")
    ar.add_argument("file")
    ar.add_argument("--json", action="store_true")
    ar.set_defaults(func=cmd_analyze_ratings)
    at = asub.add_parser("trials", help="objective metrics: CSV with participant, scenario, algorithm, "
                                        "T_end, TTC_avg, DST_avg")
    at.add_argument("file")
    at.add_argument("--per-participant", action="store_true", help="analyse participant means, not trials")
    at.add_argument("--json", action="store_true")
    at.set_defaults(func=cmd_analyze_trials)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError, FileNotFoundError) as e:
        print(f"experiment: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
