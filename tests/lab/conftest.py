"""A secure lab's certificates for the tests of tests/lab (made once per session: openssl takes seconds)."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from experiment.wire.access import Tls

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="session")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    run = lambda *a: subprocess.run([sys.executable, "-m", "experiment", *a], cwd=ROOT, env=ENV, check=True)  # noqa: E731
    run("lab-certs", "--out", str(d / "lab"))
    run("lab-certs", "--out", str(d / "lab"), "--role", "stranger")  # the lab's CA, but no role of the lab
    run("lab-certs", "--out", str(d / "other"), "--role", "session")  # a session certificate of another CA
    return d


def tls(certs: Path, role: str, lab: str = "lab") -> Tls:
    return Tls(str(certs / "lab" / "ca.pem"), str(certs / lab / f"{role}.pem"), str(certs / lab / f"{role}.key"))


def _flags(t: Tls) -> list[str]:
    return ["--tls-ca", t.ca, "--tls-cert", t.cert, "--tls-key", t.key]


def _node(args: list[str], log: Path) -> subprocess.Popen:
    """A node in its own process. SIGINT is reset to its default: a shell's background job
    starts its children with SIGINT ignored, and the node would not hear the Ctrl-C below."""
    return subprocess.Popen(
        [sys.executable, "-m", "experiment", *args],
        cwd=ROOT,
        env=ENV,
        stdout=open(log, "w"),
        stderr=subprocess.STDOUT,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _stop(procs: list[subprocess.Popen]) -> list[int]:
    """Ctrl-C to each node, and their exit codes; a node that does not end is killed, never left behind."""
    for p in reversed(procs):
        p.send_signal(signal.SIGINT)
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(15))
        except subprocess.TimeoutExpired:
            p.kill()
            codes.append(p.wait())
    return codes


def loop_and_participant(certs: Path, tmp_path: Path, rig: str, endpoint: str) -> list[subprocess.Popen]:
    """A secure rig's loop node (the hub, at ``endpoint``) and a simulated participant crossing,
    each with its role's certificate; stop them with :func:`_stop`."""
    spawn = lambda args, log: _node([*args, "--rig", rig], tmp_path / log)  # noqa: E731
    return [
        spawn(["loop", "--listen", endpoint, *_flags(tls(certs, "loop"))], "loop.log"),
        spawn(
            ["sim-participant", "--scenario", "crossing", "--connect", endpoint, *_flags(tls(certs, "simulated"))],
            "sim.log",
        ),
    ]
