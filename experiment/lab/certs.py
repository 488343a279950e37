"""``experiment lab-certs``: a lab's certificate authority and one certificate per role,
made with the ``openssl`` command (docs/WIRE.md, a secure lab).

Each certificate's common name is its role, which the hub's access control reads. Only
the hub's certificate (the loop's, unless ``--hub`` names another role) may serve TLS
and names the hosts the hub is reached at: a node that holds another role's key — the
participant's machine holds the view's — cannot pose as the hub to the session and
read its start requests. Existing files are kept: running it again with a new
``--role`` adds that role's certificate, signed by the same CA.
"""

from __future__ import annotations

import ipaddress
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from ..core.params import ConfigError

ROLE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
CURVE = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes"]


def _openssl() -> str:
    found = shutil.which("openssl")
    if found is None:
        raise ConfigError("lab-certs needs the openssl command (Debian: apt install openssl)")
    return found


def _run(args: list[str]) -> None:
    done = subprocess.run(args, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"openssl failed: {done.stderr.strip().splitlines()[-1:]}")


def _san(hosts: Sequence[str]) -> str:
    names = []
    for h in ("localhost", "127.0.0.1", *hosts):
        try:
            names.append(f"IP:{ipaddress.ip_address(h)}")
        except ValueError:
            names.append(f"DNS:{h}")
    return ",".join(dict.fromkeys(names))


def make_certs(
    out: Path,
    roles: Sequence[str],
    hosts: Sequence[str] = (),
    days: int = 825,
    hubs: Sequence[str] = ("loop",),
    say: Callable[[str], None] = print,
) -> list[Path]:
    """The CA (``ca.pem``, ``ca.key``) and ``<role>.pem`` / ``<role>.key`` for each role in ``out``;
    the ``hubs`` roles' certificates also serve TLS at ``hosts`` (and localhost)."""
    for role in (*roles, *hubs):
        if not ROLE.match(role):
            raise ConfigError(f"--role {role!r} is not allowed: 1-64 letters, digits, '-' or '_'")
    openssl, out = _openssl(), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    umask = os.umask(0o077)  # private keys are never readable by others, not even for a moment
    try:
        return _make(openssl, out, roles, hosts, days, hubs, say)
    finally:
        os.umask(umask)


def _extensions(hub: bool, hosts: Sequence[str]) -> str:
    lines = ["basicConstraints=CA:FALSE", "keyUsage=critical,digitalSignature"]
    if hub:
        return "\n".join([*lines, "extendedKeyUsage=serverAuth,clientAuth", f"subjectAltName={_san(hosts)}"])
    return "\n".join([*lines, "extendedKeyUsage=clientAuth"])  # a client only: TLS refuses it as a server


def _make(
    openssl: str,
    out: Path,
    roles: Sequence[str],
    hosts: Sequence[str],
    days: int,
    hubs: Sequence[str],
    say: Callable[[str], None],
) -> list[Path]:
    ca, ca_key = out / "ca.pem", out / "ca.key"
    made = []
    if not ca.exists():
        ca_ext = ["-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign,cRLSign"]
        files = ["-keyout", str(ca_key), "-out", str(ca), "-days", str(days)]
        _run([openssl, "req", "-x509", *CURVE, *files, "-subj", "/CN=hil-experiment lab CA", *ca_ext])
        made.append(ca)
        say(f"made the lab's CA: {ca} (keep {ca_key} off the lab's machines)")
    for role in roles:
        cert, key = out / f"{role}.pem", out / f"{role}.key"
        if cert.exists():
            say(f"kept {cert}")
            continue
        with tempfile.TemporaryDirectory() as tmp:
            csr, extfile = Path(tmp, "req.csr"), Path(tmp, "ext.cnf")
            extfile.write_text(_extensions(role in hubs, hosts) + "\n")
            _run([openssl, "req", *CURVE, "-keyout", str(key), "-out", str(csr), "-subj", f"/CN={role}"])
            signer = ["-CA", str(ca), "-CAkey", str(ca_key), "-CAcreateserial", "-days", str(days)]
            _run([openssl, "x509", "-req", "-in", str(csr), *signer, "-out", str(cert), "-extfile", str(extfile)])
        made.append(cert)
        say(f"made {cert} and {key} (role '{role}'{', the hub' if role in hubs else ''})")
    return made
