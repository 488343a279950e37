"""Commands of replay and inspection: regression and counterfactual replay, a trial's timeline."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..wire.flags import data_dir, page_host, playback_speed, port, trial_time
from ..wire.messages import json_safe


def add_replay(sub) -> None:
    from ..core.algorithms import NAMES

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
    rp.add_argument("--data", type=data_dir, default="participants", help="data directory (default participants/)")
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
    rp.set_defaults(func=replay)


def replay(args) -> int:
    from ..study.store import open_participant, participants
    from .recordings import from_store

    if args.view:
        _check_view(args)
    _needs_unblind(args, "replay")
    data = Path(args.data)
    if args.all:
        ids = [args.id] if args.id else participants(data)
        if not ids:
            raise ValueError(f"no participants in {data}; choose another --data")
        return _replay_all(data, ids, args)
    if not args.id or args.trial is None:
        raise ValueError("replay: name a participant and a trial (ID --trial N), or replay everything with --all")
    with open_participant(data, args.id, readonly=True) as st:
        rec = from_store(st, args.trial)
        if args.view:  # what the views show of the session; the store is closed before playing
            rec = rec._replace(info={**(rec.info or {}), "total": len(st.meta("plan") or [])})
            study = (st.meta("protocol") or {}).get("study", "")
        elif args.algorithm or args.params or args.param:
            return _counterfactual(st, rec, args)
    if args.view:
        from ..view.replay_view import play

        play(rec, args.participant_port, args.monitor_port, args.host, args.screen, args.speed, args.start, study)
        return 0
    return _replay_one(rec, args)


def _needs_unblind(args, command: str) -> None:
    """A counterfactual names the recorded algorithm (its parameters, the trial it takes them
    from): only unblinded."""
    if (args.algorithm or args.params or args.param) and not args.unblind:
        raise ValueError(
            f"{command} --algorithm/--params/--param compares algorithms and names the one behind the recorded "
            "color: add --unblind (after the study is unblinded)"
        )


def _check_view(args) -> None:
    if args.all or args.algorithm or args.params or args.param or args.json:
        raise ValueError(
            "replay --view plays one recorded trial as it was: not with --all, --algorithm, --params, --json"
        )
    page_host(args.host, args.insecure, "replay's pages")


def _replay_one(rec, args) -> int:
    from .replay import describe
    from .replay import replay as run

    result = run(rec)
    if args.json:
        print(json.dumps(json_safe(result.summary(args.unblind))))
    else:
        print(describe(result, args.unblind))
    return 0 if result.identical else 1


def _replay_all(data: Path, ids: list[str], args) -> int:
    import numpy as np

    from ..study.store import StoreError, open_participant
    from .recordings import from_store, recorded_trials
    from .replay import describe
    from .replay import replay as run

    todo, skipped = [], []
    for pid in ids:
        try:
            with open_participant(data, pid, readonly=True) as st:
                todo += [(pid, t) for t in recorded_trials(st)]
        except StoreError as e:  # one damaged store never hides the others
            skipped.append(pid)
            print(f"experiment: error: skipped {pid}: {e}", file=sys.stderr)
    results = []
    for i, (pid, t) in enumerate(todo, 1):
        with open_participant(data, pid, readonly=True) as st:
            rec = from_store(st, t)
        r = run(rec)
        results.append(r)
        if not r.identical:
            print(("\n" if sys.stderr.isatty() else "") + describe(r, args.unblind), file=sys.stderr)
        bar = "#" * round(30 * i / len(todo))
        print(f"\rreplay [{bar:30s}] {i}/{len(todo)} {t['trial_id']:16s}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    by = (lambda r: r.algorithm) if args.unblind else (lambda r: r.color)
    groups = {}
    for name in sorted({by(r) for r in results}):
        mine = [r for r in results if by(r) == name]
        speed = [r.speedup for r in mine]
        groups[name] = {
            "trials": len(mine),
            "identical": sum(r.identical for r in mine),
            "speedup_median": float(np.median(speed)),
            "speedup_min": float(np.min(speed)),
        }
    summary = {
        "trials": len(results),
        "identical": sum(r.identical for r in results),
        "ticks": sum(r.ticks for r in results),
        "recorded_s": sum(r.recorded_s for r in results),
        "wall_s": sum(r.wall_s for r in results),
        "by_algorithm" if args.unblind else "by_color": groups,
    }
    if args.json:
        print(json.dumps(json_safe({"trials": [r.summary(args.unblind) for r in results], "summary": summary})))
    else:
        print(
            f"{summary['identical']} of {summary['trials']} trials identical ({summary['ticks']} ticks, "
            f"{summary['recorded_s']:.0f} s recorded, replayed in {summary['wall_s']:.2f} s)"
        )
        for name, a in groups.items():
            print(
                f"  {name:7s} {a['identical']:>3d}/{a['trials']:<3d} identical   speedup median "
                f"{a['speedup_median']:.0f}×, slowest {a['speedup_min']:.0f}×"
            )
    return 0 if summary["identical"] == summary["trials"] and not skipped else 1


def _counterfactual(store, rec, args) -> int:
    from .replay import counterfactual, metrics_of

    algorithm = args.algorithm or rec.algorithm
    params, source = _counterfactual_parameters(store, rec, algorithm, args)
    ticks, end = counterfactual(rec, algorithm, params)
    recorded = {"algorithm": rec.algorithm, "end": rec.end, **metrics_of(rec.ticks, rec.request)}
    alt = {"algorithm": algorithm, "parameters": source, "end": end, **metrics_of(ticks, rec.request)}
    info = rec.info or {}
    if args.json:
        print(
            json.dumps(
                json_safe(
                    {
                        "participant": rec.participant,
                        "trial": rec.trial_id,
                        "scenario": info.get("scenario"),
                        "open_loop": True,
                        "recorded": recorded,
                        "counterfactual": alt,
                    }
                )
            )
        )
        return 0
    print(
        f"{rec.trial_id} · {info.get('scenario', '')} · recorded with {rec.algorithm} (color {info.get('color', '?')})"
        f" · counterfactual: {algorithm} ({source})"
    )
    print("  OPEN LOOP: the recorded pedestrian's inputs are replayed as they were; they cannot react to this vehicle")
    rows = [
        ("T_end [s]", "T_end"),
        ("TTC_avg [s]", "TTC_avg"),
        ("DST_avg [m/s²]", "DST_avg"),
        ("min distance [m]", "min_distance"),
        ("min v_veh [m/s]", "min_v_veh"),
        ("fallbacks", "fallbacks"),
    ]
    print(f"  {'':18s} {'recorded':>14s} {algorithm:>14s}")
    for label, k in rows:
        print(f"  {label:18s} {_num(recorded[k]):>14s} {_num(alt[k]):>14s}")
    print(f"  {'ended':18s} {recorded['end'] or '?':>14s} {end:>14s}")
    if end == "recording_end":
        print("  (the counterfactual vehicle had not finished when the recorded inputs ran out)")
    return 0


def _counterfactual_parameters(store, rec, algorithm: str, args) -> tuple[dict, str]:
    """The counterfactual's parameter set and where it came from: --params, else what this
    participant's trials ran the algorithm with, else the defaults; --param on top."""
    import dataclasses

    from ..core.params import key_values
    from .recordings import recorded_trials, request_of

    if args.params:
        from ..study.protocol import load_parameter_file

        params, source = dataclasses.asdict(load_parameter_file(Path(args.params), algorithm)), args.params
    elif algorithm == rec.algorithm:
        params, source = dict(rec.request.get("parameters") or {}), "as recorded"
    else:
        params, source = {}, "defaults"
        for t in recorded_trials(store):
            try:
                req = request_of(store, t)
            except ValueError:
                continue
            if req.get("algorithm") == algorithm:
                params, source = dict(req.get("parameters") or {}), f"as in {t['trial_id']}"
                break
    extra = key_values(args.param, "--param")
    if extra:
        params.update(extra)
        source += " with " + ", ".join(f"{k}={v}" for k, v in extra.items())
    return params, source


