"""Replay of recorded trials: sessions run headless and live over Zenoh replay bit for bit, a
tampered recording is caught at its tick and field, counterfactuals run open loop."""

import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiment.replay.recordings import from_store
from experiment.replay.replay import Recording, counterfactual, replay
from experiment.study.recorder import Recorder
from experiment.study.store import Store, open_participant
from experiment.wire import bus
from experiment.wire.bus import ask, free_port
from tests.conftest import own_flags, short_pilot

ROOT = Path(__file__).resolve().parents[2]
STOP = ("--stop-tracker-after", "6.0")  # the tracker falls silent 6 s into the trial


def _session(tmp_path, cli, pid: str, text: str | None = None) -> Path:
    (tmp_path / "p.yaml").write_text(text or (ROOT / "protocols" / "pilot.yaml").read_text())
    cli("participant", "new", "--protocol", str(tmp_path / "p.yaml"), "--id", pid, "--data", str(tmp_path))
    return tmp_path


def test_a_headless_session_replays_identically_and_its_summary_says_so(tmp_path, cli):
    data = _session(tmp_path, cli, "H1")
    cli("run", "H1", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(data))
    out = json.loads(cli("replay", "--all", "--data", str(data), "--json").stdout)
    assert out["summary"]["trials"] == out["summary"]["identical"] == 6
    assert "algorithm" not in str(out) and set(out["summary"]["by_color"]) == {"red", "green", "blue"}  # blinded
    text = cli("replay", "--all", "--data", str(data)).stdout
    assert not any(a in text for a in ("iampdm", "rbdm", "nia")) and "  red " in text, text
    out = json.loads(cli("replay", "--all", "--data", str(data), "--json", "--unblind").stdout)
    assert {t["algorithm"] for t in out["trials"]} == {"iampdm", "rbdm", "nia"} and out["summary"]["by_algorithm"]
    for t in out["trials"]:
        assert t["identical"] and t["max_abs_diff"] == 0.0 and t["first_diff_tick"] is None and t["speedup"] > 1
    one = json.loads(cli("replay", "H1", "--trial", "1", "--data", str(data), "--json").stdout)
    assert set(one) >= {"participant", "trial", "ticks", "identical", "max_abs_diff", "first_diff_tick", "speedup"}
    assert one["participant"] == "H1" and one["trial"] == "H1-t001a1" and one["identical"]  # trial 1: plan index 0
    gone = cli("replay", "H1", "--trial", "0", "--data", str(data), check=False)
    assert gone.returncode != 0 and "give a trial number 1..6" in gone.stderr


def test_a_tampered_tick_is_named_by_tick_and_field_and_fails_the_command(tmp_path, cli_inprocess):
    data = _session(tmp_path, cli_inprocess, "H2")
    cli_inprocess("run", "H2", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(data))
    with open_participant(data, "H2") as st:
        tid = next(t["trial_id"] for t in st.trials() if st.request(t["trial_id"])["algorithm"] == "rbdm")
    con = sqlite3.connect(data / "H2" / "store.sqlite")
    with con:
        con.execute("UPDATE ticks SET v_veh = v_veh + 1e-7 WHERE trial_id = ? AND tick = 300", (tid,))
    con.close()
    p = cli_inprocess("replay", "H2", "--trial", tid, "--data", str(data), "--json", check=False)
    r = json.loads(p.stdout)
    assert p.returncode == 1 and not r["identical"]
    assert r["first_diff_tick"] == 300 and r["first_diff_field"] == "v_veh" and 0 < r["max_abs_diff"] < 2e-7
    p = cli_inprocess("replay", "H2", "--trial", tid, "--data", str(data), check=False)
    assert "DIFFERS from tick 300" in p.stdout and "field v_veh" in p.stdout and "rbdm" not in p.stdout
    p = cli_inprocess("replay", "H2", "--trial", tid, "--data", str(data), "--unblind", check=False)
    assert "= rbdm, " in p.stdout
    bad = cli_inprocess("replay", "H2", "--trial", "99", "--data", str(data), check=False)
    assert bad.returncode == 2 and "no such trial" in bad.stderr and "Traceback" not in bad.stderr


def test_a_counterfactual_drives_the_recorded_pedestrian_open_loop(tmp_path, cli_inprocess):
    data = _session(tmp_path, cli_inprocess, "H3")
    cli_inprocess("run", "H3", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(data))
    with open_participant(data, "H3", readonly=True) as st:
        rec = from_store(st, "1")
    same, end = counterfactual(rec)
    assert end == rec.end and [r._replace(solve_ms=0) for r in same] == [r._replace(solve_ms=0) for r in rec.ticks]
    other = "nia" if rec.algorithm != "nia" else "rbdm"
    ticks, _ = counterfactual(rec, other)
    assert {r.status.split("_")[0] for r in ticks if r.decided} != {r.status.split("_")[0] for r in rec.ticks}
    assert [r.tracker_y for r in ticks] == [r.tracker_y for r in rec.ticks[: len(ticks)]]  # the same person
    blind = cli_inprocess("replay", "H3", "--trial", "1", "--algorithm", other, "--data", str(data), check=False)
    assert blind.returncode == 2 and "add --unblind" in blind.stderr and rec.algorithm not in blind.stdout
    unblind = ("--data", str(data), "--unblind")
    out = json.loads(cli_inprocess("replay", "H3", "--trial", "1", "--algorithm", other, *unblind, "--json").stdout)
    assert out["open_loop"] and out["counterfactual"]["algorithm"] == other
    assert out["recorded"]["algorithm"] == rec.algorithm and "T_end" in out["counterfactual"]
    text = cli_inprocess("replay", "H3", "--trial", "1", "--algorithm", other, *unblind).stdout
    assert "OPEN LOOP" in text and "T_end" in text


