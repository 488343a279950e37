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
from .messages import json_safe


def key_values(items: list[str] | None, flag: str, parse: bool = True) -> dict:
    """KEY=VALUE options as a mapping; values read as YAML scalars (numbers, true/false)."""
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"{flag} {item!r}: expected KEY=VALUE")
        out[key.strip()] = yaml.safe_load(value) if parse else value.strip()
    return out


def print_json(obj) -> None:
    print(json.dumps(json_safe(obj), indent=2))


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
        print(json.dumps(json_safe(m)))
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
    values.update(key_values(args.param, "--param"))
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


def cmd_exclude(args) -> int:
    from .store import open_participant

    with open_participant(Path(args.data), args.id) as st:
        if args.undo:
            st.set_exclusion(None)
            print(f"{args.id}: exclusion removed")
        else:
            st.set_exclusion(args.reason)
            print(f"{args.id}: excluded from the subjective analysis ({args.reason.strip()})")
    return 0


def cmd_analyze_store(args) -> int:
    from .report import analyze_store

    summary = analyze_store(Path(args.data_dir), Path(args.out), progress=sys.stderr)
    print(f"report: {Path(args.out) / 'report.html'} ({summary['participants']} participants, "
          f"{summary['excluded']} excluded from the subjective analysis)")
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


def _endpoints(args, hub: bool):
    from . import bus

    mode = args.mode or ("peer" if hub else "client")
    if hub:
        return bus.Endpoints.hub(args.listen or (), args.connect or (), mode)
    return bus.Endpoints.node(args.connect or (), args.listen or (), mode)


def _add_bus_flags(p, hub: bool) -> None:
    p.add_argument("--rig", default="lab", help="rig name in the keys hil/<rig>/... (default lab)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on" + (" (default tcp/127.0.0.1:7447)" if hub else ""))
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to" + ("" if hub else " (default tcp/127.0.0.1:7447)"))
    p.add_argument("--mode", choices=("peer", "client", "router"),
                   help=f"Zenoh mode (default {'peer' if hub else 'client'})")


def cmd_loop(args) -> int:
    from .algorithms import NAMES
    from .nodes import LoopConfig, run_loop_node
    from .runtime import Watchdog

    cfg = LoopConfig(rig=args.rig, tracker_device=args.tracker_device, joystick_device=args.joystick_device,
                     watchdog=Watchdog(args.tracker_timeout, args.joystick_timeout))
    run_loop_node(cfg, _endpoints(args, hub=True), preload=() if args.no_preload else NAMES,
                  realtime=not args.no_realtime)
    return 0


def cmd_sim_participant(args) -> int:
    from .nodes import run_sim_participant

    counts = run_sim_participant(args.scenario, args.seed, args.rig, _endpoints(args, hub=False), args.device,
                                 duration=args.duration, stop_tracker_after=args.stop_tracker_after)
    print(json.dumps(counts), file=sys.stderr)
    return 0


def cmd_record(args) -> int:
    from .nodes import run_recorder

    run_recorder(args.rig, _endpoints(args, hub=False), args.out, duration=args.duration)
    return 0


def cmd_trial(args) -> int:
    from . import bus
    from .bus import ask

    req: dict = {"command": args.action}
    if args.action == "start":
        values = key_values(args.param, "--param")
        req.update(algorithm=args.algorithm, scenario=args.scenario or "", color=args.color or "",
                   trial_id=args.trial_id or "", parameters=values)
    with bus.session(_endpoints(args, hub=False), say=lambda m: print(m, file=sys.stderr)) as s:
        reply = ask(s, bus.Keys(args.rig), req, timeout=args.timeout)
    print(json.dumps(reply, indent=2))
    return 0 if reply.get("ok") else 1


