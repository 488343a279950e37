import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
EXPERIMENT = [sys.executable, "-m", "experiment"]  # the command as a user runs it from the checkout


def checkout_env() -> dict[str, str]:
    """The environment of an ``experiment`` process started by a test: this checkout first."""
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def run_cli(*args: str, check: bool = True, timeout: float = 600):
    """Run ``python -m experiment ARGS`` in a fresh interpreter, as a user would."""
    import subprocess

    p = subprocess.run(
        [*EXPERIMENT, *args], capture_output=True, text=True, env=checkout_env(), cwd=ROOT, timeout=timeout
    )
    if check and p.returncode != 0:
        raise AssertionError(f"exit {p.returncode}\nstdout:\n{p.stdout}\nstderr:\n{p.stderr}")
    return p


@pytest.fixture
def cli():
    return run_cli


def run_main(*args: object, check: bool = True, timeout: float | None = None) -> subprocess.CompletedProcess:
    """``experiment ARGS`` answered by ``experiment.cli.main`` in this process: its exit code
    (argparse's ``SystemExit`` too) and what it printed, as :func:`run_cli`'s CompletedProcess
    gives them, from the checkout's root, without a second of interpreter start-up. The signal
    handlers ``main`` installs (SIGINT, SIGTERM) and the cwd are restored. ``timeout`` is
    accepted for :func:`run_cli`'s callers and not enforced.

    For a command's exit code and output on bad input, help or a short headless job. A test
    about the process — signals, kill -9, exit on a crash, start-up, a real-time session,
    anything that spawns nodes — keeps :func:`run_cli`, and each command family keeps one test
    that runs the real ``python -m experiment``: participant new/list, run, export (test_session's
    whole Varga session), plan (test_session's blinding), exclude and a damaged store's listing
    (badinput/test_commands' read-only media and fresh interpreter), analyze (test_report's
    sessions, each its own process, and the analysis), metrics and show (test_timeline's
    many-trial refusal and PNG), replay (test_replay's headless session), power (test_power's
    reproducibility), simulate-study (test_virtual's study the analysis reads), tune and demo (test_tuning's
    tuned file), bench (test_bench_cli's loop and bus benchmarks), loop, trial and the live
    sessions (the :class:`Rig` and :class:`Running` tests)."""
    import io

    from experiment.cli import main

    argv = [str(a) for a in args]
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    cwd, out, err = os.getcwd(), io.StringIO(), io.StringIO()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(argv)
            except SystemExit as e:  # argparse's answer to a bad flag or --help
                rc = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
                if not isinstance(e.code, int | None):
                    print(e.code, file=sys.stderr)
    finally:
        os.chdir(cwd)
        for s, h in handlers.items():
            if h is not None:
                signal.signal(s, h)
    p = subprocess.CompletedProcess(["experiment", *argv], rc, out.getvalue(), err.getvalue())
    if check and p.returncode != 0:
        raise AssertionError(f"exit {p.returncode}\nstdout:\n{p.stdout}\nstderr:\n{p.stderr}")
    return p


@pytest.fixture
def cli_inprocess():
    """:func:`run_main`: ``experiment ARGS`` in this process."""
    return run_main


@pytest.fixture
def witness():
    """A witness of machine pauses for the test's length: real-time tests hold the loop to
    zero deadline misses of its own, and forgive only those inside a pause of the (virtual)
    machine or of one of its CPUs (experiment/lab/witness.py)."""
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


def short_pilot() -> str:
    """The pilot protocol with 45 m trials (9 s, not 14 s) that time out after 25 s."""
    text = (ROOT / "protocols" / "pilot.yaml").read_text()
    assert "\ntiming:" not in text and "\ngeometry:" not in text, "the pilot sets these now: change this too"
    return text + "timing: {timeout: 25}\ngeometry: {veh_start: 45.0}\n"


def tiny_protocol(tmp_path) -> Path:
    """The pilot's first scenario only, with 45 m trials: a live session in seconds."""
    text = short_pilot()
    (tmp_path / "tiny.yaml").write_text(
        text.replace("scenarios: [crossing, delayed_remaining]", "scenarios: [crossing]")
    )
    return tmp_path / "tiny.yaml"


class Rig:
    """The processes of one test, ``experiment ARGS`` each, started as a user would (from the
    checkout), each writing to its log in ``tmp``. :meth:`stop` ends them as Ctrl-C would and
    kills one that does not end; the ``rig`` fixture stops them however the test ends."""

    def __init__(self, tmp: Path):
        self.tmp, self.procs = tmp, []
        self._hung: set[int] = set()

    def start(self, *args: str, log: str | None = None) -> subprocess.Popen:
        """``experiment ARGS``, writing to ``log`` in ``tmp`` (by default ``<command>-<n>.log``). SIGINT
        is reset to its default: a shell's background job starts its children with SIGINT ignored,
        and the node would not hear the Ctrl-C of :meth:`stop`."""
        with open(self.tmp / (log or f"{args[0]}-{len(self.procs)}.log"), "w") as out:
            p = subprocess.Popen(
                [*EXPERIMENT, *args],
                cwd=ROOT,
                env=checkout_env(),
                stdout=out,
                stderr=subprocess.STDOUT,
                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
            )
        self.procs.append(p)
        return p

    def stop(self, grace: float = 15.0, last_first: bool = True) -> list:
        """SIGINT to each process still running, the last started first (or, ``last_first=False``,
        in the order started); their exit codes in the order they were started, "hung" for one
        killed after ``grace`` seconds. Again: the same."""
        for p in reversed(self.procs) if last_first else self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in self.procs:
            try:
                p.wait(grace)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
                self._hung.add(p.pid)
        return ["hung" if p.pid in self._hung else p.returncode for p in self.procs]

    def logs(self) -> str:
        return "\n".join(f"--- {f.name}\n{f.read_text()}" for f in sorted(self.tmp.glob("*.log")))


