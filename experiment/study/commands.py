"""Commands of the session manager: participants, plans, sessions, exports, exclusions, recording."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..core.params import ConfigError, key_values
from ..wire.flags import add_bus_flags, answer_delay, count, data_dir, port, seconds


def add_participant(sub) -> None:
    pa = sub.add_parser("participant", help="create or list participants")
    pa.add_argument("action", choices=("new", "list"))
    pa.add_argument("--protocol", help="study protocol YAML (new)")
    pa.add_argument("--id", help="participant id (default: the next free P01, P02, ...)")
    pa.add_argument("--seed", type=count(0), help="plan seed (default: the protocol's)")
    pa.add_argument("--index", type=count(0), help="counterbalancing index (default: participants so far)")
    pa.add_argument("--demographic", action="append", metavar="KEY=VALUE", help="kept apart from the data")
    pa.add_argument("--data", type=data_dir, default="participants", help="data directory (default participants/)")
    pa.set_defaults(func=participant)


def participant(args) -> int:
    from .protocol import load_protocol
    from .registry import create_participant
    from .session import standing
    from .store import StoreError, open_participant, participants

    data = Path(args.data)
    if args.action == "new":
        if not args.protocol:
            raise ConfigError("participant new: --protocol FILE is required")
        demographics = {k: str(v) for k, v in key_values(args.demographic, "--demographic", parse=False).items()}
        protocol = load_protocol(Path(args.protocol))
        pid = create_participant(data, protocol, args.id, args.seed, args.index, demographics or None)
        with open_participant(data, pid) as st:
            p = st.meta("participant")
        print(
            f"created participant {pid} (index {p['index']}, seed {p['seed']}) for study {protocol.study}: "
            f"{protocol.n_trials} trials; data in {data / pid}"
        )
        return 0
    if data.exists() and not data.is_dir():
        raise ConfigError(f"--data {data}: not a directory")
    ids = participants(data)
    if not ids:
        print(f"no participants in {data}")
        return 0
    print(f"{'id':10s} {'index':>5s} {'study':12s} {'trials':>9s} {'answers':>7s}  next")
    damaged = []
    for pid in ids:
        try:
            with open_participant(data, pid, readonly=True) as st:
                r = standing(st)
        except StoreError as e:  # one damaged store never hides the others
            damaged.append(f"skipped {pid}: {e}")
            print(f"{pid:10s} {'?':>5s} {'?':12s} {'?':>9s} {'?':>7s}  DAMAGED (below)")
            continue
        print(
            f"{pid:10s} {r['index']:>5d} {r['study']:12s} {r['complete']:>4d}/{r['trials']:<4d} "
            f"{r['answers']:>7d}  {r['next']}"
        )
    for d in damaged:
        print(f"experiment: error: {d}", file=sys.stderr)
    return 1 if damaged else 0


def add_plan(sub) -> None:
    pl = sub.add_parser("plan", help="show a participant's plan (colors only unless --unblind)")
    pl.add_argument("id")
    pl.add_argument("--json", action="store_true")
    pl.add_argument("--unblind", action="store_true", help="also show which algorithm each color hides")
    pl.add_argument("--data", type=data_dir, default="participants")
    pl.set_defaults(func=plan)


def plan(args) -> int:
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
    print(f"  {'trial':>5s}  {'block':>5s}  {'scenario':18s} {'color':6s}{'algorithm' if key else ''}")
    for t in obj["trials"]:
        print(f"  {t['trial']:5d}  {t['block']:5d}  {t['scenario']:18s} {t['color']:6s}{t.get('algorithm', '')}")
    return 0


def add_export(sub) -> None:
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
    ex.add_argument("--data", type=data_dir, default="participants")
    ex.set_defaults(func=export)


def export(args) -> int:
    from .export import export
    from .export_mcap import write_mcap
    from .store import open_participant

    with open_participant(Path(args.data), args.id, readonly=True) as st:
        if args.format == "mcap":
            written = write_mcap(st, Path(args.out), unblind=args.unblind)
        else:
            written = export(st, args.format, Path(args.out), unblind=args.unblind)
        for path in written:
            print(path)
    return 0


def add_run(sub) -> None:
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
    ru.add_argument("--data", type=data_dir, default="participants")
    add_bus_flags(ru, hub=False)
    ru.set_defaults(func=run)


def run(args) -> int:
    from .console import AutoUI
    from .locks import session_lock
    from .session import SimExecutor, free_disk_ok, participant_protocol, run_session
    from .store import open_participant

    data = Path(args.data)
    with open_participant(data, args.id) as store, session_lock(data, args.id):
        protocol = participant_protocol(store)
        ok, msg = free_disk_ok(data)
        print(("✓ " if ok else "✗ ") + msg)
        if not ok:
            return 1
        sim = args.inputs == "sim"
        if args.clock == "sim":
            if not sim:
                raise ConfigError("--clock sim needs --inputs sim: real devices run in real time")
            ui = AutoUI(protocol, store, pace=args.pace)
            return 0 if run_session(store, protocol, SimExecutor(protocol), ui, say=ui.say) in ("done", "quit") else 1
        if args.rehearse and not sim:
            raise ConfigError("--rehearse needs --inputs sim: a rehearsal has a simulated participant")
        from ..wire.bus import Endpoints
        from .demo import browser_views
        from .live import Live, live_session

        views = []
        if args.rehearse and not args.no_views:
            views = browser_views(args.participant_port, args.monitor_port, "127.0.0.1", args.screen)
        live = Live(
            rig=args.rig,
            endpoints=Endpoints.from_flags(args, hub=False),
            connect=bool(args.connect),
            sim=sim,
            rehearse=args.rehearse,
            answers=args.answers,
            auto_start=args.yes or (sim and not args.rehearse),
            unblind_monitor=args.unblind_monitor,
            views=views,
            view_commands=args.rehearse and args.no_views,
            answer_delay=args.answer_delay,
        )
        return 0 if live_session(store, protocol, live)["result"] in ("done", "quit") else 1


def add_exclude(sub) -> None:
    xc = sub.add_parser("exclude", help="exclude a participant from the subjective analysis, with a reason")
    xc.add_argument("id")
    xc.add_argument("--reason", help="why (recorded), e.g. 'could not recall which color was which'")
    xc.add_argument("--undo", action="store_true", help="remove the exclusion")
    xc.add_argument("--data", type=data_dir, default="participants")
    xc.set_defaults(func=exclude)


def exclude(args) -> int:
    from .store import open_participant

    if not args.undo and not (args.reason or "").strip():  # checked before the store is touched
        raise ConfigError(
            f"exclude {args.id}: --reason TEXT is required (it is recorded with the data); --undo removes an exclusion"
        )
    with open_participant(Path(args.data), args.id) as st:
        if args.undo:
            st.set_exclusion(None)
            print(f"{args.id}: exclusion removed")
        else:
            st.set_exclusion(args.reason)
            print(f"{args.id}: excluded from the subjective analysis ({args.reason.strip()})")
    return 0


def add_record(sub) -> None:
    rc = sub.add_parser("record", help="store every tick and event of a rig's trials in a store file")
    rc.add_argument("--out", required=True, help="SQLite store file (created if missing)")
    rc.add_argument("--duration", type=seconds, help="stop after this many seconds")
    add_bus_flags(rc, hub=False)
    rc.set_defaults(func=record)


def record(args) -> int:
    from ..wire.bus import Endpoints
    from .recorder import run_recorder

    run_recorder(args.rig, Endpoints.from_flags(args, hub=False), args.out, duration=args.duration)
    return 0


def add_import_xdf(sub) -> None:
    p = sub.add_parser(
        "import-xdf", help="line an XDF recording (LabRecorder) up with a participant's trials, as extra tables"
    )
    p.add_argument("file", help="the XDF file")
    p.add_argument("--participant", required=True, help="the participant whose trials the recording holds")
    p.add_argument("--rig", help="the rig whose markers to use (default: the one marker stream hil-<rig>-markers)")
    p.add_argument("--format", choices=("csv", "parquet"), default="csv", help="csv (default) or parquet")
    p.add_argument("--data", type=data_dir, default="participants", help="data directory (default participants/)")
    p.set_defaults(func=import_xdf)


def import_xdf(args) -> int:
    """``experiment import-xdf``: other devices' streams lined up with the trials (study/xdf.py)."""
    from .xdf import run_import

    return run_import(Path(args.file), args.participant, Path(args.data), args.format, args.rig)
