"""A view says its address, and announces itself ready on the bus, only once its page answers."""

import urllib.request

from experiment.view.monitor import run_monitor_view
from experiment.view.server import page_url
from experiment.wire import bus

from .conftest import running, wait_for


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
        assert answered == [(f"http://127.0.0.1:{port}", 200)]
        wait_for(lambda: ("view-monitor", True) in bus.ready_changes(ready), what="the monitor's readiness")
    assert page_url("0.0.0.0", 8080) == "http://127.0.0.1:8080" and page_url("::", 1) == "http://[::1]:1"