def cmd_bridge(args) -> int:
    from . import bridges
    from .config import build

    ep = _endpoints(args, hub=False)
    if args.device_kind == "gamepad":
        mapping = build(bridges.TriggerMapping, {k: v for k, v in {
            "source": args.source, "index": args.index, "released": args.released, "pressed": args.pressed,
            "dead_zone": args.dead_zone}.items() if v is not None}, "bridge gamepad")
        read = bridges.pygame_reader(args.joystick, mapping)
        if args.calibrate:
            print(f"press and release the {mapping.source} {mapping.index} fully for {args.calibrate:g} s ...")
            lo, hi, released, pressed = bridges.calibrate(read, args.calibrate)
            print(f"raw range {lo:.3f} .. {hi:.3f}: use --released {released:.3f} --pressed {pressed:.3f}")
            return 0
        counts = bridges.run_gamepad_bridge(read, mapping, args.rig, ep, args.device, duration=args.duration)
    else:
        counts = bridges.run_vive_bridge(bridges.openvr_reader(args.serial), args.rig, ep, args.device,
                                         duration=args.duration)
    print(json.dumps(counts), file=sys.stderr)
    return 0


def cmd_participant(args) -> int:
    from .protocol import load_protocol
    from .session import standing
    from .store import create_participant, open_participant, participants

    data = Path(args.data)
    if args.action == "new":
        if not args.protocol:
            raise ConfigError("participant new: --protocol FILE is required")
        demographics = {k: str(v) for k, v in key_values(args.demographic, "--demographic", parse=False).items()}
        protocol = load_protocol(Path(args.protocol))
        pid = create_participant(data, protocol, args.id, args.seed, args.index, demographics or None)
        with open_participant(data, pid) as st:
            p = st.meta("participant")
        print(f"created participant {pid} (index {p['index']}, seed {p['seed']}) for study {protocol.study}: "
              f"{protocol.n_trials} trials; data in {data / pid}")
        return 0
    ids = participants(data)
    if not ids:
        print(f"no participants in {data}")
        return 0
    print(f"{'id':10s} {'index':>5s} {'study':12s} {'trials':>9s} {'answers':>7s}  next")
    for pid in ids:
        with open_participant(data, pid, readonly=True) as st:
            r = standing(st)
        print(f"{pid:10s} {r['index']:>5d} {r['study']:12s} {r['complete']:>4d}/{r['trials']:<4d} "
              f"{r['answers']:>7d}  {r['next']}")
    return 0


def cmd_plan(args) -> int:
    from .plan import PlannedTrial, plan_json
    from .store import open_participant

    with open_participant(Path(args.data), args.id, readonly=True) as st:
        p = st.meta("participant")
        trials = [PlannedTrial(**t) for t in st.meta("plan")]
        key = st.color_key() if args.unblind else None
    obj = plan_json(p["id"], p["seed"], trials, key)
    if args.json:
        print(json.dumps(obj, indent=2))
        return 0
    print(f"plan of {p['id']} (index {p['index']}, seed {p['seed']}){' — UNBLINDED' if key else ''}")
    for t in obj["trials"]:
        print(f"  {t['index']:3d}  block {t['block']}  {t['scenario']:18s} {t['color']:6s}{t.get('algorithm', '')}")
    return 0


def cmd_export(args) -> int:
    from .export import export
    from .store import open_participant

    with open_participant(Path(args.data), args.id, readonly=True) as st:
        for path in export(st, args.format, Path(args.out), unblind=args.unblind):
            print(path)
    return 0


def cmd_run(args) -> int:
    from .console import AutoUI, TerminalUI
    from .session import SimExecutor, free_disk_ok, participant_protocol, run_session
    from .store import open_participant

    data = Path(args.data)
    with open_participant(data, args.id) as store:
        protocol = participant_protocol(store)
        ok, msg = free_disk_ok(data)
        print(("✓ " if ok else "✗ ") + msg)
        if not ok:
            return 1
        sim = args.inputs == "sim"
        ui = AutoUI(protocol, store, pace=args.pace) if sim else TerminalUI(protocol, auto_start=args.yes)
        if args.clock == "sim":
            if not sim:
                raise ConfigError("--clock sim needs --inputs sim: real devices run in real time")
            return 0 if run_session(store, protocol, SimExecutor(protocol), ui, say=ui.say) in ("done", "quit") else 1
        from .live import live_session

        return live_session(store, protocol, ui, args)


