"""Every use of viser's private API, in one place: what the views need and viser 1.1.1
(installed beside websockets 16.1.1) offers no public way to do. Each one is checked by
tests/view/test_viser_shim.py, which names what moved when a new viser changes it:

- ``ClientHandle._websock_connection``: one page's connection, to queue a message to it alone;
- ``viser._messages.RunJavascriptMessage(source=...)``: a script the page runs (web/participant.js);
- viser starts its server through ``websockets.asyncio.server.serve(..., process_request=...)``:
  wrapped while it starts, so that the pages' guard (view/server.py) sees every request first,
  and so that a connection that never sends its request is dropped after ``OPEN_TIMEOUT``.

The page has one more, in web/participant.js: ``window.__viserMutable`` (three.js's camera and
scene), which the browser tests check.
"""

from __future__ import annotations

import dataclasses
import inspect
import threading
from collections.abc import Callable

import viser
import websockets.asyncio.server as ws_server
from viser import _messages
from websockets.http11 import Request

VISER = "1.1.1"  # the version these hooks were written against (pyproject.toml keeps viser <1.2)
_serve_lock = threading.Lock()  # the wrapped serve is a module global: one server starts at a time
# A browser keeps a spare connection open without a request on it; stopping the server waits for
# every connection's opening handshake, and viser waits 6 s before it gives up (websockets' own
# default is 10 s). A request on loopback or a lab's LAN arrives in milliseconds.
OPEN_TIMEOUT = 2.0  # [s]


def run_js(client, source: str) -> None:
    """Run a script in one client's page (sent per client: broadcast ones would pile up in the
    buffer every new page replays)."""
    client._websock_connection.queue_message(_messages.RunJavascriptMessage(source=source))


def gated_server(host: str, port: int, check: Callable) -> viser.ViserServer:
    """A viser server whose requests pass ``check(connection, request)`` first: a refusal (any
    answer but a websockets ``Request``) is sent as it is, a request is handed on to viser's own
    ``process_request``. RuntimeError if viser no longer starts its server through the hook."""
    with _serve_lock:
        serve = ws_server.serve
        called = []

        def guarded(*args, process_request=None, **kw):
            def both(connection, request):
                answer = check(connection, request)
                if not isinstance(answer, Request):
                    return answer  # a refusal
                return process_request(connection, answer) if process_request else None

            called.append(True)
            return serve(*args, process_request=both, **{"open_timeout": OPEN_TIMEOUT, **kw})

        ws_server.serve = guarded  # type: ignore[misc, assignment]  # the hook itself
        try:
            server = viser.ViserServer(host=host, port=port, verbose=False)
        finally:
            ws_server.serve = serve  # type: ignore[misc]
    if not called:
        server.stop()
        raise RuntimeError(
            "viser no longer starts its server through websockets.asyncio.server.serve: the pages' guard cannot hold"
        )
    return server


def problems() -> list[str]:
    """What of the hooks above the installed viser no longer has, each said plainly (none: all hold)."""
    found = []
    message = getattr(_messages, "RunJavascriptMessage", None)
    if message is None:
        found.append("viser._messages.RunJavascriptMessage is gone: run_js cannot send a page its script")
    elif not dataclasses.is_dataclass(message) or [f.name for f in dataclasses.fields(message)] != ["source"]:
        fields = [f.name for f in dataclasses.fields(message)] if dataclasses.is_dataclass(message) else "none"
        found.append(f"viser._messages.RunJavascriptMessage's fields are {fields}, not ['source']: run_js builds it so")
    if "self._websock_connection" not in inspect.getsource(viser.ClientHandle.__init__):
        found.append("viser.ClientHandle keeps its connection no longer in _websock_connection, where run_js looks")
    if not callable(getattr(getattr(viser.infra, "WebsockClientConnection", None), "queue_message", None)):
        found.append("viser.infra.WebsockClientConnection has no queue_message: run_js queues its script with it")
    started = inspect.getsource(viser.infra._infra)
    if "websockets.asyncio.server.serve(" not in started or "process_request=" not in started:
        found.append(
            "viser.infra no longer calls websockets.asyncio.server.serve(..., process_request=...): "
            "gated_server wraps that call to guard the pages"
        )
    installed = getattr(viser, "__version__", "?")
    return [f"{p} (written for viser {VISER}; installed: {installed})" for p in found]
