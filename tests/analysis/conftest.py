"""One study of the paper's protocol for every analysis test: participants created and run
headless through the CLI, as an experimenter does, one excluded, and `experiment analyze` run
on it. Built once per test run, whichever worker asks first (the others wait for it): the
report's and the within-subject tests read the same data."""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_main

PROTOCOL = ROOT / "protocols" / "varga2026.yaml"
REASON = "could not recall the colors"
PARTICIPANTS = 6


def cli(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run(
        [sys.executable, "-m", "experiment", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=600,
    )
    if check and p.returncode != 0:
        raise AssertionError(f"experiment {' '.join(map(str, args))}: exit {p.returncode}\n{p.stdout}\n{p.stderr}")
    return p


def build(data: Path, n: int, parallel: int = 2, protocol: Path = PROTOCOL) -> list[str]:
    """n participants with complete headless sessions, each run by its own real process, two at
    a time; P03 excluded."""
    for _ in range(n):  # sequential: each one's counterbalancing index is the count so far
        run_main("participant", "new", "--protocol", protocol, "--data", data)
    ids = [f"P{k:02d}" for k in range(1, n + 1)]
    with ThreadPoolExecutor(parallel) as pool:  # each session is its own process
        list(
            pool.map(lambda pid: cli("run", pid, "--inputs", "sim", "--clock", "sim", "--no-view", "--data", data), ids)
        )
    run_main("exclude", "P03", "--reason", REASON, "--data", data)
    return ids


def _make(folder: Path) -> None:
    """Six participants of the paper's study with its first block (crossing, remaining: in no
    table) once per algorithm, not three times: every table and questionnaire in two thirds
    of the time; then `experiment analyze` into folder/out."""
    block = "  - scenarios: [crossing, remaining]\n    repetitions: 3"
    text = PROTOCOL.read_text().replace(
        "parameter_file: parameters.yaml", f"parameter_file: {ROOT}/protocols/parameters.yaml"
    )
    assert block in text
    (folder / "varga2026.yaml").write_text(
        text.replace(block, "  - scenarios: [crossing, remaining]\n    repetitions: 1")
    )
    build(folder / "participants", PARTICIPANTS, protocol=folder / "varga2026.yaml")
    t0 = time.perf_counter()
    p = cli("analyze", folder / "participants", "--out", folder / "out")  # out missing: analyze creates it
    print(f"\nexperiment analyze, {PARTICIPANTS} participants: {time.perf_counter() - t0:.2f} s (CLI, whole process)")
    assert f"{PARTICIPANTS} participants, 1 excluded" in p.stdout


@pytest.fixture(scope="session")
def paper_study(tmp_path_factory, worker_id) -> Path:
    """The study's folder: participants/ (the stores), out/ (what analyze wrote). Tests read it
    and never write into it."""
    base = tmp_path_factory.getbasetemp()
    shared = base if worker_id == "master" else base.parent  # one per test run, seen by every worker
    folder = shared / "paper-study"
    with open(shared / "paper-study.lock", "a+") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # the first builds it, the others wait and read
        if not (folder / "done").exists():
            shutil.rmtree(folder, ignore_errors=True)  # a build that failed half-way starts over
            folder.mkdir()
            _make(folder)
            (folder / "done").touch()
    return folder
