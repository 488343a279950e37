"""The ``experiment`` command: argument parsing only; the work is in the modules."""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sqlite3
import sys

from .core.params import ConfigError
from .lab.arguments import add_lab_commands
from .lab.children import Terminated, install_signal_handlers
from .wire.flags import add_bus_flags, answer_delay, count, playback_speed, port, seconds, trial_time


def _add_engine_flags(p) -> None:
    p.add_argument("--workers", type=count(1), default=2, help="worker processes (default 2)")
    p.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="local process pool (default), or Dask: a local cluster, or --scheduler's",
    )
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler to use, e.g. tcp://10.0.0.5:8786")


def parser() -> argparse.ArgumentParser:
    from .core.algorithms import NAMES
    from .core.people import SCENARIOS

    p = argparse.ArgumentParser(
        prog="experiment",
        description=("Runtime for human-in-the-loop pedestrian–automated-vehicle crossing experiments."),
    )
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser(
        "demo",
        help="a live session with a simulated participant, both browser views; --headless: the closed-loop table",
    )
    d.add_argument("--protocol", help="study protocol (default protocols/pilot.yaml)")
    d.add_argument("--participant-port", type=port, default=8080, help="port of the participant's page (8080)")
    d.add_argument("--monitor-port", type=port, default=8081, help="port of the experimenter's monitor (8081)")
    d.add_argument("--host", default="127.0.0.1", help="address the pages are served on (default 127.0.0.1)")
    d.add_argument("--insecure", action="store_true", help="allow --host beyond loopback: plain HTTP pages")
    d.add_argument("--screen", help="show the participant's page head-coupled on this wall screen (YAML)")
    d.add_argument("--data", help="data directory (default: a fresh temporary one)")
    d.add_argument("--headless", action="store_true", help="no session: every algorithm in every scenario, a table")
    d.add_argument("--runs", type=count(1), help="--headless: pedestrians per algorithm × scenario (30)")
    d.add_argument("--algorithm", action="append", choices=NAMES, help="--headless: only this algorithm (repeatable)")
    d.add_argument("--scenario", action="append", choices=SCENARIOS, help="--headless: only this scenario (repeatable)")
    d.add_argument("--seed", type=count(0), help="--headless: first simulated person's seed (0)")
    d.add_argument("--params", help="parameter file of the algorithms (e.g. from experiment tune)")
    d.add_argument(
        "--defaults-only",
        action="store_true",
        help="--headless: leave out the rows of the paper's own forms (iampdm safety_cost: paper, rbdm rules: paper)",
    )
    d.add_argument("--json", action="store_true", help="print the result as one JSON object")
    d.set_defaults(func="sim.commands:demo")

    m = sub.add_parser("metrics", help="T_end, TTC_avg and DST_avg of one trial's ticks (CSV or Parquet)")
    m.add_argument("file", help="ticks with at least the columns t, x_veh, v_veh, y_ped, v_ped")
    m.add_argument("--protocol", help="protocol YAML whose geometry to use (SPEC defaults without)")
    m.add_argument("--trial", help="the trial's rows of an export holding many (its 'trial' column)")
    m.add_argument("--json", action="store_true", help="one JSON object with T_end, TTC_avg, DST_avg")
    m.set_defaults(func="analysis.commands:metrics")

    rp = sub.add_parser(
        "replay",
        help="replay recorded trials through the loop and compare every tick (or try another algorithm on them)",
        description="Feeds the inputs the loop consumed at each recorded tick through the same step, headless, "
        "and compares every decision and state with the recording (exit 1 if any trial differs).",
    )
    rp.add_argument("id", nargs="?", help="participant id (with --all: only this participant)")
    rp.add_argument(
        "--trial", help="trial number as `experiment plan` and the terminal print it (plan index + 1), or a trial id"
    )
    rp.add_argument("--all", action="store_true", help="every recorded trial of the participant, or of --data")
    rp.add_argument("--algorithm", choices=NAMES, help="counterfactual: drive the recorded pedestrian with this one")
    rp.add_argument("--params", help="counterfactual: YAML parameter file for the algorithm")
    rp.add_argument("--param", action="append", metavar="KEY=VALUE", help="counterfactual: override one parameter")
    rp.add_argument("--data", default="participants", help="data directory (default participants/)")
    rp.add_argument("--json", action="store_true")
    rp.add_argument("--unblind", action="store_true", help="name the algorithm behind each color (colors only without)")
    rp.add_argument("--view", action="store_true", help="play the trial into the participant's view and the monitor")
    rp.add_argument("--speed", type=playback_speed, default=1.0, help="--view: playback speed, 0.25 to 4 (default 1)")
    rp.add_argument("--start", type=trial_time, default=0.0, help="--view: trial time to start at [s] (default 0)")
    rp.add_argument("--participant-port", type=port, default=8080, help="--view: the participant's page (8080)")
    rp.add_argument("--monitor-port", type=port, default=8081, help="--view: the experimenter's monitor (8081)")
    rp.add_argument("--host", default="127.0.0.1", help="--view: address the pages are served on (127.0.0.1)")
    rp.add_argument("--insecure", action="store_true", help="--view: allow --host beyond loopback (plain HTTP)")
    rp.add_argument("--screen", help="--view: the participant's page head-coupled on this wall screen (YAML)")
    rp.set_defaults(func="replay.commands:replay")

    sh = sub.add_parser("show", help="a recorded trial's timeline: states, intention, zones, decisions, T_end")
    sh.add_argument("id", help="participant id")
    sh.add_argument(
        "--trial", required=True, help="trial number as `experiment plan` prints it (plan index + 1), or a trial id"
    )
    sh.add_argument("--out", help="FILE.png or FILE.html (default TRIAL_ID.png here)")
    sh.add_argument("--algorithm", choices=NAMES, help="also draw this algorithm's open-loop counterfactual")
    sh.add_argument("--params", help="... with this YAML parameter file")
    sh.add_argument("--param", action="append", metavar="KEY=VALUE", help="... with this parameter (repeatable)")
    sh.add_argument("--data", default="participants", help="data directory (default participants/)")
    sh.add_argument(
        "--unblind", action="store_true", help="name the algorithm and draw its own decisions (I*, a_cmd, statuses)"
    )
    sh.set_defaults(func="replay.commands:show")

    b = sub.add_parser("bench", help="benchmarks")
    bsub = b.add_subparsers(dest="bench", required=True)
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
    bl.add_argument("--json", action="store_true")
    bl.set_defaults(func="bench.commands:bench_loop")

    bt = bsub.add_parser("throughput", help="closed-loop trials per minute of a virtual study with 1, 2, ... workers")
    bt.add_argument("--workers", default="1,2", help="worker counts to compare (default 1,2)")
    bt.add_argument("--participants", type=count(1), default=8, help="simulated participants per run (default 8)")
    bt.add_argument("--protocol", help="study protocol (default protocols/varga2026.yaml)")
    bt.add_argument("--seed", type=count(0))
    bt.add_argument("--json", action="store_true")
    bt.set_defaults(func="bench.commands:bench_throughput")

    add_lab_commands(sub)

    rc = sub.add_parser("record", help="store every tick and event of a rig's trials in a store file")
    rc.add_argument("--out", required=True, help="SQLite store file (created if missing)")
    rc.add_argument("--duration", type=seconds, help="stop after this many seconds")
    add_bus_flags(rc, hub=False)
    rc.set_defaults(func="study.commands:record")

    vw = sub.add_parser("view", help="the browser views: the participant's page and the experimenter's monitor")
    vws = vw.add_subparsers(dest="view", required=True)
    vp = vws.add_parser(
        "participant", help="the street and the car as the participant sees them, and the questionnaires"
    )
    vp.add_argument("--host", default="127.0.0.1", help="address to serve the page on (default 127.0.0.1)")
    vp.add_argument("--port", type=port, default=8080, help="port of the page (default 8080)")
    vp.add_argument(
        "--screen", help="the rig's wall screen (YAML, e.g. protocols/screen.yaml): head-coupled projection"
    )
    vp.add_argument(
        "--align", action="store_true", help="the alignment page: floor grid, crosswalk, 1 m ticks, the wall's frame"
    )
    vp.add_argument("--protocol", help="--align: the study's protocol, for its geometry and calibration")
    add_bus_flags(vp, hub=False)
    vp.set_defaults(func="view.commands:participant")
    vm = vws.add_parser("monitor", help="the experimenter's monitor: bird's-eye view, live plots, timing, controls")
    vm.add_argument("--host", default="127.0.0.1", help="address to serve the page on (default 127.0.0.1)")
    vm.add_argument("--port", type=port, default=8081, help="port of the page (default 8081)")
    add_bus_flags(vm, hub=False)
    vm.set_defaults(func="view.commands:monitor")

    bb = bsub.add_parser("bus", help="90 Hz tracker stream into a loop node in another process, over Zenoh")
    bb.add_argument("--seconds", type=seconds, default=60.0)
    bb.add_argument("--json", action="store_true")
    bb.set_defaults(func="bench.commands:bench_bus")

    bv = bsub.add_parser("view", help="tracker sample to the frame that shows it, in a headless Chromium")
    bv.add_argument("--seconds", type=seconds, default=20.0, help="how long the tracker streams (default 20)")
    bv.add_argument("--screen", help="a wall screen file: measure the head-coupled camera (default: monitor camera)")
    bv.add_argument("--json", action="store_true")
    bv.set_defaults(func="bench.commands:bench_view")

    pa = sub.add_parser("participant", help="create or list participants")
    pa.add_argument("action", choices=("new", "list"))
    pa.add_argument("--protocol", help="study protocol YAML (new)")
    pa.add_argument("--id", help="participant id (default: the next free P01, P02, ...)")
    pa.add_argument("--seed", type=count(0), help="plan seed (default: the protocol's)")
    pa.add_argument("--index", type=count(0), help="counterbalancing index (default: participants so far)")
    pa.add_argument("--demographic", action="append", metavar="KEY=VALUE", help="kept apart from the data")
    pa.add_argument("--data", default="participants", help="data directory (default participants/)")
    pa.set_defaults(func="study.commands:participant")

    pl = sub.add_parser("plan", help="show a participant's plan (colors only unless --unblind)")
    pl.add_argument("id")
    pl.add_argument("--json", action="store_true")
    pl.add_argument("--unblind", action="store_true", help="also show which algorithm each color hides")
    pl.add_argument("--data", default="participants")
    pl.set_defaults(func="study.commands:plan")

    ru = sub.add_parser("run", help="run (or resume) a participant's session")
    ru.add_argument("id")
    ru.add_argument(
        "--inputs",
        choices=("zenoh", "sim"),
        default="zenoh",
        help="devices over Zenoh (default), or a simulated participant",
    )
    ru.add_argument(
        "--clock",
        choices=("real", "sim"),
        default="real",
        help="real time (default), or as fast as possible (needs --inputs sim)",
    )
    ru.add_argument(
        "--no-views",
        "--no-view",
        dest="no_views",
        action="store_true",
        help="--rehearse: do not start the views here; print the commands that start them",
    )
    ru.add_argument("--participant-port", type=port, default=8080, help="--rehearse: the participant's page (8080)")
    ru.add_argument("--monitor-port", type=port, default=8081, help="--rehearse: the experimenter's monitor (8081)")
    ru.add_argument("--screen", help="--rehearse: the participant's page head-coupled on this wall screen (YAML)")
    ru.add_argument(
        "--answers",
        choices=("browser", "terminal"),
        default="browser",
        help="questionnaires on the participant's page (default; typing them here still works) or typed here",
    )
    ru.add_argument(
        "--rehearse",
        action="store_true",
        help="with --inputs sim: the prompts, checks and questionnaires as with a person, a simulated one "
        "answering on the participant's page; starts both views here (--no-views: prints their commands)",
    )
    ru.add_argument(
        "--answer-delay",
        type=answer_delay,
        default=0.3,
        help="--inputs sim: seconds the simulated participant takes per answer (0.3); "
        "a long one leaves the page to a person",
    )
    ru.add_argument(
        "--unblind-monitor",
        action="store_true",
        help="let the experimenter's monitor show the algorithm behind each color (never the participant's page)",
    )
    ru.add_argument(
        "--yes", action="store_true", help="start each trial without waiting for Enter or the monitor's Start"
    )
    ru.add_argument("--pace", type=float, default=0.0, help=argparse.SUPPRESS)
    ru.add_argument("--data", default="participants")
    add_bus_flags(ru, hub=False)
    ru.set_defaults(func="study.commands:run")

    ex = sub.add_parser("export", help="write a participant's data as tidy tables, or each trial as an MCAP file")
    ex.add_argument("id")
    ex.add_argument(
        "--format",
        choices=("csv", "parquet", "mcap"),
        default="csv",
        help="csv, parquet: trials, ticks, answers, events tables; mcap: TRIAL_ID.mcap per trial (opens in Foxglove)",
    )
    ex.add_argument("--out", required=True)
    ex.add_argument("--unblind", action="store_true", help="add the algorithm behind each color")
    ex.add_argument("--data", default="participants")
    ex.set_defaults(func="study.commands:export")

    xc = sub.add_parser("exclude", help="exclude a participant from the subjective analysis, with a reason")
    xc.add_argument("id")
    xc.add_argument("--reason", help="why (recorded), e.g. 'could not recall which color was which'")
    xc.add_argument("--undo", action="store_true", help="remove the exclusion")
    xc.add_argument("--data", default="participants")
    xc.set_defaults(func="study.commands:exclude")

    vs = sub.add_parser(
        "simulate-study", help="a virtual study: N simulated participants through the session, into normal stores"
    )
    vs.add_argument("--protocol", required=True, help="study protocol YAML")
    vs.add_argument("--participants", type=count(1), required=True, metavar="N", help="how many simulated participants")
    vs.add_argument("--data", required=True, help="data directory for their stores (empty, or this study's)")
    vs.add_argument("--seed", type=count(0), help="the participants' seed: plans and traits (default: the protocol's)")
    _add_engine_flags(vs)
    vs.set_defaults(func="sim.commands:simulate_study")

    tu = sub.add_parser("tune", help="the paper's tuning loop: minimise J_glob over θ with simulated pedestrians")
    tu.add_argument("--algorithm", choices=NAMES, required=True)
    tu.add_argument(
        "--k", required=True, metavar="K1,K2,K3,K4", help="weights of J_glob (eq. 12): time, a², d_min, 1/TTC"
    )
    tu.add_argument("--scenarios", metavar="S1,S2", help=f"scenarios to tune on (default all: {','.join(SCENARIOS)})")
    tu.add_argument("--budget", type=count(1), default=200, metavar="EVALS", help="candidate evaluations (default 200)")
    tu.add_argument("--seed", type=count(0), default=0)
    tu.add_argument(
        "--out", required=True, metavar="PARAMS.yaml", help="the tuned parameter file (with a journal beside)"
    )
    tu.add_argument("--optimizer", choices=("cmaes", "pso"), default="cmaes", help="CMA-ES (default) or particle swarm")
    tu.add_argument(
        "--people", type=count(1), default=2, help="simulated pedestrians per scenario and candidate (default 2)"
    )
    tu.add_argument(
        "--held-out", type=count(1), default=10, help="held-out pedestrians per scenario for the report (10)"
    )
    tu.add_argument("--params", help="start from this parameter file (default: the defaults)")
    tu.add_argument("--range", action="append", metavar="KEY=LO:HI", help="search box of one parameter (repeatable)")
    tu.add_argument("--population", type=count(2), help="candidates per generation (default: the optimiser's)")
    tu.add_argument("--restart", action="store_true", help="discard the checkpoint of an earlier --out and start anew")
    tu.add_argument("--json", action="store_true")
    _add_engine_flags(tu)
    tu.set_defaults(func="sim.commands:tune")

    pw = sub.add_parser("power", help="probability of detecting each effect per cohort size, from virtual studies")
    pw.add_argument("--protocol", required=True, help="study protocol YAML")
    pw.add_argument("--participants", default="12,18,24,30", metavar="N1,N2", help="cohort sizes (default 12,18,24,30)")
    pw.add_argument("--runs", type=count(1), default=100, help="virtual studies per cohort size (default 100)")
    pw.add_argument("--seed", type=count(0), help="first virtual study's seed (default: the protocol's)")
    pw.add_argument("--json", action="store_true")
    _add_engine_flags(pw)
    pw.set_defaults(func="sim.commands:power")

    a = sub.add_parser("analyze", help="statistics of the paper (SPEC §11): from the store, or from a CSV")
    asub = a.add_subparsers(dest="analysis", required=True)
    ad = asub.add_parser(
        "store",
        help="the paper's tables, tests and plots from a participant data directory "
        "(also: experiment analyze DATA_DIR --out DIR)",
    )
    ad.add_argument("data_dir", help="participant data directory (e.g. participants/)")
    ad.add_argument("--out", required=True, help="directory for tables, plots, summary.json and report.html")
    ad.set_defaults(func="analysis.commands:analyze_store")
    ar = asub.add_parser("ratings", help="ratings per algorithm: CSV with participant, algorithm, score")
    ar.add_argument("file")
    ar.add_argument("--scale", default="0:15", metavar="LO:HI", help="the rating scale; scores outside it are errors")
    ar.add_argument("--json", action="store_true")
    ar.set_defaults(func="analysis.commands:analyze_ratings")
    at = asub.add_parser(
        "trials", help="objective metrics: CSV with participant, scenario, algorithm, T_end, TTC_avg, DST_avg"
    )
    at.add_argument("file")
    at.add_argument("--per-participant", action="store_true", help="analyse participant means, not trials")
    at.add_argument("--json", action="store_true")
    at.set_defaults(func="analysis.commands:analyze_trials")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) >= 2 and argv[0] == "analyze" and argv[1] not in ("ratings", "trials", "store", "-h", "--help"):
        argv.insert(1, "store")  # `experiment analyze DATA_DIR --out DIR`
    args = parser().parse_args(argv)
    install_signal_handlers()
    module, _, name = args.func.partition(":")  # the command's module is imported only when it runs
    try:
        return getattr(importlib.import_module(f"experiment.{module}"), name)(args)
    except (OSError, sqlite3.Error) as e:  # missing or existing files, a damaged store, no hub, a full disk
        full = getattr(e, "errno", None) in (errno.ENOSPC, errno.EDQUOT, errno.EIO) or "full" in str(e)
        safe = "; everything committed before is safe — free space or check the disk, and run it again"
        print(f"experiment: error: {e}{safe if full and 'committed' not in str(e) else ''}", file=sys.stderr)
        return 2
    except (ConfigError, ValueError, RuntimeError) as e:
        print(f"experiment: error: {e}", file=sys.stderr)
        return 2
    except Terminated:  # SIGTERM: what was committed stays
        print("\nexperiment: terminated; run the same command again to resume", file=sys.stderr)
        return 143
    except (KeyboardInterrupt, EOFError):  # Ctrl-C or a closed terminal: what was committed stays
        print("\nexperiment: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except Exception as e:  # a bug: said in one line; EXPERIMENT_TRACEBACK=1 shows where
        if os.environ.get("EXPERIMENT_TRACEBACK"):
            raise
        print(
            f"experiment: internal error ({type(e).__name__}: {e}); what was committed is safe. Please report it "
            "with the command; EXPERIMENT_TRACEBACK=1 shows where it happened",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":
    sys.exit(main())
