import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from experiment.core.blinding import DECISION_FIELDS
from experiment.study.protocol import load_protocol
from experiment.study.registry import create_participant
from experiment.study.session import active_trials, next_step, recover, repeat, retry
from experiment.study.store import open_participant
from tests.conftest import Running, alive, run_main, tiny_protocol

ROOT = Path(__file__).resolve().parents[2]
PILOT = load_protocol(ROOT / "protocols" / "pilot.yaml")


def test_ids_are_validated_and_never_overwritten(tmp_path, cli_inprocess):
    for bad in ("../x", "a/b", "", ".hidden", "x" * 40):
        with pytest.raises(ValueError, match="not allowed"):
            create_participant(tmp_path, PILOT, bad)
    assert create_participant(tmp_path, PILOT, "S1") == "S1"
    with pytest.raises(FileExistsError, match="already exists"):
        create_participant(tmp_path, PILOT, "S1")
    r = cli_inprocess(
        "participant",
        "new",
        "--protocol",
        str(ROOT / "protocols" / "pilot.yaml"),
        "--id",
        "S1",
        "--data",
        str(tmp_path),
        check=False,
    )
    assert r.returncode == 2 and "already exists" in r.stderr
    r = cli_inprocess(
        "participant",
        "new",
        "--protocol",
        str(ROOT / "protocols" / "pilot.yaml"),
        "--id",
        "../etc",
        "--data",
        str(tmp_path),
        check=False,
    )
    assert r.returncode == 2 and "not allowed" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S1", "registry.jsonl", "study.secret"]  # nothing half-made


def test_plan_is_blind_unless_asked(tmp_path, cli):
    create_participant(tmp_path, PILOT, "B1")
    blind = json.loads(cli("plan", "B1", "--json", "--data", str(tmp_path)).stdout)
    assert set(blind) == {"participant", "seed", "trials"}
    assert all(set(t) == {"trial", "index", "block", "scenario", "color"} for t in blind["trials"])
    assert "iampdm" not in cli("plan", "B1", "--data", str(tmp_path)).stdout
    unblind = json.loads(cli("plan", "B1", "--json", "--unblind", "--data", str(tmp_path)).stdout)
    assert all(t["algorithm"] in ("iampdm", "rbdm", "nia") for t in unblind["trials"])
    with open_participant(tmp_path, "B1") as st:
        assert "algorithm" not in json.dumps(st.meta("plan"))  # the key is kept apart from the plan


def test_trials_are_numbered_from_1_and_stores_made_before_keep_their_ids(tmp_path, cli_inprocess):
    create_participant(tmp_path, PILOT, "N1")
    plan = cli_inprocess("plan", "N1", "--data", str(tmp_path)).stdout.splitlines()
    first = json.loads(cli_inprocess("plan", "N1", "--json", "--data", str(tmp_path)).stdout)["trials"][0]
    assert plan[2].split()[:2] == ["1", "1"] and first["trial"] == 1 and first["index"] == 0
    with open_participant(tmp_path, "N1") as st:
        assert [t["trial_id"] for t in st.trials()][:2] == ["N1-t001a1", "N1-t002a1"]
        t = st.trials()[0]
        st.set_trial(t["trial_id"], "aborted")
        assert retry(st, t)["trial_id"] == "N1-t001a2"
        st.con.execute("DELETE FROM meta WHERE key = 'first_trial_number'")  # as a store made before 2026-12-18
        st.con.commit()
        assert retry(st, t)["trial_id"] == "N1-t000a3"  # its own numbering, never a mix


def test_state_machine_resume_abort_and_repeat(tmp_path):
    create_participant(tmp_path, PILOT, "M1")
    with open_participant(tmp_path, "M1") as st:
        first = next_step(st, PILOT).trial
        st.set_trial(first["trial_id"], "running")
        assert recover(st) == [first["trial_id"]]  # a crash left it running
        step = next_step(st, PILOT)
        assert step.trial["trial_id"] == first["trial_id"] and step.trial["status"] == "aborted"
        again = retry(st, step.trial)
        assert again["attempt"] == 2 and again["idx"] == first["idx"]
        st.set_trial(again["trial_id"], "complete")
        new = repeat(st, st.trial(again["trial_id"]))
        assert st.trial(again["trial_id"])["status"] == "invalid"
        same = [t for t in active_trials(st) if t["scenario"] == first["scenario"]]
        assert same[-1]["trial_id"] == new["trial_id"]  # appended to the same scenario
        assert all(t["run_order"] < new["run_order"] for t in same[:-1])
        assert next_step(st, PILOT).trial["trial_id"] != first["trial_id"]