@pytest.mark.slow  # 41 s; a live trial replaying bit-exactly stays in the default run (the next test, and the demo's)
def test_a_live_session_is_stored_whole_and_replays_identically_for_every_algorithm(tmp_path, cli, witness):
    """Real time: the embedded loop node, the simulated participant in its own process, the
    recorder; every trial complete and unflagged, every tick and answer stored, and each trial
    replays bit-exactly (solver fallbacks replay too: the next test)."""
    text = short_pilot()
    text = text.replace("scenarios: [crossing, delayed_remaining]", "scenarios: [crossing]")
    data = _session(tmp_path, cli, "L1", text)
    out = cli("run", "L1", "--inputs", "sim", "--no-view", "--data", str(data), timeout=300).stdout
    assert "session complete: 3 of 3 trials" in out, out
    with open_participant(data, "L1", readonly=True) as st:
        trials = [t for t in st.trials() if t["status"] == "complete"]
        assert len(trials) == 3 and all(own_flags(st, t, witness) == [] for t in trials), [
            (t["trial_id"], t["flags"]) for t in trials
        ]
        for t in trials:
            ticks = st.ticks(t["trial_id"])
            assert len(ticks) == t["ticks"] and ticks[-1].tick == len(ticks) - 1  # every tick stored
            assert all(r.stale == "" for r in ticks) or t["flags"] != own_flags(st, t, witness)
        assert len(st.answers()) == 3 + 4
        results = [replay(from_store(st, t)) for t in trials]
    assert {r.algorithm for r in results} == {"iampdm", "rbdm", "nia"}
    for r in results:
        assert r.identical, (r.trial, r.first, r.differing_fields)


def test_a_live_trial_with_solver_fallbacks_and_watchdog_braking_replays_identically(tmp_path):
    rig, endpoint = f"r{os.getpid()}x{random.randrange(1 << 30)}", f"tcp/127.0.0.1:{free_port()}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "experiment", *args],
            stdout=open(tmp_path / f"{args[0]}.log", "w"),
            stderr=subprocess.STDOUT,
            env=env,
        )
        for args in (
            ["loop", "--rig", rig, "--listen", endpoint],
            ["sim-participant", "--scenario", "crossing", "--seed", "3", "--rig", rig, "--connect", endpoint, *STOP],
        )
    ]
    request = {
        "command": "start",
        "trial_id": "W1",
        "algorithm": "iampdm",
        "parameters": {"max_iter": 4, "restart_max_iter": 3},
        "scenario": "crossing",
        "geometry": {"veh_start": 45.0},
        "trial": {"timeout": 10.0},
    }
    try:
        with (
            bus.session(bus.Endpoints.node([endpoint]), wait=30.0, say=lambda m: None) as s,
            Store(tmp_path / "store.sqlite", create=True) as store,
        ):
            rec = Recorder(s, rig, store)
            deadline = time.monotonic() + 30.0
            prepare = {"command": "prepare", "algorithm": "iampdm", "parameters": request["parameters"]}
            while not (ready := ask(s, bus.Keys(rig), prepare, timeout=30.0)).get("ready") and ready.get("ok"):
                time.sleep(0.2)  # the node builds the capped solver off its loop's thread
            assert ready.get("ok"), ready
            while not (reply := ask(s, bus.Keys(rig), request, timeout=30.0))["ok"] and time.monotonic() < deadline:
                time.sleep(0.1)  # the participant's samples are not flowing yet
            assert reply["ok"], reply
            rec.expect("W1", reply["key"])  # the trial's seal: only its loop node's ticks are stored
            ended = None
            while ended is None and time.monotonic() < deadline + 30.0:
                ended = next((e for e in rec.poll() if e["event"] == "trial_ended"), None)
                time.sleep(0.05)
            time.sleep(0.3)
            rec.poll()
            ticks = store.ticks("W1")
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
            p.wait(15)
    assert ended is not None and "watchdog:tracker" in ended["flags"]
    assert any(r.stale for r in ticks) and any(r.fallback and r.decided for r in ticks)
    r = replay(Recording("", "W1", request, ticks, ended["end"]))
    assert r.identical, (r.first, r.differing_fields)
    assert r.ticks == len(ticks) == ended["ticks"]
