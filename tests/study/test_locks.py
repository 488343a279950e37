"""One session per participant, and participants created one at a time, across processes."""

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from experiment.study.locks import Busy, session_lock
from experiment.study.protocol import load_protocol
from experiment.study.registry import create_participant, given
from experiment.study.store import open_participant, participants

ROOT = Path(__file__).resolve().parents[2]
PILOT = ROOT / "protocols" / "pilot.yaml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _cli(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "experiment", *args],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_twenty_concurrent_participant_new_get_twenty_distinct_indices(tmp_path):
    with ThreadPoolExecutor(20) as pool:  # 20 processes at once, as 20 terminals would
        procs = list(
            pool.map(lambda _: _cli("participant", "new", "--protocol", str(PILOT), "--data", str(tmp_path)), range(20))
        )
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e for _, e in outs]
    ids = participants(tmp_path)
    assert len(ids) == 20
    keys, indices = set(), []
    for pid in ids:
        with open_participant(tmp_path, pid, readonly=True) as st:
            indices.append(st.meta("participant")["index"])
            keys.add(tuple(sorted(st.color_key().items())))
    assert sorted(indices) == list(range(20))
    assert len(keys) == 6  # every color-key permutation is used: counterbalancing holds
    # no lock file left in the data directory: the participants, the study's secret and its registry
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*ids, "registry.jsonl", "study.secret"])
    assert [row["index"] for row in given(tmp_path)] == sorted(indices)  # each index remembered once


def test_a_second_run_of_the_same_participant_is_refused_and_a_crash_leaves_no_lock(tmp_path):
    create_participant(tmp_path, load_protocol(PILOT), "C01")
    first = _cli("run", "C01", "--inputs", "sim", "--clock", "sim", "--no-view", "--pace", "2", "--data", str(tmp_path))
    deadline = time.monotonic() + 60
    lock = tmp_path / "C01" / "session.lock"
    while not (lock.exists() and lock.read_text()) and time.monotonic() < deadline:
        time.sleep(0.05)
    second = _cli("run", "C01", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(tmp_path))
    out, err = second.communicate(timeout=60)
    assert second.returncode == 2, out + err
    assert "participant 'C01' is already in a session" in err and f"process {first.pid}" in err
    assert "Traceback" not in err
    first.send_signal(signal.SIGKILL)  # a crash: the operating system drops the lock
    first.wait(10)
    with (
        session_lock(tmp_path, "C01"),
        pytest.raises(Busy, match="already in a session"),
        session_lock(tmp_path, "C01"),
    ):
        pass  # free again after the crash, and held against a second taker
