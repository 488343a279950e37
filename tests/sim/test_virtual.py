"""Virtual studies: simulated participants through the normal session code into normal stores."""

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from experiment.sim.virtual import simulate_study
from experiment.study.session import active_trials
from experiment.study.store import open_participant, participants
from tests.conftest import ROOT

PILOT = ROOT / "protocols" / "pilot.yaml"
VARGA = ROOT / "protocols" / "varga2026.yaml"


def _ended(data, pid):
    with open_participant(data, pid, readonly=True) as st:
        return {t["trial_id"]: (t["status"], t["ended_at"]) for t in st.trials()}


def test_a_virtual_study_is_normal_stores_the_analysis_reads(tmp_path, cli):
    data = tmp_path / "v"
    out = cli("simulate-study", "--protocol", str(PILOT), "--participants", "3", "--data", str(data)).stdout
    assert "3 participants" in out and "18 trials" in out
    assert participants(data) == ["P01", "P02", "P03"]
    for pid in participants(data):
        with open_participant(data, pid, readonly=True) as st:
            assert all(t["status"] == "complete" for t in active_trials(st))
            assert st.answers()  # the simulated participant answered the questionnaires
    before = {pid: _ended(data, pid) for pid in participants(data)}
    again = cli("simulate-study", "--protocol", str(PILOT), "--participants", "3", "--data", str(data)).stdout
    assert "0 run now, 3 already done" in again
    assert {pid: _ended(data, pid) for pid in participants(data)} == before
    rep = cli("analyze", str(data), "--out", str(tmp_path / "r")).stdout
    assert "3 participants" in rep


def test_participants_differ_and_keep_their_traits(tmp_path):
    simulate_study(PILOT, 2, tmp_path, workers=1)
    t_end = {}
    for pid in ("P01", "P02"):
        with open_participant(tmp_path, pid, readonly=True) as st:
            t_end[pid] = sorted((t["scenario"], st.color_key()[t["color"]], t["T_end"]) for t in active_trials(st))
    assert t_end["P01"] != t_end["P02"]


