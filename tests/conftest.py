import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def run_cli(*args: str, check: bool = True, timeout: float = 600):
    """Run ``python -m experiment ARGS`` in a fresh interpreter, as a user would."""
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run(
        [sys.executable, "-m", "experiment", *args], capture_output=True, text=True, env=env, cwd=ROOT, timeout=timeout
    )
    if check and p.returncode != 0:
        raise AssertionError(f"exit {p.returncode}\nstdout:\n{p.stdout}\nstderr:\n{p.stderr}")
    return p


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def witness():
    """A witness of machine pauses for the test's length: real-time tests hold the loop to
    zero deadline misses of its own, and forgive only those inside a pause of the whole
    (virtual) machine (experiment/lab/witness.py)."""
    from experiment.lab.witness import Witness

    with Witness() as w:
        yield w


def own_misses(stats: dict, witness, rate: float = 90.0) -> list:
    """The loop's deadline misses (``stats`` of its control queryable) outside the machine's pauses."""
    from experiment.lab.witness import unexplained

    return unexplained([tuple(w) for w in stats["miss_windows"]], witness.pauses(), 1.0 / rate)


def own_flags(store, trial: dict, witness, rate: float = 90.0) -> list[str]:
    """A stored trial's flags, less a watchdog that fired only because the whole machine
    stopped: its silence, less the pauses, under two sample periods."""
    from experiment.lab.witness import unexplained

    watchdogs = [e for e in store.events(trial["trial_id"]) if e["event"] == "watchdog"]
    silences = [(e["monotonic"] - e["silent_s"], e["monotonic"]) for e in watchdogs if e["silent_s"] is not None]
    machine = len(silences) == len(watchdogs) and not unexplained(silences, witness.pauses(), 2.0 / rate)
    return [f for f in trial["flags"] if not (machine and f.startswith("watchdog:"))]
