"""Commands of simulated studies: the headless demo table (and the live demo), virtual studies,
the paper's tuning loop and power by simulation."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..analysis.commands import print_json
from ..core.metrics import METRICS
from ..core.params import ConfigError
from ..wire.flags import count, data_dir, page_host, port


def add_demo(sub) -> None:
    from ..core.algorithms import NAMES
    from ..core.script import PAPER_SCENARIOS as SCENARIOS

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
    d.add_argument("--data", type=data_dir, help="data directory (default: a fresh temporary one)")
    d.add_argument("--headless", action="store_true", help="no session: every algorithm in every scenario, a table")
    d.add_argument("--runs", type=count(1), help="--headless: pedestrians per algorithm × scenario (30)")
    d.add_argument("--algorithm", action="append", choices=NAMES, help="--headless: only this algorithm (repeatable)")
    d.add_argument(
        "--scenario",
        action="append",
        help=f"--headless: only this scenario (repeatable; {', '.join(SCENARIOS)} or the protocol's)",
    )
    d.add_argument("--seed", type=count(0), help="--headless: first simulated person's seed (0)")
    d.add_argument("--params", help="parameter file of the algorithms (e.g. from experiment tune)")
    d.add_argument("--cohort", metavar="FILE", help="--headless: who the people are, a cohort file (the uniform one)")
    d.add_argument(
        "--defaults-only",
        action="store_true",
        help="--headless: leave out the rows of the paper's own forms (iampdm safety_cost: paper, rbdm rules: paper)",
    )
    d.add_argument("--json", action="store_true", help="print the result as one JSON object")
    d.set_defaults(func=demo)


def demo(args) -> int:
    if not args.headless:
        for flag, value in (
            ("--runs", args.runs),
            ("--algorithm", args.algorithm),
            ("--scenario", args.scenario),
            ("--seed", args.seed),
            ("--defaults-only", args.defaults_only or None),
            ("--cohort", args.cohort),
        ):
            if value is not None:
                raise ConfigError(
                    f"{flag} is an option of --headless (the closed-loop table); the live demo runs "
                    "the protocol's session"
                )
        return _live_demo(args)
    from ..core.script import PAPER_SCENARIOS as SCENARIOS
    from .cohort import load_cohort
    from .demo import demo_table, format_table, run_demo

    args.runs = 30 if args.runs is None else args.runs
    args.seed = 0 if args.seed is None else args.seed
    params = {}
    if args.params:
        import dataclasses

        from ..core.algorithms import NAMES
        from ..study.protocol import load_parameter_file

        params = {a: dataclasses.asdict(load_parameter_file(Path(args.params), a, required=False)) for a in NAMES}
    situations = _situations(Path(args.protocol)) if args.protocol else {}
    known = list(situations) or list(SCENARIOS)
    for s in args.scenario or ():
        if s not in known:
            raise ConfigError(f"--scenario {s}: allowed: {', '.join(known)}")
    rows = run_demo(
        runs=args.runs,
        algorithms=args.algorithm,
        scenarios=args.scenario,
        seed=args.seed,
        progress=None if args.json else sys.stderr,
        params=params,
        paper_forms=not args.defaults_only,
        situations=situations,
        cohort=load_cohort(args.cohort),
    )
    table = demo_table(rows)
    if args.json:
        print_json(table)
    else:
        print(format_table(table, args.runs))
    return 0


def _situations(path: Path) -> dict:
    """A protocol's scenarios the headless demo runs (its conditions, with factors): street, script, cruise."""
    from ..core.script import CompanionScript
    from ..study.protocol import load_protocol

    p = load_protocol(path)
    conditions = [n for n, sc in p.scenarios.items() if sc.levels] or list(p.scenarios)
    missing = [n for n in conditions if p.scenarios[n].person is None]
    if missing:
        raise ConfigError(f"{path}: scenarios.{missing[0]}: no person script: the headless demo simulates one")

    def companions(name: str) -> tuple:
        return tuple(CompanionScript(c.person, c.kerb, c.offset) for c in p.scenarios[name].companions)

    return {n: (*p.street(n)[:1], p.scenarios[n].person, p.street(n)[2], companions(n)) for n in conditions}


def _live_demo(args) -> int:
    from ..study.demo import run_demo
    from ..study.protocol import PROTOCOLS

    page_host(args.host, args.insecure, "demo's pages")
    say = (lambda m: print(m, file=sys.stderr, flush=True)) if args.json else (lambda m: print(m, flush=True))
    out = run_demo(
        Path(args.protocol) if args.protocol else PROTOCOLS / "pilot.yaml",
        Path(args.data) if args.data else None,
        args.participant_port,
        args.monitor_port,
        host=args.host,
        screen=args.screen,
        params=Path(args.params) if args.params else None,
        say=say,
        out=sys.stderr if args.json else sys.stdout,
    )
    if args.json:
        print(
            json.dumps(
                {
                    k: out[k]
                    for k in (
                        "trials",
                        "deadline_misses",
                        "miss_windows",
                        "slowest_ticks",
                        "participant_url",
                        "monitor_url",
                        "data",
                    )
                }
            )
        )
    return 0 if out["result"] in ("done", "quit") else 1


