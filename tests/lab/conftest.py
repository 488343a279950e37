"""A secure lab's certificates for the tests of tests/lab (made once per session: openssl takes seconds)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiment.wire.access import Tls

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = lambda *a: subprocess.run([sys.executable, "-m", "experiment", *a], cwd=ROOT, env=env, check=True)  # noqa: E731
    run("lab-certs", "--out", str(d / "lab"))
    run("lab-certs", "--out", str(d / "lab"), "--role", "stranger")  # the lab's CA, but no role of the lab
    run("lab-certs", "--out", str(d / "other"), "--role", "session")  # a session certificate of another CA
    return d


def tls(certs: Path, role: str, lab: str = "lab") -> Tls:
    return Tls(str(certs / "lab" / "ca.pem"), str(certs / lab / f"{role}.pem"), str(certs / lab / f"{role}.key"))