def _num(v) -> str:
    if isinstance(v, int):
        return str(v)
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}"


def add_show(sub) -> None:
    from ..core.algorithms import NAMES

    sh = sub.add_parser("show", help="a recorded trial's timeline: states, intention, zones, decisions, T_end")
    sh.add_argument("id", help="participant id")
    sh.add_argument(
        "--trial", required=True, help="trial number as `experiment plan` prints it (plan index + 1), or a trial id"
    )
    sh.add_argument("--out", help="FILE.png or FILE.html (default TRIAL_ID.png here)")
    sh.add_argument("--algorithm", choices=NAMES, help="also draw this algorithm's open-loop counterfactual")
    sh.add_argument("--params", help="... with this YAML parameter file")
    sh.add_argument("--param", action="append", metavar="KEY=VALUE", help="... with this parameter (repeatable)")
    sh.add_argument("--data", type=data_dir, default="participants", help="data directory (default participants/)")
    sh.add_argument(
        "--unblind", action="store_true", help="name the algorithm and draw its own decisions (I*, a_cmd, statuses)"
    )
    sh.set_defaults(func=show)


def show(args) -> int:
    from ..study.store import open_participant
    from .recordings import from_store
    from .timeline import write

    _needs_unblind(args, "show")
    with open_participant(Path(args.data), args.id, readonly=True) as st:
        rec = from_store(st, args.trial)
        other = None
        if args.algorithm:
            from .replay import counterfactual

            params, source = _counterfactual_parameters(st, rec, args.algorithm, args)
            other = (f"{args.algorithm} ({source}), open loop", counterfactual(rec, args.algorithm, params)[0])
    out = write(rec, Path(args.out or f"{rec.trial_id}.png"), other, args.unblind)
    print(out)
    return 0
