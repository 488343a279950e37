"""A view says its address, and announces itself ready on the bus, only once its page answers;
its page and websocket open only with the page's token, from the page's own origin."""

import urllib.error
import urllib.request

import pytest

from experiment.view.monitor import run_monitor_view
from experiment.view.server import page_url
from experiment.wire import bus

from .conftest import TOKEN, address, running, wait_for


def test_a_views_address_answers_when_it_is_printed_and_it_is_announced_ready(hub):
    s, ep, rig = hub
    ready = bus.readiness(s, bus.Keys(rig))
    answered = []

    def say(message: str) -> None:  # on the view's own thread, the moment it prints the address
        if message.startswith("monitor: http://"):
            url = message.split()[1]
            with urllib.request.urlopen(url, timeout=2.0) as page:
                answered.append((url, page.status))

    port = bus.free_port()
    with running(run_monitor_view, rig=rig, endpoints=bus.Endpoints.node([ep]), host="127.0.0.1", port=port, say=say):
        wait_for(lambda: answered, what="the monitor's address")
        assert answered == [(address(port), 200)]
        wait_for(lambda: ("view-monitor", True) in bus.ready_changes(ready), what="the monitor's readiness")
    assert page_url("0.0.0.0", 8080, "t") == "http://127.0.0.1:8080/t/" and page_url("::", 1) == "http://[::1]:1"


def _status(url: str, headers: dict | None = None) -> int:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=3.0) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def test_the_page_and_its_websocket_need_the_token_and_the_pages_own_origin(hub):
    """A site open in the same browser (Origin evil.example), a client that guessed the port,
    a rebound DNS name: none gets the page or a websocket; with the token, from the page's own
    origin (or a client without an Origin, which no browser page is), the websocket opens and
    viser speaks."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    _, ep, rig = hub
    port = bus.free_port()
    with running(run_monitor_view, rig=rig, endpoints=bus.Endpoints.node([ep]), host="127.0.0.1", port=port):
        base = f"http://127.0.0.1:{port}"
        assert _status(address(port)) == 200
        assert _status(f"{base}/") == _status(f"{base}/index.html") == _status(f"{base}/{TOKEN[:-1]}/") == 403
        assert _status(address(port), {"Host": f"evil.example:{port}"}) == 403  # DNS rebinding
        ws = f"ws://127.0.0.1:{port}"
        proto = ["viser-v1.1.1"]
        for url, origin in (
            (f"{ws}", None),
            (f"{ws}/not-the-token-at-all", None),
            (f"{ws}/{TOKEN}", "http://evil.example"),
            (f"{ws}/{TOKEN}", f"http://localhost:{port}"),  # another origin than the page's Host
        ):
            with pytest.raises(InvalidStatus, match="403"):
                connect(url, origin=origin, subprotocols=proto, open_timeout=3).close()
        for origin in (f"http://127.0.0.1:{port}", None):
            with connect(f"{ws}/{TOKEN}", origin=origin, subprotocols=proto, open_timeout=3) as c:
                assert isinstance(c.recv(timeout=5), bytes)  # viser's first messages


def test_a_page_beyond_loopback_needs_insecure(cli):
    for kind in ("monitor", "participant"):
        r = cli("view", kind, "--host", "0.0.0.0", "--connect", "tcp/127.0.0.1:1", check=False)
        assert r.returncode == 2 and "would be plain HTTP beyond this machine" in r.stderr and "--insecure" in r.stderr
        assert "Traceback" not in r.stderr
    r = cli("demo", "--host", "0.0.0.0", check=False)
    assert r.returncode == 2 and "demo's pages would be plain HTTP" in r.stderr