def cmd_bench_bus(args) -> int:
    from .benchbus import bench_bus

    r = bench_bus(args.seconds)
    if args.json:
        print(json.dumps({k: r[k] for k in ("latency_ms", "samples", "lost", "period_jitter_ms",
                                             "deadline_misses")}))
    else:
        lat, jit = r["latency_ms"], r["period_jitter_ms"]
        print(f"tracker samples   {r['samples']} sent at 90 Hz, {r['lost']} lost")
        print(f"latency ms        median {lat['median']:.3f}   p99 {lat['p99']:.3f}   max {lat['max']:.3f}"
              "   (publish -> arrival in the loop process)")
        print(f"period jitter ms  median {jit['median']:.3f}   p99 {jit['p99']:.3f}   max {jit['max']:.3f}"
              f"   over {r['loop_ticks']} loop ticks")
        print(f"deadline misses   {r['deadline_misses']}")
    return 0


def parser() -> argparse.ArgumentParser:
    from .algorithms import NAMES
    from .simulate import BEHAVIOURS, SCENARIOS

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

    lp = sub.add_parser("loop", help="the real-time decision loop node (the rig's Zenoh hub)")
    _add_bus_flags(lp, hub=True)
    lp.add_argument("--tracker-device", help="take the tracker only from this device (default: the first heard)")
    lp.add_argument("--joystick-device", help="take the joystick only from this device")
    lp.add_argument("--tracker-timeout", type=float, default=0.1, help="watchdog: tracker silence [s] (0.1)")
    lp.add_argument("--joystick-timeout", type=float, default=0.5, help="watchdog: joystick silence [s] (0.5)")
    lp.add_argument("--no-preload", action="store_true", help="build the solvers at the first trial, not now")
    lp.add_argument("--no-realtime", action="store_true", help="do not ask for real-time (SCHED_FIFO) scheduling")
    lp.set_defaults(func=cmd_loop)

    sp = sub.add_parser("sim-participant", help="a simulated participant publishing tracker and joystick at 90 Hz")
    sp.add_argument("--scenario", choices=BEHAVIOURS + ("follow",), required=True,
                    help="how to behave; follow: as each trial_started event says")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--device", default="sim", help="device name in the keys (default sim)")
    sp.add_argument("--duration", type=float, help="stop after this many seconds (default: until interrupted)")
    sp.add_argument("--stop-tracker-after", type=float, help=argparse.SUPPRESS)
    _add_bus_flags(sp, hub=False)
    sp.set_defaults(func=cmd_sim_participant)

    br = sub.add_parser("bridge", help="publish a real device: a gamepad trigger or a Vive tracker")
    brs = br.add_subparsers(dest="device_kind", required=True)
    gp = brs.add_parser("gamepad", help="an SDL joystick axis or button as the crossing intention (pygame)")
    gp.add_argument("--joystick", type=int, default=0, help="SDL joystick number (default 0)")
    gp.add_argument("--source", choices=("axis", "button"))
    gp.add_argument("--index", type=int, help="axis or button number (default axis 5)")
    gp.add_argument("--released", type=float, help="raw value when released (see --calibrate)")
    gp.add_argument("--pressed", type=float, help="raw value when fully pressed")
    gp.add_argument("--dead-zone", type=float)
    gp.add_argument("--calibrate", type=float, metavar="SECONDS", help="print the raw range seen, then exit")
    gp.add_argument("--device", default="gamepad")
    gp.add_argument("--duration", type=float)
    _add_bus_flags(gp, hub=False)
    gp.set_defaults(func=cmd_bridge)
    vv = brs.add_parser("vive", help="a Vive tracker's pose through OpenVR (SteamVR must run)")
    vv.add_argument("--serial", help="the tracker's serial number (default: the first tracker)")
    vv.add_argument("--device", default="vive")
    vv.add_argument("--duration", type=float)
    _add_bus_flags(vv, hub=False)
    vv.set_defaults(func=cmd_bridge)

    rc = sub.add_parser("record", help="store every tick and event of a rig's trials in a store file")
    rc.add_argument("--out", required=True, help="SQLite store file (created if missing)")
    rc.add_argument("--duration", type=float, help="stop after this many seconds")
    _add_bus_flags(rc, hub=False)
    rc.set_defaults(func=cmd_record)

    tr = sub.add_parser("trial", help="start, stop or ask a loop node about a trial")
    tr.add_argument("action", choices=("start", "stop", "status"))
    tr.add_argument("--algorithm", choices=NAMES, default="nia")
    tr.add_argument("--scenario", choices=SCENARIOS)
    tr.add_argument("--color", choices=("red", "green", "blue"))
    tr.add_argument("--trial-id")
    tr.add_argument("--param", action="append", metavar="KEY=VALUE")
    tr.add_argument("--timeout", type=float, default=10.0)
    _add_bus_flags(tr, hub=False)
    tr.set_defaults(func=cmd_trial)

    bb = bsub.add_parser("bus", help="90 Hz tracker stream into a loop node in another process, over Zenoh")
    bb.add_argument("--seconds", type=float, default=60.0)
    bb.add_argument("--json", action="store_true")
    bb.set_defaults(func=cmd_bench_bus)

    pa = sub.add_parser("participant", help="create or list participants")
    pa.add_argument("action", choices=("new", "list"))
    pa.add_argument("--protocol", help="study protocol YAML (new)")
    pa.add_argument("--id", help="participant id (default: the next free P01, P02, ...)")
    pa.add_argument("--seed", type=int, help="plan seed (default: the protocol's)")
    pa.add_argument("--index", type=int, help="counterbalancing index (default: participants so far)")
    pa.add_argument("--demographic", action="append", metavar="KEY=VALUE", help="kept apart from the data")
    pa.add_argument("--data", default="participants", help="data directory (default participants/)")
    pa.set_defaults(func=cmd_participant)

    pl = sub.add_parser("plan", help="show a participant's plan (colors only unless --unblind)")
    pl.add_argument("id")
    pl.add_argument("--json", action="store_true")
    pl.add_argument("--unblind", action="store_true", help="also show which algorithm each color hides")
    pl.add_argument("--data", default="participants")
    pl.set_defaults(func=cmd_plan)

    ru = sub.add_parser("run", help="run (or resume) a participant's session")
    ru.add_argument("id")
    ru.add_argument("--inputs", choices=("zenoh", "sim"), default="zenoh",
                    help="devices over Zenoh (default), or a simulated participant")
    ru.add_argument("--clock", choices=("real", "sim"), default="real",
                    help="real time (default), or as fast as possible (needs --inputs sim)")
    ru.add_argument("--no-view", action="store_true", help="no browser view")
    ru.add_argument("--yes", action="store_true",
                    help="start each trial without waiting for Enter (questionnaires are still typed)")
    ru.add_argument("--pace", type=float, default=0.0, help=argparse.SUPPRESS)
    ru.add_argument("--data", default="participants")
    _add_bus_flags(ru, hub=False)
    ru.set_defaults(func=cmd_run)

    ex = sub.add_parser("export", help="write a participant's data as tidy tables")
    ex.add_argument("id")
    ex.add_argument("--format", choices=("csv", "parquet"), default="csv")
    ex.add_argument("--out", required=True)
    ex.add_argument("--unblind", action="store_true", help="add the algorithm behind each color")
    ex.add_argument("--data", default="participants")
    ex.set_defaults(func=cmd_export)

    xc = sub.add_parser("exclude", help="exclude a participant from the subjective analysis, with a reason")
    xc.add_argument("id")
    xc.add_argument("--reason", help="why (recorded), e.g. 'could not recall which color was which'")
    xc.add_argument("--undo", action="store_true", help="remove the exclusion")
    xc.add_argument("--data", default="participants")
    xc.set_defaults(func=cmd_exclude)

    a = sub.add_parser("analyze", help="statistics of the paper (SPEC §11): from the store, or from a CSV")
    asub = a.add_subparsers(dest="analysis", required=True)
    ad = asub.add_parser("store", help="the paper's tables, tests and plots from a participant data directory "
                                       "(also: experiment analyze DATA_DIR --out DIR)")
    ad.add_argument("data_dir", help="participant data directory (e.g. participants/)")
    ad.add_argument("--out", required=True, help="directory for tables, plots, summary.json and report.html")
    ad.set_defaults(func=cmd_analyze_store)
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
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) >= 2 and argv[0] == "analyze" and argv[1] not in ("ratings", "trials", "store", "-h", "--help"):
        argv.insert(1, "store")  # `experiment analyze DATA_DIR --out DIR`
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError, OSError, RuntimeError) as e:  # OSError: missing or existing files, no hub
        print(f"experiment: error: {e}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, EOFError):  # Ctrl-C or a closed terminal: what was committed stays
        print("\nexperiment: interrupted; run the same command again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