def test_whole_varga_session_headless_and_its_export(tmp_path, cli):
    cli(
        "participant",
        "new",
        "--protocol",
        str(ROOT / "protocols" / "varga2026.yaml"),
        "--data",
        str(tmp_path),
        "--demographic",
        "occupation=zebrakeeper",
    )
    t0 = time.monotonic()
    out = cli("run", "P01", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(tmp_path)).stdout
    assert time.monotonic() - t0 < 180
    assert "session complete: 36 of 36 trials" in out
    cli("export", "P01", "--format", "csv", "--out", str(tmp_path / "out"), "--data", str(tmp_path))
    trials = pd.read_csv(tmp_path / "out" / "trials.csv")
    assert (trials.status == "complete").sum() == 36 and trials["plan_index"].is_unique
    assert {"participant", "plan_index", "block", "scenario", "color", "status", "T_end", "TTC_avg", "DST_avg"} <= set(
        trials.columns
    ) and "algorithm" not in trials.columns
    ticks = pd.read_csv(tmp_path / "out" / "ticks.csv")
    assert {"participant", "trial", "t", "x_veh", "v_veh", "a_veh", "y_ped", "v_ped", "intention", "zone"} <= set(
        ticks.columns
    ) and len(ticks) > 36 * 1000
    # blinded: every color speaks the same neutral vocabulary, and no field says how an algorithm decided
    by_color = ticks.merge(trials[["trial_id", "color"]], left_on="trial", right_on="trial_id").groupby("color")
    vocabulary = {c: set(g.status) for c, g in by_color}
    assert len(vocabulary) == 3 and all(v == {"steady", "accelerate", "brake"} for v in vocabulary.values()), vocabulary
    assert not set(DECISION_FIELDS) & set(ticks.columns)
    exported = "".join(f.read_text() for f in (tmp_path / "out").iterdir())
    assert not any(word in exported for word in ("iampdm", "rbdm", "nia", "mpc", "rule_", "fallback", "solve_ms"))
    cli("export", "P01", "--unblind", "--out", str(tmp_path / "unblinded"), "--data", str(tmp_path))
    raw = pd.read_csv(tmp_path / "unblinded" / "ticks.csv")
    assert set(DECISION_FIELDS) <= set(raw.columns) and raw.status.str.startswith("mpc").any()
    answers = pd.read_csv(tmp_path / "out" / "answers.csv")
    assert len(answers) == 2 * 6 + 7 and not answers.duplicated(["questionnaire", "block", "item", "color"]).any()
    assert "zebrakeeper" not in exported  # demographics are kept apart
    assert json.loads((tmp_path / "P01" / "demographics.json").read_text()) == {"occupation": "zebrakeeper"}
    listing = cli("participant", "list", "--data", str(tmp_path)).stdout
    assert "P01" in listing and "36/36" in listing and "done" in listing


def _status(db: Path):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
    try:
        running = con.execute("SELECT count(*) FROM trials WHERE status='running'").fetchone()[0]
        answers = con.execute("SELECT count(*) FROM answers").fetchone()[0]
        done = con.execute("SELECT count(*) FROM trials WHERE status='complete'").fetchone()[0]
        return running, answers, done
    except sqlite3.OperationalError:
        return 0, 0, 0
    finally:
        con.close()


