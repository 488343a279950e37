"""Commands of the benchmarks: the loop's ticks headless, the bus between processes."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from ..core.params import key_values
from ..wire.flags import count, seconds


def add_bench(sub) -> None:
    b = sub.add_parser("bench", help="benchmarks")
    bsub = b.add_subparsers(dest="bench", required=True)
    _add_loop(bsub)
    _add_throughput(bsub)
    _add_bus(bsub)
    _add_view(bsub)


def _add_loop(bsub) -> None:
    from ..core.algorithms import NAMES
    from ..core.group import MAX_COMPANIONS

    MAX_PEDESTRIANS = MAX_COMPANIONS + 1

    bl = bsub.add_parser("loop", help="time the decision loop's ticks in closed loop, headless")
    bl.add_argument("--algorithm", choices=NAMES, required=True)
    bl.add_argument("--ticks", type=count(1), default=54000, help="ticks to run (default 54000 = 10 min at 90 Hz)")
    bl.add_argument("--params", help="YAML parameter file for the algorithm")
    bl.add_argument(
        "--param",
        action="append",
        metavar="KEY=VALUE",
        help="override one parameter, e.g. --param solver=ipopt (repeatable)",
    )
    bl.add_argument("--seed", type=count(0), default=0)
    bl.add_argument(
        "--load",
        type=count(0),
        nargs="?",
        const=os.cpu_count() or 1,
        default=0,
        help="N busy processes at normal priority beside the loop (without N: one per core)",
    )
    bl.add_argument(
        "--decision-delay",
        type=count(0),
        default=2,
        metavar="D",
        help="the trial's decision_delay: IAMPDM solves beside the ticks, its decision applied D ticks later, "
        "ticks then at 90 Hz (default 2, a protocol's; 0: within the tick, paced at half the CPU)",
    )
    bl.add_argument(
        "--platoon",
        type=count(0),
        default=0,
        metavar="N",
        help="N other road users beside the vehicle: a platoon on a second lane, the other way, timed against "
        "the same people's trials on that street without it (default 0)",
    )
    bl.add_argument(
        "--pedestrians",
        type=count(1),
        choices=range(1, MAX_PEDESTRIANS + 1),
        default=1,
        metavar="N",
        help="pedestrians in each interaction: the paper's scenarios with 1 (default), the group scripts "
        f"(a leader and followers, decided and hesitant, opposite kerbs, a late joiner) with 2 to {MAX_PEDESTRIANS}",
    )
    bl.add_argument("--json", action="store_true")
    bl.set_defaults(func=bench_loop)


def bench_loop(args) -> int:
    from ..core.algorithms import parameters
    from .loop import bench_loop

    values = {}
    if args.params:
        from ..study.protocol import load_parameter_file

        values = dataclasses.asdict(load_parameter_file(Path(args.params), args.algorithm))
    values.update(key_values(args.param, "--param"))
    prm = parameters(args.algorithm, values, "--param")
    r = bench_loop(
        args.algorithm,
        args.ticks,
        prm,
        args.seed,
        args.load,
        args.decision_delay,
        platoon_of=args.platoon,
        pedestrians=args.pedestrians,
    )
    if args.json:
        print(
            json.dumps(
                {
                    k: r[k]
                    for k in (
                        "algorithm",
                        "ticks",
                        "load",
                        "decision_delay",
                        "platoon",
                        "pedestrians",
                        "without_platoon",
                        "tick_ms",
                        "cpu_ms",
                        "own_ms",
                        "stopped",
                        "deadline_misses",
                        "own_max_ms",
                        "own_deadline_misses",
                        "machine_pauses",
                        "solver_failures",
                        "fallbacks",
                    )
                }
            )
        )
    else:
        t = r["tick_ms"]
        print(f"algorithm        {r['algorithm']}")
        print(f"ticks            {r['ticks']}  ({r['interacting_ticks']} inside an interaction, {r['trials']} trials)")
        c, o, st = r["cpu_ms"], r["own_ms"], r["stopped"]
        print(f"load             {r['load']} busy processes at normal priority beside the loop")
        print(f"decision delay   {r['decision_delay']} ticks")
        print(f"other road users {r['platoon']}")
        print(f"pedestrians      {r['pedestrians']} in each interaction")
        if w := r["without_platoon"]:  # the same people's trials on the same street, without the platoon
            wt, wo = w["tick_ms"], w["own_ms"]
            print(
                f"  without them    wall median {wt['median']:.3f}   p99 {wt['p99']:.3f}   max {wt['max']:.3f};"
                f" own max {wo['max']:.3f} ({w['trials']} trials; with them: p99 {t['p99'] - wt['p99']:+.3f} ms,"
                f" {100 * (t['p99'] / wt['p99'] - 1):+.0f} %)"
            )
        print(f"tick wall ms     median {t['median']:.3f}   p99 {t['p99']:.3f}   max {t['max']:.3f}")
        print(
            f"tick CPU ms      median {c['median']:.3f}   p99 {c['p99']:.3f}   max {c['max']:.3f}  (the loop's thread)"
        )
        print(f"tick own ms      median {o['median']:.3f}   p99 {o['p99']:.3f}   max {o['max']:.3f}  (wall less stops)")
        print(
            f"stopped          by the kernel {st['by_kernel']} ticks ({st['by_kernel_ms']:.1f} ms waiting runnable), "
            f"by the host {st['by_host']} ticks ({st['by_host_ms']:.1f} ms; {r['machine_pauses']} machine pauses)"
        )
        print(f"deadline misses  {r['deadline_misses']} (wall > {1000 / 90:.1f} ms); own {r['own_deadline_misses']}")
        print(f"solver failures  {r['solver_failures']}")
        print(f"fallbacks        {r['fallbacks']}  ({100 * r['fallbacks'] / r['ticks']:.3f} % of ticks)")
        slowest = (f"{e['ms']:.2f} ms {e['status']} ({e['iterations']} it)" for e in r["slowest"])
        print("slowest ticks    " + "; ".join(slowest))
    return 0


def _add_bus(bsub) -> None:
    bb = bsub.add_parser("bus", help="90 Hz tracker stream into a loop node in another process, over Zenoh")
    bb.add_argument("--seconds", type=seconds, default=60.0)
    bb.add_argument("--json", action="store_true")
    bb.set_defaults(func=bench_bus)


def bench_bus(args) -> int:
    from .bus import bench_bus

    r = bench_bus(args.seconds)
    if args.json:
        keys = (
            "latency_ms",
            "samples",
            "lost",
            "publisher_missed",
            "period_jitter_ms",
            "deadline_misses",
            "misses_outside_pauses",
            "machine_pauses",
            "stolen_ms",
        )
        print(json.dumps({k: r[k] for k in keys}))
    else:
        lat, jit = r["latency_ms"], r["period_jitter_ms"]
        print(
            f"tracker samples   {r['samples']} sent at 90 Hz, {r['lost']} lost"
            f" ({r['publisher_missed']} publisher deadlines missed)"
        )
        print(
            f"latency ms        median {lat['median']:.3f}   p99 {lat['p99']:.3f}   max {lat['max']:.3f}"
            "   (publish -> arrival in the loop process)"
        )
        print(
            f"period jitter ms  median {jit['median']:.3f}   p99 {jit['p99']:.3f}   max {jit['max']:.3f}"
            f"   over {r['loop_ticks']} loop ticks"
        )
        mp = r["machine_pauses"]
        print(f"deadline misses   {r['deadline_misses']}, {r['misses_outside_pauses']} outside the machine's pauses")
        print(
            f"machine           {mp['n']} pauses of all its CPUs (longest {mp['longest_ms']:.0f} ms,"
            f" {mp['total_ms']:.0f} ms in all); load {r['load']:.2f};"
            f" {r['stolen_ms']:.0f} ms of steal time"
        )
    return 0


def _add_throughput(bsub) -> None:
    bt = bsub.add_parser("throughput", help="closed-loop trials per minute of a virtual study with 1, 2, ... workers")
    bt.add_argument("--workers", default="1,2", help="worker counts to compare (default 1,2)")
    bt.add_argument("--participants", type=count(1), default=8, help="simulated participants per run (default 8)")
    bt.add_argument("--protocol", help="study protocol (default protocols/varga2026.yaml)")
    bt.add_argument("--seed", type=count(0))
    bt.add_argument("--json", action="store_true")
    bt.set_defaults(func=bench_throughput)


def bench_throughput(args) -> int:
    from .throughput import PROTOCOL, bench_throughput

    try:
        workers = [int(w) for w in args.workers.split(",")]
    except ValueError:
        raise ValueError(f"--workers {args.workers!r}: expected worker counts like 1,2") from None
    if not workers or min(workers) < 1:
        raise ValueError(f"--workers {args.workers!r}: expected worker counts of at least 1, like 1,2")
    if args.participants < 1:
        raise ValueError(f"--participants {args.participants}: expected at least 1")
    r = bench_throughput(workers, args.participants, Path(args.protocol) if args.protocol else PROTOCOL, args.seed)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"virtual study: {r['participants']} participants of {r['protocol']} ({r['cpus']} CPUs)")
    for run in r["runs"]:
        print(
            f"workers {run['workers']}:  {run['trials']} trials in {run['seconds']:6.1f} s   "
            f"{run['trials_per_min']:7.0f} trials/min   ×{run['speedup']:.2f}"
        )
    return 0


def _add_view(bsub) -> None:
    bv = bsub.add_parser("view", help="tracker sample to the frame that shows it, in a headless Chromium")
    bv.add_argument("--seconds", type=seconds, default=20.0, help="how long the tracker streams (default 20)")
    bv.add_argument("--screen", help="a wall screen file: measure the head-coupled camera (default: monitor camera)")
    bv.add_argument("--json", action="store_true")
    bv.set_defaults(func=bench_view)


def bench_view(args) -> int:
    from .view import bench_view as run

    r = run(args.seconds, args.screen)
    if args.json:
        print(json.dumps(r))
    else:
        lat = r["latency_ms"]
        print(f"camera            {r['camera']}, viewport {r['viewport'][0]}×{r['viewport'][1]}")
        print(f"tracker → frame   median {lat['median']:.1f} ms   p95 {lat['p95']:.1f} ms   max {lat['max']:.1f} ms")
        print(
            f"frames            {lat['n']} showing a new sample ({r['frames_per_s']:.1f} per s); "
            f"{r['samples_shown']} of {r['samples']} samples drawn"
        )
    return 0
