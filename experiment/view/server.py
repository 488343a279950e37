"""What every browser view shares: its viser server on the given host, announced ready on the
bus only once its page answers, and its frames at a fixed rate until it is stopped."""

from __future__ import annotations

import math
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable

from ..lab.runtime import MonotonicClock
from ..wire import bus

CATCH_UP = 0.5  # [s] behind its deadlines (a stalled machine), a view starts its frames anew


def page_url(host: str, port: int) -> str:
    """The address a browser on this machine opens (a wildcard host is reached on loopback)."""
    shown = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "[::1]"}.get(host, host)
    return f"http://{shown}:{port}"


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
    ``host:port``, ``ready/<node>`` announced once it answers, then a frame every 1/``rate`` s."""
    import viser

    stop = stop or threading.Event()
    with bus.session(endpoints, wait=math.inf, say=say) as s:
        server = viser.ViserServer(host=host, port=port, verbose=False)
        try:
            view = make_view(server, s)
            if on_ready is not None:
                on_ready(view)
            url = page_url(host, server.get_port())
            wait_page(url)
            ready = bus.announce(s, bus.Keys(rig), node)
            say(describe(url))
            clock, dt = MonotonicClock(), 1.0 / rate
            t0, k = clock.now(), 0
            while not stop.is_set():
                k += 1
                clock.sleep_until(t0 + k * dt)
                now = clock.now()
                if now - (t0 + k * dt) > CATCH_UP:
                    t0, k = now, 0
                view.frame(now)
            ready.undeclare()
            view.close()
        except KeyboardInterrupt:
            pass
        finally:
            server.stop()
