"""Browser tests: Debian's Chromium driven by Playwright (never a downloaded browser), small
viewports, every websocket frame a page receives decoded as viser's client decodes it."""

import contextlib
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

import pytest

from experiment.bench.view import CHROMIUM, FLAGS  # Debian's Chromium and the flags every browser here gets
from experiment.wire import bus

VIEWPORT = {"width": 640, "height": 360}
TOKEN = "test-page-token-0123456789"  # the views these tests run in-process serve their pages under it
os.environ["HIL_VIEW_TOKEN"] = TOKEN


def address(port: int) -> str:
    """The address of an in-process view's page, with its token."""
    return f"http://127.0.0.1:{port}/{TOKEN}/"


SHOTS = os.environ.get("HIL_SCREENSHOTS")  # e.g. docs/images: the README's pictures


def need_browser():
    if not Path(CHROMIUM).exists():
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    return pytest.importorskip("playwright.sync_api")


@pytest.fixture
def browser():
    """A fresh headless Chromium; its processes run at a lower priority, as a page should
    beside the loop."""
    pw_api = need_browser()
    profile = tempfile.mkdtemp(prefix="hil-chromium-")
    with pw_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS, viewport=VIEWPORT
        )
        try:
            yield ctx
        finally:
            ctx.close()
    shutil.rmtree(profile, ignore_errors=True)


def decode_frame(payload: bytes) -> list[dict]:
    """viser's wire format: sizes, a zstd-compressed msgpack of messages, raw buffers."""
    import msgspec
    import zstandard

    n = int.from_bytes(payload[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(payload[16 : 16 + n])
    return list(msgspec.msgpack.decode(inner)["messages"])


def strings(obj):
    """Every text inside a decoded message."""
    if isinstance(obj, str):
        yield obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield str(k)
            yield from strings(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from strings(v)


def capture(page) -> list[bytes]:
    """Every websocket frame the page receives, from now on."""
    frames: list[bytes] = []

    def on_ws(ws):
        ws.on("framereceived", lambda payload: frames.append(payload if isinstance(payload, bytes) else b""))

    page.on("websocket", on_ws)
    return frames


@pytest.fixture
def hub():
    """A Zenoh hub on a free loopback port (what the loop node is in a lab), its rig name."""
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    with bus.session(bus.Endpoints.hub([ep]), say=lambda m: None) as s:
        yield s, ep, f"v{os.getpid()}x{time.monotonic_ns() % 100000}"


@contextlib.contextmanager
def running(target, **kw):
    """A view (``run_participant_view`` or ``run_monitor_view``) in a thread; the view object."""
    stop, ready = threading.Event(), []
    t = threading.Thread(target=target, kwargs={**kw, "stop": stop, "on_ready": ready.append}, daemon=True)
    t.start()
    deadline = time.monotonic() + 30
    while not ready and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ready, "the view did not start"
    try:
        yield ready[0]
    finally:
        stop.set()
        t.join(10)


def wait_for(predicate, timeout: float = 20.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def settled_shot(page, name: str, timeout: float = 20.0):
    """A screenshot once the page has stopped changing (two in a row alike): a busy machine
    may still be drawing the street a second after the page opened."""
    import numpy as np

    last, end = shot(page, name), time.monotonic() + timeout
    while time.monotonic() < end:
        time.sleep(0.3)
        now = shot(page, name)
        if np.abs(now - last).mean() < 0.1:
            return now
        last = now
    raise AssertionError(f"{name}: the page kept changing for {timeout} s")


def shot(page, name: str):
    """A screenshot as pixels; also saved for the README when HIL_SCREENSHOTS is set."""
    import io

    import numpy as np
    from PIL import Image

    png = page.screenshot()
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        (Path(SHOTS) / f"{name}.png").write_bytes(png)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