@pytest.fixture
def rig(tmp_path):
    """A :class:`Rig`, stopped at the test's end, passed or failed."""
    r = Rig(tmp_path)
    try:
        yield r
    finally:
        r.stop()


class Running:
    """``experiment ARGS`` with its terminal in a pipe, everything it prints kept as it comes."""

    def __init__(self, *args: str):
        self.p = subprocess.Popen(
            [*EXPERIMENT, *args],
            cwd=ROOT,
            env=checkout_env(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        # by character: a prompt ends without a newline
        threading.Thread(target=lambda: self.lines.extend(iter(lambda: self.p.stdout.read(1), "")), daemon=True).start()

    def text(self) -> str:
        return "".join(self.lines)

    def wait_for(self, what: str, timeout: float = 120.0, count: int = 1) -> None:
        deadline = time.monotonic() + timeout
        while self.text().count(what) < count:
            assert self.p.poll() is None or self.text().count(what) >= count, f"ended; printed:\n{self.text()}"
            assert time.monotonic() < deadline, f"no {what!r} after {timeout} s; printed:\n{self.text()}"
            time.sleep(0.05)

    def type(self, line: str) -> None:
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def children(self) -> list[int]:
        """The pids whose parent this process is."""
        out = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == self.p.pid:
                out.append(int(stat.parent.name))
        return out


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def heard_nonce(session, keys, item: str, timeout: float = 5.0) -> str:
    """The nonce of questionnaire item ``item`` (its key, e.g. safe:red) as the participant's
    page hears it: an answer must carry it (the session republishes the item every second)."""
    import time

    from experiment.wire import bus
    from experiment.wire.messages import decode_json

    sub = session.declare_subscriber(keys.session_questionnaire, bus.fifo(64))
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            while (s := sub.try_recv()) is not None:
                msg = decode_json(s.payload.to_bytes())
                if (msg.get("item") or {}).get("key") == item:
                    return msg["nonce"]
            time.sleep(0.02)
    finally:
        sub.undeclare()
    raise AssertionError(f"no questionnaire item {item} heard in {timeout} s")


# -- The machine to itself for tests that measure time ------------------------------------------
# Under xdist (pyproject's addopts) three tests run at once on two cores. A test that asserts
# deadlines or arrival times needs a quiet machine, as a lab PC running a session has: it takes
# the room exclusively, every other test shares it. A turnstile in front of the room gives the
# exclusive test priority: once it waits, no new shared test enters, and it runs as soon as the
# running ones end. A worker whose next test needs the machine too keeps it: each hand-over
# costs the wait for the other workers' running tests.


def _needs_the_machine(item) -> bool:
    return item.get_closest_marker("realtime") is not None or "witness" in getattr(item, "fixturenames", ())


def _locks(config) -> Path | None:
    """This run's lock files (one directory per xdist run), or None when nothing runs beside."""
    run = getattr(config, "workerinput", {}).get("testrunuid")
    if run is None:
        return None
    locks = Path(tempfile.gettempdir()) / f"hil-tests-{run}"
    locks.mkdir(exist_ok=True)
    return locks


_kept: list = []  # the turnstile and the room, held exclusively from one realtime test into the next


@contextlib.contextmanager
def _machine_share(item, nextitem):
    locks = _locks(item.config)
    if locks is None:
        yield
        return
    exclusive = _needs_the_machine(item)
    if not _kept:
        turnstile, room = open(locks / "turnstile", "a+"), open(locks / "room", "a+")
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        if exclusive:
            fcntl.flock(room, fcntl.LOCK_EX)  # the turnstile stays closed behind it until it is done
        else:
            fcntl.flock(turnstile, fcntl.LOCK_UN)
            fcntl.flock(room, fcntl.LOCK_SH)
        _kept.extend((turnstile, room))
    try:
        yield
    finally:
        if not (exclusive and nextitem is not None and _needs_the_machine(nextitem)):
            for f in reversed(_kept):  # the room, then the turnstile
                fcntl.flock(f, fcntl.LOCK_UN)
                f.close()
            _kept.clear()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    with _machine_share(item, nextitem):
        return (yield)


@pytest.fixture
def default_endpoint(request):
    """The rig's default endpoint (tcp/127.0.0.1:7447), which only one test at a time may listen on."""
    locks = _locks(request.config)
    if locks is None:
        yield
        return
    with open(locks / "default-endpoint", "a+") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


# The tests that need the machine. One that takes the witness is marked realtime here, before `-m`
# selects. Each runs once more if it fails: misses inside a pause of the host are forgiven (the
# witness), but this VM's host also slows a vCPU without stopping it, seen once in ~5 clean runs of
# the suite (6 misses of 12-31 ms in 0.6 s, the witness quiet); a regression of the loop fails both
# runs, and the rerun shows as an R in the report. They run first, one after another on one worker:
# scattered, each waited for whatever long test another worker was in (up to the demo's 55 s).
@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        if _needs_the_machine(item):
            if item.get_closest_marker("realtime") is None:
                item.add_marker(pytest.mark.realtime)
            item.add_marker(pytest.mark.flaky(reruns=int(os.environ.get("HIL_RERUNS", "1"))))
    items.sort(key=lambda item: not _needs_the_machine(item))  # stable: each part in its files' order
