"""Bad input to the commands, as a careless user gives it: each gets a message naming the
flag, file or store and what is allowed, a non-zero exit, and never a traceback."""

import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from experiment.cli import main
from experiment.core.loop import trial_from_request
from experiment.core.params import ConfigError
from experiment.study import store as store_module
from experiment.study.store import open_participant

ROOT = Path(__file__).resolve().parents[2]
PILOT = ROOT / "protocols" / "pilot.yaml"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """The command in this process, as cli.main answers it; a traceback fails the test."""
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse's answer to a bad flag
        rc = e.code
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """Four participants of the pilot, the first with its session run."""
    d = tmp_path_factory.mktemp("study") / "data"
    for _ in range(4):
        assert main(["participant", "new", "--protocol", str(PILOT), "--data", str(d)]) == 0
    return d


def damage(d: Path) -> Path:
    """A copy of the study whose P01 is truncated, P02 zeroed and P03 overwritten in the middle."""
    out = d.parent / "damaged"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(d, out)
    p1, p2, p3 = (out / p / "store.sqlite" for p in ("P01", "P02", "P03"))
    with open(p1, "r+b") as f:
        f.truncate(3000)
    p2.write_bytes(bytes(p2.stat().st_size))
    with open(p3, "r+b") as f:
        f.seek(5000)
        f.write(os.urandom(3000))
    return out


def test_damaged_stores_are_named_and_never_block_the_others(study, capsys, tmp_path):
    d = damage(study)
    rc, out, err = run(capsys, "participant", "list", "--data", str(d))
    assert rc == 1 and "P04            3 pilot" in out
    for p in ("P01", "P02", "P03"):
        assert f"skipped {p}: {d / p / 'store.sqlite'}: not a readable store" in err
    rc, out, err = run(capsys, "analyze", str(d), "--out", str(tmp_path / "report"))
    assert rc == 1 and "(1 participants," in out and "skipped P02" in err
    assert (tmp_path / "report" / "report.html").is_file()
    rc, out, err = run(capsys, "participant", "new", "--protocol", str(PILOT), "--data", str(d))
    assert rc == 0 and "created participant P05 (index 4" in out
    for argv in (("export", "P02", "--out", str(tmp_path / "x")), ("run", "P01", "--inputs", "sim", "--clock", "sim")):
        rc, out, err = run(capsys, *argv, "--data", str(d), "--no-view" if argv[0] == "run" else "--unblind")
        assert rc == 2 and f"{d / argv[1] / 'store.sqlite'}: not a readable store" in err


