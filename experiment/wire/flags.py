"""The command-line flags of the wire (endpoints, TLS, the rig's name, real-time scheduling)
and the argparse types every command's numbers and host names go through: one place says what is allowed."""

from __future__ import annotations

import argparse
import ipaddress
import math
import re
import socket
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from .messages import RIG_PATTERN

_T = TypeVar("_T")


def flag_type(parse: Callable[[str], _T | None], ok: Callable[[_T], object], expected: str) -> Callable[[str], _T]:
    """An argparse type: ``parse(text)`` where ``ok`` accepts it, else an error saying what is expected."""

    def convert(text: str) -> _T:
        try:
            value = parse(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed; expected {expected}")
        return value

    return convert


def count(lowest: int) -> Callable[[str], int]:
    return flag_type(int, lambda n: n >= lowest, f"a whole number >= {lowest}")


seconds = flag_type(float, lambda x: math.isfinite(x) and x > 0, "a positive number of seconds")
answer_delay = flag_type(float, lambda x: 0 <= x <= 60, "0-60 seconds")
port = flag_type(int, lambda n: 0 < n < 65536, "a TCP port, 1-65535")
playback_speed = flag_type(float, lambda x: 0.25 <= x <= 4.0, "a playback speed from 0.25 to 4")
trial_time = flag_type(float, lambda x: math.isfinite(x) and x >= 0, "a trial time >= 0 s")
rig_name = flag_type(str, RIG_PATTERN.match, "1-32 letters, digits, '_' or '-' (one chunk of the keys hil/<rig>/...)")

_DNS = re.compile(
    r"^(?=.{1,253}$)([A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$"
)


def _host_name(text: str) -> str | None:
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        return text if _DNS.match(text) else None


host_name = flag_type(_host_name, bool, "a DNS name (letters, digits, '-' and dots) or an IP address")


def _directory(text: str) -> str | None:
    """``text`` if it is a directory, or one that can be made (no file where a directory of its path would be)."""
    path = Path(text).expanduser()
    for p in (path, *path.parents):
        if p.exists():
            return text if p.is_dir() else None
    return text


data_dir = flag_type(_directory, bool, "a directory, or a path where one can be made (no file on its way)")


LOOPBACK = frozenset({"127.0.0.1", "localhost", "::1"})
TOKEN_ENV = "HIL_VIEW_TOKEN"  # a browser view's page token, given by whoever starts the view


def page_token() -> str:
    """A new token for a browser view's page (its address carries it: view/server.py)."""
    import secrets

    return secrets.token_urlsafe(18)


def page_url(host: str, port: int, token: str = "") -> str:
    """The address a browser on this machine opens (a wildcard host is reached on loopback)."""
    shown = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "[::1]"}.get(host, host)
    return f"http://{shown}:{port}" + (f"/{token}/" if token else "")


def page_host(host: str, insecure: bool, what: str) -> bool:
    """Whether the browser pages are served beyond this machine (said on stderr); refused
    without ``--insecure``: they are plain HTTP, as plain TCP is on the bus."""
    import sys

    from ..core.params import ConfigError

    if host in LOOPBACK:
        return False
    if not insecure:
        raise ConfigError(
            f"--host {host}: the {what} would be plain HTTP beyond this machine; serve it on 127.0.0.1 "
            "behind a TLS reverse proxy (README: the pages on another machine), or add --insecure"
        )
    print(f"warning: the {what} listens on {host}: reachable from other machines on this network", file=sys.stderr)
    return True


def free_port_from(port: int, host: str) -> int:
    """``port`` if nothing listens there, else the next free one (viser would silently move on,
    and the printed address would be wrong)."""
    for p in range(port, port + 100):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            try:
                sock.bind((host if host not in ("0.0.0.0", "") else "127.0.0.1", p))
                return p
            except OSError:
                continue
    raise OSError(f"no free port in {port}..{port + 99} on {host}")


def add_realtime_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-realtime", action="store_true", help="do not ask for real-time (SCHED_FIFO) scheduling")


def add_bus_flags(p: argparse.ArgumentParser, hub: bool) -> None:
    p.add_argument("--rig", default="lab", type=rig_name, help="rig name in the keys hil/<rig>/... (default lab)")
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint to listen on" + (" (default tcp/127.0.0.1:7447)" if hub else ""),
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to" + ("" if hub else " (default tcp/127.0.0.1:7447)"),
    )
    p.add_argument(
        "--mode", choices=("peer", "client", "router"), help=f"Zenoh mode (default {'peer' if hub else 'client'})"
    )
    p.add_argument("--lab", metavar="FILE", help="lab file (YAML): this machine's TLS files and the lab's roles")
    p.add_argument("--tls-ca", metavar="FILE", help="the lab's CA certificate (mutual TLS; see experiment lab-certs)")
    p.add_argument("--tls-cert", metavar="FILE", help="this node's certificate (its common name is its role)")
    p.add_argument("--tls-key", metavar="FILE", help="this node's private key")
    p.add_argument(
        "--insecure", action="store_true", help="allow plain TCP beyond loopback (anyone there can start trials)"
    )