def test_kill_9_at_random_moments_loses_nothing(tmp_path):
    """kill -9 inside trials and inside questionnaires; each run resumes; at the end
    every trial is complete exactly once and no answer is duplicated."""
    data = tmp_path / "data"
    create_participant(data, load_protocol(ROOT / "protocols" / "varga2026.yaml"), "K1")
    db = data / "K1" / "store.sqlite"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [
        sys.executable,
        "-m",
        "experiment",
        "run",
        "K1",
        "--inputs",
        "sim",
        "--clock",
        "sim",
        "--no-view",
        "--data",
        str(data),
        "--pace",
        "0.15",
    ]
    rng = random.Random(1)
    kills = {"trial": 0, "questionnaire": 0}
    exports = []
    for round_ in range(12):
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=ROOT)
        want = "trial" if kills["trial"] < 4 else "questionnaire" if kills["questionnaire"] < 2 else "none"
        deadline = time.monotonic() + 60
        killed = False
        while p.poll() is None and time.monotonic() < deadline:
            running, answers, _done = _status(db)
            inside_q = answers in range(1, 6) or answers in range(7, 12) or answers in range(13, 19)
            if (want == "trial" and running and rng.random() < 0.3) or (want == "questionnaire" and inside_q):
                os.kill(p.pid, signal.SIGKILL)
                killed = True
                kills["trial" if running else "questionnaire"] += 1
                break
            time.sleep(0.01)
        p.wait(30)
        if not killed:
            assert p.returncode == 0, p.stderr.read().decode()
            break
        out = tmp_path / f"export{round_}"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "experiment",
                "export",
                "K1",
                "--format",
                "parquet",
                "--out",
                str(out),
                "--data",
                str(data),
            ],
            check=True,
            env=env,
            cwd=ROOT,
            capture_output=True,
        )
        exports.append(out)
    assert kills["trial"] >= 3 and kills["questionnaire"] >= 2, kills
    with open_participant(data, "K1") as st:
        assert st.con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        trials = st.trials()
        complete = [t for t in trials if t["status"] == "complete"]
        assert sorted(t["idx"] for t in complete) == list(range(36))  # each exactly once
        assert any(t["status"] == "aborted" and t["end_reason"] == "interrupted" for t in trials)
        answers = st.answers()
        assert (
            len(answers) == 19 and len({(a["questionnaire"], a["block"], a["item"], a["color"]) for a in answers}) == 19
        )
    for out in exports:  # every earlier file is still readable
        for name in ("trials", "ticks", "answers", "events"):
            pd.read_parquet(out / f"{name}.parquet")


def test_terminal_questionnaire_validates_every_answer():
    from experiment.study.console import TerminalUI, parse_answer

    p = load_protocol(ROOT / "protocols" / "varga2026.yaml")
    q2, q1, text = (
        p.questionnaires["final"].items[1],
        p.questionnaires["final"].items[0],
        p.questionnaires["final"].items[2],
    )
    assert parse_answer(q2, " 12 ") == 12 and parse_answer(q1, "2") == "green" and parse_answer(q1, "Blue") == "blue"
    for bad in ("16", "-1", "twelve", "7.5"):
        with pytest.raises(ValueError, match="from 0 to 15"):
            parse_answer(q2, bad)
    with pytest.raises(ValueError, match="red, green, blue"):
        parse_answer(q1, "purple")
    assert parse_answer(text, "  fine ") == "fine"
    typed = iter(["abc", "99", "11"])
    import io

    out = io.StringIO()
    ui = TerminalUI(p, input_fn=lambda prompt: next(typed), out=out)
    assert ui.answer(q2, "red", q2.text.replace("{color}", "red"), 0) == 11
    assert out.getvalue().count("✗") == 2  # told twice what is allowed
    typed = iter(["x", "p", "", ""])
    assert (
        ui.before_trial({"idx": 0, "block": 1, "scenario": "crossing", "color": "red", "attempt": 1}, 0, 36, "go", 0)
        == "start"
    )


def test_preflight_says_plainly_what_is_missing(tmp_path, cli, default_endpoint):
    run_main(
        "participant",
        "new",
        "--protocol",
        str(ROOT / "protocols" / "pilot.yaml"),
        "--id",
        "F1",
        "--data",
        str(tmp_path),
    )
    r = cli("run", "F1", "--no-view", "--data", str(tmp_path), check=False, timeout=120)
    assert r.returncode == 1
    assert "✗ tracker: 0 samples/s" in r.stdout and "experiment bridge vive" in r.stdout
    assert "✗ joystick: 0 samples/s" in r.stdout and "pre-flight checks failed" in r.stdout
    with open_participant(tmp_path, "F1") as st:
        assert all(t["status"] == "planned" for t in st.trials())  # nothing was started