def test_a_damaged_store_in_a_fresh_interpreter_prints_no_traceback(study):
    d = damage(study)
    p = subprocess.run(
        [sys.executable, "-m", "experiment", "participant", "list", "--data", str(d)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert p.returncode == 1 and "Traceback" not in p.stderr and "skipped P03" in p.stderr


def _read_only(d: Path, *argv: str) -> subprocess.CompletedProcess:
    """``experiment ARGV`` with ``d`` read-only: a read-only bind mount (root), else no write permission."""
    cmd = [sys.executable, "-m", "experiment", *argv]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if os.geteuid() != 0:
        for p in [d, *d.rglob("*")]:
            p.chmod(p.stat().st_mode & ~0o222)
        return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    script = f'mount --bind "{d}" "{d}" && mount -o remount,bind,ro "{d}" && exec "$@"'
    p = subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", *cmd], capture_output=True, text=True, env=env)
    if "mount" in p.stderr and p.returncode != 0 and "experiment" not in p.stderr:
        pytest.skip(f"cannot make a read-only mount here: {p.stderr.strip()}")
    return p


def test_archived_stores_on_read_only_media_are_readable(study, tmp_path):
    d = tmp_path / "archive"
    shutil.copytree(study, d)
    p = _read_only(d, "participant", "list", "--data", str(d))
    assert p.returncode == 0 and "P04            3 pilot" in p.stdout, p.stderr
    p = _read_only(d, "export", "P01", "--out", str(tmp_path / "x"), "--data", str(d))
    assert p.returncode == 0 and (tmp_path / "x" / "ticks.csv").is_file(), p.stderr
    p = _read_only(d, "exclude", "P01", "--reason", "test", "--data", str(d))
    assert p.returncode == 2 and "read-only" in p.stderr and "Traceback" not in p.stderr


def test_a_full_disk_mid_run_is_said_plainly_and_the_session_resumes(study, capsys, monkeypatch, tmp_path):
    d = tmp_path / "data"
    shutil.copytree(study, d)
    real = store_module.connect

    def small_disk(path, readonly=False):  # SQLite's own "database or disk is full" after ~200 kB more
        con = real(path, readonly)
        if not readonly:
            pages = con.execute("PRAGMA page_count").fetchone()[0]
            con.execute(f"PRAGMA max_page_count = {pages + 50}")
        return con

    monkeypatch.setattr(store_module, "connect", small_disk)
    rc, out, err = run(capsys, "run", "P02", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(d))
    assert rc == 2 and "the disk is full" in err and "everything committed before is safe" in err, err
    monkeypatch.setattr(store_module, "connect", real)
    with open_participant(d, "P02", readonly=True) as st:
        stored = sum(t["status"] == "complete" for t in st.trials())
    assert stored < 6
    rc, out, err = run(capsys, "run", "P02", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(d))
    assert rc == 0 and "session complete: 6 of 6 trials" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ("bench", "loop", "--algorithm", "rbdm", "--ticks", "0"),
            "--ticks: '0' is not allowed; expected a whole number >= 1",
        ),
        (("bench", "loop", "--algorithm", "rbdm", "--ticks", "-5"), "--ticks: '-5' is not allowed"),
        (
            ("bench", "loop", "--algorithm", "rbdm", "--ticks", "many"),
            "--ticks: 'many' is not allowed; expected a whole number",
        ),
        (
            ("bench", "loop", "--algorithm", "iampdm", "--param", "solver=[unclosed"),
            "--param 'solver=[unclosed': the value is not a number, true/false or text YAML can read",
        ),
        (("bench", "loop", "--algorithm", "rbdm", "--param", "speed=fast"), "unknown key 'speed'"),
        (("trial", "status", "--timeout", "-1"), "--timeout: '-1' is not allowed; expected a positive number"),
        (("trial", "status", "--rig", "lab/*"), "--rig: 'lab/*' is not allowed"),
        (("participant", "new", "--protocol", str(PILOT), "--id", "P09\n"), "participant id 'P09\\n' is not allowed"),
        (("participant", "new", "--protocol", "/nonexistent.yaml"), "No such file"),
        (("participant", "new"), "--protocol FILE is required"),
        (("metrics", "/nonexistent.csv"), "/nonexistent.csv: no such file"),
        (("lab-certs", "--host", "bad host!"), "--host: 'bad host!' is not allowed; expected a DNS name"),
        (("lab-certs", "--days", "-5"), "--days: '-5' is not allowed; expected a whole number >= 1"),
    ],
)
def test_bad_flags_name_the_flag_and_what_is_allowed(capsys, tmp_path, argv, message):
    rc, _, err = run(capsys, *argv, *(("--data", str(tmp_path)) if argv[0] == "participant" else ()))
    assert rc == 2 and message in err, err


@pytest.mark.parametrize(
    "argv",
    [
        ("participant", "list"),
        ("demo", "--headless"),
        ("simulate-study", "--protocol", str(PILOT), "--participants", "2"),
    ],
)
def test_a_data_directory_with_a_file_on_its_way_is_named_before_anything_runs(capsys, tmp_path, argv):
    (tmp_path / "a-file").write_text("")
    rc, _, err = run(capsys, *argv, "--data", str(tmp_path / "a-file" / "study"))
    assert rc == 2 and f"--data: '{tmp_path / 'a-file' / 'study'}' is not allowed; expected a directory" in err, err


def test_a_huge_csv_field_and_a_rating_off_the_scale(capsys, tmp_path):
    f = tmp_path / "ratings.csv"
    f.write_text("participant,algorithm,score\nP01,iampdm," + "9" * 200_000 + "\n")
    rc, _, err = run(capsys, "analyze", "ratings", str(f))
    assert rc == 2 and f"{f}: line 2: not readable as CSV (field larger than field limit" in err
    rows = [f"P{i:02d},{a},{s}" for i in range(1, 6) for a, s in (("iampdm", 9), ("rbdm", 7), ("nia", 4))]
    f.write_text("participant,algorithm,score\n" + "\n".join([*rows, "P06,nia,-5000"]) + "\n")
    rc, _, err = run(capsys, "analyze", "ratings", str(f))
    assert rc == 2 and "row 16" in err and "column 'score': -5000 is outside the scale 0–15" in err
    rc, _, err = run(capsys, "analyze", "ratings", str(f), "--scale=-9999:15")
    assert rc == 0
    rc, _, err = run(capsys, "analyze", "ratings", str(f), "--scale", "15:0")
    assert rc == 2 and "--scale '15:0': expected LO:HI with LO < HI" in err


