"""What every browser view shares: its viser server on the given host, behind the page's
token and an Origin check, announced ready on the bus only once its page answers, and its
frames at a fixed rate until it is stopped.

A page's address carries its token as its path (``http://127.0.0.1:8081/<token>/``, as
Jupyter's carries one): viser's client opens its websocket on the page's own path, so the
token reaches the websocket too. Without it, or from a page of another origin (a site open
in the same browser), the server answers 403 and no websocket opens — the pages' buttons
and answers are the experimenter's and the participant's alone.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable

from ..core.params import ConfigError
from ..lab.clock import Runner
from ..wire import bus
from ..wire.flags import LOOPBACK, TOKEN_ENV, page_token, page_url

TOKEN = re.compile(r"^[A-Za-z0-9_-]{16,64}$")


def view_token() -> str:
    """The token of this view's page: ``HIL_VIEW_TOKEN`` when set (the session that starts the
    view prints the address), else a new one (printed in the view's address)."""
    token = os.environ.get(TOKEN_ENV) or page_token()
    if not TOKEN.match(token):
        raise ConfigError(f"{TOKEN_ENV}: not a page token; expected 16 to 64 letters, digits, '-' or '_'")
    return token


def gate(token: str, host: str):
    """websockets' ``process_request`` before viser's: the page and its websocket only under
    ``/<token>``, only from a page of the same origin, and only for a Host this view serves
    (a rebound DNS name is refused); the path is handed on without the token."""
    hosts = None if host in ("0.0.0.0", "", "::") else LOOPBACK | {host}

    def check(connection, request):
        path, _, query = request.path.partition("?")
        if path != f"/{token}" and not path.startswith(f"/{token}/"):
            return connection.respond(403, "This page needs the address its view printed (with its token).\n")
        netloc = request.headers.get("Host", "")
        if hosts is not None and urllib.parse.urlsplit(f"//{netloc}").hostname not in hosts:
            return connection.respond(403, f"Host {netloc!r} is not this view's.\n")
        origin = request.headers.get("Origin")
        if origin is not None and urllib.parse.urlsplit(origin).netloc != netloc:
            return connection.respond(403, f"Origin {origin!r} may not open this page's websocket.\n")
        rest = path[len(token) + 1 :] or "/"
        return dataclasses.replace(request, path=rest + (f"?{query}" if query else ""))

    return check


def guarded_server(host: str, port: int, token: str):
    """A viser server whose requests pass :func:`gate` first. viser 1.1.1 has no hook for it:
    the one it has is wrapped in view/viser_shim.py (tests/view/test_viser_shim.py fails if
    viser stops calling it)."""
    from .viser_shim import gated_server

    return gated_server(host, port, gate(token, host))


def wait_page(url: str, timeout: float = 30.0) -> None:
    """Until ``url`` answers (a printed address must open at once); ConnectionError if it never does."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=1.0):
                return
        except (urllib.error.URLError, OSError) as e:
            if time.monotonic() > deadline:
                raise ConnectionError(f"{url} does not answer after {timeout:g} s: {e}") from e
            time.sleep(0.05)


def serve_view(
    make_view: Callable,
    node: str,
    rig: str,
    endpoints: bus.Endpoints,
    host: str,
    port: int,
    rate: float,
    describe: Callable[[str], str],
    say=print,
    stop: threading.Event | None = None,
    on_ready=None,
) -> None:
    """Serve ``make_view(server, session)`` until interrupted (or ``stop`` is set): the page on
    ``host:port`` under its token, ``ready/<node>`` announced once it answers, then a frame
    every 1/``rate`` s."""
    stop = stop or threading.Event()
    token = view_token()
    with bus.session(endpoints, wait=math.inf, say=say) as s:
        server = guarded_server(host, port, token)
        try:
            view = make_view(server, s)
            if on_ready is not None:
                on_ready(view)
            url = page_url(host, server.get_port(), token)
            wait_page(url)
            ready = bus.announce(s, bus.Keys(rig), node)
            say(describe(url))
            frames = Runner(rate)
            frames.stop = stop  # a stalled machine's missed frames are skipped, never drawn in a burst
            frames.run(lambda k, now: view.frame(now))
            ready.undeclare()
            view.close()
        except KeyboardInterrupt:
            pass
        finally:
            server.stop()