def _add_engine_flags(p) -> None:
    p.add_argument("--workers", type=count(1), default=2, help="worker processes (default 2)")
    p.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="local process pool (default), or Dask: a local cluster, or --scheduler's",
    )
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler to use, e.g. tcp://10.0.0.5:8786")


def _engine(args) -> dict:
    if args.workers < 1:
        raise ValueError(f"--workers {args.workers}: expected at least 1")
    if args.scheduler and args.engine != "dask":
        raise ValueError("--scheduler needs --engine dask")
    return {"workers": args.workers, "engine": args.engine, "scheduler": args.scheduler}


def add_simulate_study(sub) -> None:
    vs = sub.add_parser(
        "simulate-study", help="a virtual study: N simulated participants through the session, into normal stores"
    )
    vs.add_argument("--protocol", required=True, help="study protocol YAML")
    vs.add_argument("--participants", type=count(1), required=True, metavar="N", help="how many simulated participants")
    vs.add_argument(
        "--data", type=data_dir, required=True, help="data directory for their stores (empty, or this study's)"
    )
    vs.add_argument("--seed", type=count(0), help="the participants' seed: plans and traits (default: the protocol's)")
    vs.add_argument(
        "--cohort", metavar="FILE", help="who the participants are: a cohort file (default: the uniform cohort)"
    )
    _add_engine_flags(vs)
    vs.set_defaults(func=simulate_study)


def simulate_study(args) -> int:
    from .cohort import load_cohort
    from .virtual import simulate_study

    cohort = load_cohort(args.cohort)
    r = simulate_study(
        Path(args.protocol),
        args.participants,
        Path(args.data),
        seed=args.seed,
        progress=sys.stderr,
        cohort=cohort,
        **_engine(args),
    )
    rate = 60.0 * r["trials_run"] / r["seconds"] if r["seconds"] > 0 else float("nan")
    print(
        f"{r['participants']} participants in {r['data']}: {r['run_now']} run now, {r['skipped']} already done; "
        f"{r['trials_run']} trials in {r['seconds']:.1f} s ({rate:.0f} trials/min, {args.workers} "
        f"worker{'s' if args.workers > 1 else ''}, "
        f"engine {args.engine})"
    )
    print(f"next: experiment analyze {r['data']} --out {Path(r['data']) / 'report'}")
    return 0


def add_tune(sub) -> None:
    from ..core.algorithms import NAMES
    from ..core.script import PAPER_SCENARIOS as SCENARIOS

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
    tu.set_defaults(func=tune)


def tune(args) -> int:
    from ..core.params import ConfigError, key_values
    from ..core.script import PAPER_SCENARIOS as SCENARIOS
    from .tuning import Tuning, tune

    try:
        k = tuple(float(v) for v in args.k.split(","))
    except ValueError:
        k = ()
    if len(k) != 4 or not all(math.isfinite(v) for v in k):
        raise ConfigError(f"--k {args.k!r}: expected four numbers K1,K2,K3,K4, e.g. --k 1,1,1,10")
    scenarios = tuple(args.scenarios.split(",")) if args.scenarios else SCENARIOS
    settings = Tuning(
        args.algorithm,
        k,
        Path(args.out),
        scenarios=scenarios,
        budget=args.budget,
        seed=args.seed,
        method=args.optimizer,
        people=args.people,
        held_out=args.held_out,
        base_file=Path(args.params) if args.params else None,
        ranges={k: str(v) for k, v in key_values(args.range, "--range", parse=False).items()},
        popsize=args.population,
        restart=args.restart,
        **_engine(args),
    )
    r = tune(settings, progress=None if args.json else sys.stderr)
    if args.json:
        print_json(r)
    else:
        print(format_tuning(r))
    return 0


