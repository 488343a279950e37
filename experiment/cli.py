"""The ``experiment`` command: the parts' commands assembled into one parser, and how a failed one is reported."""

from __future__ import annotations

import argparse
import errno
import os
import sqlite3
import sys

from .analysis import commands as analysis
from .bench import commands as bench
from .core.params import ConfigError
from .lab import commands as lab
from .lab.children import Terminated, install_signal_handlers
from .replay import commands as replay
from .sim import commands as sim
from .study import commands as study
from .view import commands as view

# Each part declares its commands beside their handlers; here they are listed in the order `--help` shows them.
COMMANDS = (
    sim.add_demo,
    analysis.add_metrics,
    replay.add_replay,
    replay.add_show,
    bench.add_bench,
    lab.add_loop,
    lab.add_sim_participant,
    lab.add_bridge,
    lab.add_lsl_out,
    lab.add_calibrate,
    lab.add_trial,
    lab.add_lab_certs,
    study.add_record,
    view.add_view,
    study.add_participant,
    study.add_plan,
    study.add_run,
    study.add_export,
    study.add_import_xdf,
    study.add_exclude,
    sim.add_simulate_study,
    sim.add_tune,
    sim.add_power,
    sim.add_calibrate_cohort,
    analysis.add_analyze,
)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="experiment",
        description=("Runtime for human-in-the-loop pedestrian–automated-vehicle crossing experiments."),
    )
    sub = p.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) >= 2 and argv[0] == "analyze" and argv[1] not in ("ratings", "trials", "store", "-h", "--help"):
        argv.insert(1, "store")  # `experiment analyze DATA_DIR --out DIR`
    args = parser().parse_args(argv)
    install_signal_handlers()
    try:
        return args.func(args)  # a handler imports what its work needs only when it runs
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