def test_record_refuses_a_file_that_is_not_a_store(capsys, tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("my notes, not a database\n" * 100)
    rc, _, err = run(capsys, "record", "--out", str(text), "--duration", "0.1")
    assert rc == 2 and f"{text}: not a readable store (file is not a database)" in err
    assert text.read_text().startswith("my notes")
    other = tmp_path / "other.db"
    with sqlite3.connect(other) as con:
        con.execute("CREATE TABLE people (name TEXT)")
    rc, _, err = run(capsys, "record", "--out", str(other), "--duration", "0.1")
    assert rc == 2 and "an SQLite database, but not a store: tables people" in err


def test_exclude_without_a_reason_keeps_the_exclusion(study, capsys, tmp_path):
    d = tmp_path / "data"
    shutil.copytree(study, d)
    assert run(capsys, "exclude", "P03", "--reason", "fell asleep", "--data", str(d))[0] == 0
    rc, _, err = run(capsys, "exclude", "P03", "--data", str(d))
    assert rc == 2 and "--reason TEXT is required" in err
    with open_participant(d, "P03", readonly=True) as st:
        assert st.meta("exclusion")["reason"] == "fell asleep"


def test_a_start_request_whose_trial_options_are_not_an_object():
    with pytest.raises(ConfigError, match=r"start\.trial: expected a mapping of parameters, got str"):
        trial_from_request({"v": 1, "command": "start", "algorithm": "nia", "trial": "fast"})
    with pytest.raises(ConfigError, match=r"start.trial.rate: 'fast' is not allowed; expected a number in \[10"):
        trial_from_request({"v": 1, "command": "start", "algorithm": "nia", "trial": {"rate": "fast"}})


def test_an_unexpected_error_is_one_line_not_a_traceback(capsys, monkeypatch):
    import experiment.study.commands as commands

    monkeypatch.setattr(commands, "plan", lambda args: {}["bug"])
    rc, _, err = run(capsys, "plan", "P01")
    assert rc == 3 and "internal error (KeyError: 'bug'); what was committed is safe" in err


def test_a_demo_never_writes_beside_a_persons_data(study, capsys):
    before = sorted(p.name for p in study.iterdir())
    rc, _, err = run(capsys, "demo", "--protocol", str(PILOT), "--data", str(study))
    assert rc == 2 and f"--data {study} holds participant P01, not a demo's (a person)" in err, err
    assert sorted(p.name for p in study.iterdir()) == before  # nothing created, nothing started


def test_a_store_missing_a_table_or_holding_a_bad_row_is_damaged_never_repaired(study, capsys, tmp_path):
    d = tmp_path / "data"
    shutil.copytree(study, d)
    for pid, sql in (
        ("P02", "DROP TABLE trials"),
        ("P03", "DROP TABLE ticks"),
        ("P04", "INSERT INTO answers VALUES ('quick', 1, 'safe', 'red', 'not json{', 0.0)"),
    ):
        con = sqlite3.connect(d / pid / "store.sqlite")
        with con:
            con.execute(sql)
        con.close()
    rc, out, err = run(capsys, "run", "P02", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(d))
    assert rc == 2 and f"{d / 'P02' / 'store.sqlite'}: not a readable store (its table trials missing)" in err
    rc, out, err = run(capsys, "run", "P03", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(d))
    assert rc == 2 and "(its table ticks missing)" in err
    con = sqlite3.connect(d / "P02" / "store.sqlite")
    assert "trials" not in {r[0] for r in con.execute("SELECT name FROM sqlite_master")}  # not recreated
    con.close()
    rc, out, err = run(capsys, "export", "P04", "--out", str(tmp_path / "x"), "--data", str(d), "--unblind")
    assert rc == 2 and f"{d / 'P04' / 'store.sqlite'}: not a readable store (answer safe:red of quick" in err
    assert "is not JSON" in err
    rc, out, err = run(capsys, "participant", "list", "--data", str(d))
    assert rc == 1 and "P01            0 pilot" in out  # the others skipped, each named
    for pid in ("P02", "P03", "P04"):
        assert f"skipped {pid}: {d / pid / 'store.sqlite'}" in err, err


@pytest.mark.parametrize("key", ["plan", "protocol", "participant"])
def test_a_store_missing_a_record_is_named_by_plan_and_analyze(study, capsys, tmp_path, key):
    d = tmp_path / "data"
    shutil.copytree(study, d)
    con = sqlite3.connect(d / "P02" / "store.sqlite")
    with con:
        con.execute("DELETE FROM meta WHERE key = ?", (key,))
    con.close()
    rc, _, err = run(capsys, "plan", "P02", "--data", str(d))
    assert rc == 2 and f"{d / 'P02' / 'store.sqlite'}: not a readable store (it" in err and "internal" not in err
    _, _, err = run(capsys, "analyze", str(d), "--out", str(tmp_path / "report"))
    assert "skipped P02" in err and "internal" not in err
