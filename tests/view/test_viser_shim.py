"""viser's private API, as the views use it (experiment/view/viser_shim.py): each hook is
still where the installed viser keeps it, and a moved one is named plainly. No browser."""

import dataclasses
import urllib.error
import urllib.request
from unittest import mock

import pytest
import viser
from viser import _messages

from experiment.view import viser_shim
from experiment.view.viser_shim import gated_server, problems, run_js
from experiment.wire import bus


def test_the_installed_viser_still_has_every_private_hook_the_views_use():
    assert problems() == []


def test_a_script_goes_to_one_clients_connection_and_every_request_passes_the_check_first():
    seen = []

    def check(connection, request):
        seen.append(request.path)
        return connection.respond(403, "refused by the check\n")

    server = gated_server("127.0.0.1", bus.free_port(), check)
    try:
        with pytest.raises(urllib.error.HTTPError, match="403"):
            urllib.request.urlopen(f"http://127.0.0.1:{server.get_port()}/a/path", timeout=5.0)
        assert seen == ["/a/path"]
        conn = mock.MagicMock(client_id=12345)
        client = viser.ClientHandle(conn, server)  # as viser makes one when a page connects
        conn.reset_mock()
        run_js(client, "window.x = 1")
        (call,) = conn.queue_message.call_args_list
        assert call.args == (_messages.RunJavascriptMessage(source="window.x = 1"),)
    finally:
        server.stop()


def test_a_moved_hook_is_named(monkeypatch):
    monkeypatch.delattr(_messages, "RunJavascriptMessage")
    assert any("RunJavascriptMessage is gone" in p and "viser 1.1.1" in p for p in problems())

    @dataclasses.dataclass
    class Renamed:
        code: str

    monkeypatch.setattr(_messages, "RunJavascriptMessage", Renamed, raising=False)
    assert any("fields are ['code'], not ['source']" in p for p in problems())
    monkeypatch.setattr(viser_shim.inspect, "getsource", lambda obj: "")
    said = " ".join(problems())
    assert "_websock_connection" in said and "websockets.asyncio.server.serve" in said


def test_a_server_started_without_the_serve_hook_is_refused(monkeypatch):
    class Unhooked:  # a viser that opens its socket some other way
        def __init__(self, **kw):
            self.stopped = False

        def stop(self):
            self.stopped = True

    monkeypatch.setattr(viser, "ViserServer", Unhooked)
    with pytest.raises(RuntimeError, match=r"no longer starts its server through websockets\.asyncio\.server\.serve"):
        gated_server("127.0.0.1", 1, lambda connection, request: request)


def test_a_connection_that_never_sends_its_request_does_not_hold_the_server_open():
    """As a browser's spare connection: viser's stop() waited 6 s for it before the shim's open_timeout."""
    import socket
    import time

    server = gated_server("127.0.0.1", bus.free_port(), lambda connection, request: request)
    idle = socket.create_connection(("127.0.0.1", server.get_port()))
    try:
        time.sleep(0.2)  # accepted: its opening handshake waits for a request
        t0 = time.monotonic()
        server.stop()
        took = time.monotonic() - t0
    finally:
        idle.close()
    assert took < viser_shim.OPEN_TIMEOUT + 1.0, took