@pytest.mark.slow  # 20 s; a session's own crash safety stays in the default run (tests/study/test_session.py)
def test_a_rerun_after_kill_9_finishes_without_redoing_finished_participants(tmp_path):
    data = tmp_path / "v"
    cmd = [sys.executable, "-m", "experiment", "simulate-study", "--protocol", str(VARGA)]
    cmd += ["--participants", "5", "--data", str(data), "--workers", "2"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:  # kill once a participant is done and another is midway
            time.sleep(0.2)
            ids = participants(data) if data.is_dir() else []
            if len(ids) < 5:
                continue
            counts = [sum(s == "complete" for s, _ in _ended(data, pid).values()) for pid in ids]
            if any(c >= 36 for c in counts) and any(0 < c < 36 for c in counts):
                break
        else:
            pytest.fail("the virtual study never got midway")
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    done = {}
    for pid in participants(data):
        e = _ended(data, pid)
        with open_participant(data, pid, readonly=True) as st:
            answered = len(st.answers()) == 19  # a participant is done once the final questions are in
        if sum(s == "complete" for s, _ in e.values()) == 36 and answered:
            done[pid] = e
    assert done and len(done) < 5
    r = simulate_study(VARGA, 5, data, workers=2)
    assert r["skipped"] == len(done) and r["run_now"] == 5 - len(done)
    for pid, e in done.items():
        assert _ended(data, pid) == e  # finished participants were not touched
    for pid in participants(data):
        with open_participant(data, pid, readonly=True) as st:
            assert all(t["status"] == "complete" for t in active_trials(st))


def test_real_participants_are_never_mixed_with_virtual_ones(tmp_path, cli_inprocess):
    cli_inprocess("participant", "new", "--protocol", str(PILOT), "--data", str(tmp_path))
    r = cli_inprocess(
        "simulate-study", "--protocol", str(PILOT), "--participants", "2", "--data", str(tmp_path), check=False
    )
    assert r.returncode == 2 and "did not create" in r.stderr and "Traceback" not in r.stderr
    assert participants(tmp_path) == ["P01"]


def test_a_second_study_in_the_same_directory_is_refused(tmp_path, cli_inprocess):
    simulate_study(PILOT, 1, tmp_path, workers=1)
    args = ["simulate-study", "--protocol", str(PILOT), "--participants", "1", "--data", str(tmp_path)]
    r = cli_inprocess(*args, "--seed", "99", check=False)
    assert r.returncode == 2 and "seed" in r.stderr and "Traceback" not in r.stderr
    r = cli_inprocess(*args, "--workers", "0", check=False)
    assert r.returncode == 2 and "--workers" in r.stderr


def test_a_local_dask_cluster_of_two_workers_runs_the_same_study(tmp_path):
    """The engine for several machines, run locally: the stores travel to the workers and back."""
    pytest.importorskip("distributed")
    local, dask = tmp_path / "local", tmp_path / "dask"
    simulate_study(PILOT, 2, local, workers=2)
    r = simulate_study(PILOT, 2, dask, workers=2, engine="dask")
    assert r["run_now"] == 2 and r["complete"] == 12
    for pid in participants(local):
        with open_participant(local, pid, readonly=True) as a, open_participant(dask, pid, readonly=True) as b:
            ta, tb = active_trials(a), active_trials(b)
            assert [(t["scenario"], t["T_end"], t["ticks"]) for t in ta] == [
                (t["scenario"], t["T_end"], t["ticks"]) for t in tb
            ]
            for x, y in zip(ta, tb):  # bit for bit, but for the solver's wall time
                same = [r._replace(solve_ms=0.0) for r in a.ticks(x["trial_id"])]
                assert same == [r._replace(solve_ms=0.0) for r in b.ticks(y["trial_id"])]


def test_a_study_of_its_own_scenarios_runs_virtually_each_from_its_own_start(tmp_path, cli):
    """protocols/speed_distance.yaml: two factors (speed, distance), each level changing the
    vehicle's start and the simulated person; the algorithms hold each condition's speed."""
    text = (ROOT / "protocols" / "speed_distance.yaml").read_text().replace("repetitions: 2", "repetitions: 1")
    (tmp_path / "sd.yaml").write_text(text)
    out = cli(
        "simulate-study", "--protocol", str(tmp_path / "sd.yaml"), "--participants", "1", "--data", str(tmp_path / "v")
    )
    assert "12 trials" in out.stdout
    with open_participant(tmp_path / "v", "P01", readonly=True) as st:
        trials = active_trials(st)
        assert len(trials) == 12 and all(t["status"] == "complete" for t in trials)
        for t in trials:
            ticks = st.ticks(t["trial_id"])
            fast = "-fast-" in t["scenario"]
            speed = 13.89 if fast else 8.33
            assert ticks[0].x_veh == pytest.approx(50.0 if t["scenario"].endswith("-near") else 80.0, abs=0.5)
            assert ticks[0].v_veh == pytest.approx(speed, abs=0.1)
            later = max(r.v_veh for r in ticks[4 * 90 :])  # the car holds its own cruise, not 8.33 m/s
            assert later > 10.0 if fast else later < 8.5
    cli("analyze", str(tmp_path / "v"), "--out", str(tmp_path / "r"))
    kruskal = (tmp_path / "r" / "kruskal.csv").read_text()
    for name in ("crossing-slow-far", "crossing-slow-near", "crossing-fast-far", "crossing-fast-near"):
        assert kruskal.count(f"\n{name},") == 3 and (tmp_path / "r" / f"table_{name}.md").is_file()
    for factor, levels in (("speed", ("slow", "fast")), ("distance", ("far", "near"))):  # each level pools the other's
        by = pd.read_csv(tmp_path / "r" / f"factor_{factor}_kruskal.csv")
        assert list(by["level"].unique()) == list(levels) and set(by["n_NIA"]) == {2}
        assert (tmp_path / "r" / f"factor_{factor}.md").is_file()
    assert "By speed: the algorithms at each level" in (tmp_path / "r" / "report.html").read_text()


def test_a_cohort_file_says_who_the_participants_are_and_stays_with_them(tmp_path, cli_inprocess):
    """`--cohort FILE`: the participants are drawn from it (slow walkers cross later), each store
    keeps it (a resumed session draws from it again), and the directory refuses another cohort."""
    (tmp_path / "slow.yaml").write_text(
        "cohort: slow\ntraits:\n  walk_speed: {normal: [0.6, 0.0]}\n  gap: {uniform: [2.0, 2.5]}\n"
        "demographics: {age: {normal: [70, 0]}, share_female: 1.0}\n"
    )
    t_end = {}
    for name, extra in (("uniform", []), ("slow", ["--cohort", str(tmp_path / "slow.yaml")])):
        data = tmp_path / name
        args = ["simulate-study", "--protocol", str(PILOT), "--participants", "1", "--data", str(data), *extra]
        assert "1 participants" in cli_inprocess(*args).stdout
        with open_participant(data, "P01", readonly=True) as st:
            kept = st.meta("cohort")
            t_end[name] = {t["trial_id"]: t["T_end"] for t in active_trials(st) if t["scenario"] == "crossing"}
        assert (kept is None) == (name == "uniform")
    assert kept["cohort"] == "slow" and kept["traits"]["walk_speed"] == {"normal": [0.6, 0.0]}
    assert json.loads((data / "P01" / "demographics.json").read_text()) == {"age": 70.0, "sex": "female"}
    assert not (tmp_path / "uniform" / "P01" / "demographics.json").exists()  # the uniform cohort's have none
    assert all(t_end["slow"][k] > t_end["uniform"][k] + 2.0 for k in t_end["uniform"])  # 0.6 m/s, not 1.1-1.6
    mixed = cli_inprocess(
        "simulate-study", "--protocol", str(PILOT), "--participants", "2", "--data", str(tmp_path / "slow"), check=False
    )
    assert mixed.returncode == 2 and "cohort 'slow" in mixed.stderr and "Traceback" not in mixed.stderr
    bad = cli_inprocess(*args[:-1], str(tmp_path / "missing.yaml"), check=False)
    assert bad.returncode == 2 and "missing.yaml" in bad.stderr and "Traceback" not in bad.stderr