def test_yes_starts_trials_at_once_but_never_answers_for_a_person():
    from experiment.study.console import TerminalUI

    p = load_protocol(ROOT / "protocols" / "pilot.yaml")
    typed = iter(["7"])
    ui = TerminalUI(p, input_fn=lambda prompt: next(typed), auto_start=True, out=open(os.devnull, "w"))
    assert (
        ui.before_trial({"idx": 0, "block": 1, "scenario": "crossing", "color": "red", "attempt": 1}, 0, 6, "go", 0)
        == "start"
    )
    item = p.questionnaires["quick"].items[0]
    assert ui.answer(item, "red", item.text, 1) == 7  # typed, not simulated


def test_devices_on_the_default_endpoint_reach_the_loop_that_run_embeds(tmp_path, default_endpoint):
    """A simulated participant stands in for the bridges (same keys, same default endpoint):
    the tracker check passes, and the range check too — asked on the bus to press and
    release the trigger (as the participant's page asks a person), the simulated person does."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    create_participant(tmp_path, PILOT, "D1")
    device = subprocess.Popen(
        [sys.executable, "-m", "experiment", "sim-participant", "--scenario", "follow", "--duration", "60"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        r = subprocess.run(
            [sys.executable, "-m", "experiment", "run", "D1", "--no-view", "--data", str(tmp_path)],
            cwd=ROOT,
            env=env,
            input="\nq\n",  # Enter after the range check, then quit before the first trial
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        device.send_signal(signal.SIGINT)
        device.wait(15)
    assert "loop node starting on tcp/127.0.0.1:7447, rig 'lab'" in r.stdout, r.stdout + r.stderr
    rate = int(r.stdout.split("✓ tracker: ")[1].split(" ")[0])
    assert 80 <= rate <= 100 and "from sim" in r.stdout
    assert "✓ joystick range: 0.00 .. 1.00" in r.stdout and r.returncode == 0, r.stdout + r.stderr
    assert "Traceback" not in r.stderr


def test_ctrl_c_aborts_a_trial_and_asks_sigterm_ends_the_session_and_its_processes(tmp_path):
    """Ctrl-C during a trial that started by itself aborts it and waits at a prompt (never
    a next attempt unasked); SIGTERM ends the session cleanly, the attempt stored as aborted,
    and every process the session started with it."""
    create_participant(tmp_path, load_protocol(tiny_protocol(tmp_path)), "C1")
    run = Running("run", "C1", "--inputs", "sim", "--data", str(tmp_path))
    try:
        run.wait_for("── trial 1 · 0 of 3 done")
        kids = run.children()
        assert len(kids) == 2  # the loop node and the simulated participant
        time.sleep(1.5)
        run.p.send_signal(signal.SIGINT)
        run.wait_for("trial aborted — [Enter] re-run   q: quit")
        time.sleep(2.0)
        assert "attempt 2" not in run.text() and run.p.poll() is None  # it waits for the experimenter
        run.type("")
        run.wait_for("attempt 2")
        time.sleep(1.0)
        run.p.send_signal(signal.SIGTERM)
        assert run.p.wait(30) == 143, run.text()
    finally:
        if run.p.poll() is None:
            run.p.kill()
    assert "experiment: terminated; run the same command again to resume" in run.text()
    deadline = time.monotonic() + 2.0
    while any(alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(k) for k in kids)
    with open_participant(tmp_path, "C1", readonly=True) as st:
        first = [t for t in st.trials() if t["idx"] == 0]
    assert [(t["attempt"], t["status"], t["end_reason"]) for t in first] == [
        (1, "aborted", "aborted:experimenter"),
        (2, "aborted", "aborted:session_ended"),
    ]


def test_the_processes_of_a_session_killed_with_sigkill_die_with_it(tmp_path):
    create_participant(tmp_path, load_protocol(tiny_protocol(tmp_path)), "K1")
    run = Running("run", "K1", "--inputs", "sim", "--data", str(tmp_path))
    try:
        run.wait_for("── trial 1 · 0 of 3 done")
        kids = run.children()
        assert len(kids) == 2 and all(alive(k) for k in kids)
        run.p.kill()
        run.p.wait(10)
        deadline = time.monotonic() + 2.0
        while any(alive(k) for k in kids) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [k for k in kids if alive(k)], "orphans left at real-time priority"
    finally:
        if run.p.poll() is None:
            run.p.kill()