def format_tuning(r: dict) -> str:
    """The tuning's report: θ before and after, and the held-out comparison."""
    name = {"cmaes": "CMA-ES", "pso": "particle swarm"}[r["optimizer"]]
    sel = ", ".join(f"{n} {v:.4g}" for n, v in r["selection"].items())
    lines = [
        f"tune {r['algorithm']}: {name}, {r['evaluations']} evaluations ({r['generations']} generations of "
        f"{r['population']}), {r['seconds']:.0f} s; k = {', '.join(f'{v:g}' for v in r['k'])}",
        f"result: {r['chosen']} (mean J_glob on the selection pedestrians: {sel})",
        "",
        f"{'θ':14s} {'start':>10s} {'tuned':>10s}",
    ]
    lines += [f"{n:14s} {r['start'][n]:>10.4g} {r['theta'][n]:>10.4g}" for n in r["theta"]]
    b, a = r["before"], r["after"]
    lines += ["", f"held-out: {r['held_out']} simulated pedestrians no decision was taken on", ""]
    lines.append(f"{'':26s} {'start':>10s} {'tuned':>10s}")
    rows = [
        ("J_glob", "J"),
        ("  ∫ t dt [s²]", "time"),
        ("  ∫ a_veh² dt [m²/s³]", "accel"),
        ("  d_min·T_end [m·s]", "distance"),
        ("  ∫ 1/|TTC_MPC| dt", "ttc"),
        ("T_end [s]", "T_end"),
        ("TTC_avg [s]", "TTC_avg"),
        ("DST_avg [m/s²]", "DST_avg"),
    ]
    lines += [f"{label:26s} {b['all'][key]:>10.4g} {a['all'][key]:>10.4g}" for label, key in rows]
    for label, key in (("collision-zone conflicts", "conflicts"), ("unresolved (no T_end)", "unresolved")):
        lines.append(f"{label:26s} {b['all'][key]:>10d} {a['all'][key]:>10d}")
    lines.append(f"{'solver fallbacks':26s} {b['all']['fallbacks']:>10d} {a['all']['fallbacks']:>10d}")
    lines += ["", "J_glob per scenario (start → tuned):"]
    lines += [f"  {s:18s} {b[s]['J']:10.4g} → {a[s]['J']:.4g}" for s in b if s != "all"]
    lines += ["", f"wrote {r['out']} (journal {r['journal']}); use it with --params or parameter_file: in a protocol"]
    return "\n".join(lines)


def add_power(sub) -> None:
    pw = sub.add_parser("power", help="probability of detecting each effect per cohort size, from virtual studies")
    pw.add_argument("--protocol", required=True, help="study protocol YAML")
    pw.add_argument("--participants", default="12,18,24,30", metavar="N1,N2", help="cohort sizes (default 12,18,24,30)")
    pw.add_argument("--runs", type=count(1), default=100, help="virtual studies per cohort size (default 100)")
    pw.add_argument("--seed", type=count(0), help="first virtual study's seed (default: the protocol's)")
    pw.add_argument(
        "--cohort", metavar="FILE", help="who the participants are: a cohort file (default: the uniform cohort)"
    )
    pw.add_argument("--json", action="store_true")
    _add_engine_flags(pw)
    pw.set_defaults(func=power)


def power(args) -> int:
    from ..core.params import ConfigError
    from .cohort import load_cohort
    from .power import format_power, power

    try:
        cohorts = [int(n) for n in args.participants.split(",")]
    except ValueError:
        raise ConfigError(f"--participants {args.participants!r}: expected cohort sizes like 12,18,24,30") from None
    r = power(
        Path(args.protocol),
        cohorts,
        runs=args.runs,
        seed=args.seed,
        progress=None if args.json else sys.stderr,
        cohort=load_cohort(args.cohort),
        **_engine(args),
    )
    if args.json:
        print_json(
            {
                **r,
                "power": [
                    {"scenario": k[0], "metric": k[1], "test": k[2], "participants": k[3], "probability": v}
                    for k, v in r["power"].items()
                ],
                "effects": [{"scenario": k[0], "metric": k[1], **v} for k, v in r["effects"].items()],
            }
        )
    else:
        print(format_power(r))
    return 0


def add_calibrate_cohort(sub) -> None:
    cc = sub.add_parser("calibrate-cohort", help="a cohort of simulated participants fitted to published results")
    cc.add_argument("--protocol", required=True, help="study protocol YAML (the target's scenarios)")
    cc.add_argument("--target", required=True, help="target YAML (protocols/targets/varga2026.yaml: the paper's)")
    cc.add_argument("--out", required=True, help="the cohort file to write (its journal beside it)")
    cc.add_argument("--participants", type=count(2), default=12, help="training participants per candidate (12)")
    cc.add_argument("--held-out", type=count(2), default=24, help="held-out participants of the report (24)")
    cc.add_argument("--budget", type=count(1), default=40, help="candidates evaluated, whole generations (40)")
    cc.add_argument("--population", type=count(4), help="CMA-ES population, at least 4 (default: its own)")
    cc.add_argument("--seed", type=count(0), default=0)
    cc.add_argument("--workers", type=count(1), default=2)
    cc.add_argument("--restart", action="store_true", help="forget the journal of an earlier run")
    cc.add_argument(
        "--metrics", metavar="M1,M2", help=f"the metrics fitted (default: all the target's, of {','.join(METRICS)})"
    )
    cc.add_argument("--json", action="store_true")
    cc.set_defaults(func=calibrate_cohort)


def calibrate_cohort(args) -> int:
    from .calibration import Calibration, calibrate, format_calibration

    settings = Calibration(
        Path(args.protocol), Path(args.target), Path(args.out), args.participants, args.held_out, args.budget,
        args.seed, args.workers, args.population, args.restart,
        tuple(args.metrics.split(",")) if args.metrics else None,
    )  # fmt: skip
    r = calibrate(settings, progress=None if args.json else sys.stderr)
    print_json(r) if args.json else print(format_calibration(r))
    return 0
