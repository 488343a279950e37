"""A secure lab's certificates for the tests of tests/lab (made once per session: openssl takes seconds)."""

from pathlib import Path

import pytest

from experiment.cli import main
from experiment.wire.access import Tls
from tests.conftest import Rig


@pytest.fixture(scope="session")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    made = lambda *a: main(["lab-certs", *a]) == 0  # noqa: E731
    assert made("--out", str(d / "lab"))
    assert made("--out", str(d / "lab"), "--role", "stranger")  # the lab's CA, but no role of the lab
    assert made("--out", str(d / "other"), "--role", "session")  # a session certificate of another CA
    return d


def tls(certs: Path, role: str, lab: str = "lab") -> Tls:
    return Tls(str(certs / "lab" / "ca.pem"), str(certs / lab / f"{role}.pem"), str(certs / lab / f"{role}.key"))


def _flags(t: Tls) -> list[str]:
    return ["--tls-ca", t.ca, "--tls-cert", t.cert, "--tls-key", t.key]


def loop_and_participant(rig: Rig, certs: Path, name: str, endpoint: str) -> None:
    """A secure rig's loop node (the hub, at ``endpoint``) and a simulated participant crossing,
    each with its role's certificate, started in ``rig`` (logs loop.log and sim.log)."""
    rig.start("loop", "--listen", endpoint, *_flags(tls(certs, "loop")), "--rig", name, log="loop.log")
    person = ["sim-participant", "--scenario", "crossing", "--connect", endpoint, *_flags(tls(certs, "simulated"))]
    rig.start(*person, "--rig", name, log="sim.log")
