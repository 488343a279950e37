"""Tracker sample to the frame that shows it: a 90 Hz tracker stream over Zenoh into the
participant's view (a process of its own, as in a lab), rendered by a headless Chromium;
each rendered frame logs which sample's eye it drew and when (web/participant.js)."""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..lab.clock import Runner
from ..wire import bus
from ..wire.flags import TOKEN_ENV, page_token, page_url
from ..wire.messages import TrackerMessage, encode_tracker

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
ROOT = Path(__file__).resolve().parents[2]
READY = "window.__hil && window.__hil.configure && window.__hil.frames"  # web/participant.js installed


def bench_view(seconds: float = 20.0, screen: str | None = None, size: tuple[int, int] = (640, 360)) -> dict:
    """Latency [ms] from publishing a tracker sample to the end of the frame drawn with it."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as e:
        raise RuntimeError("bench view drives a browser: pip install -e '.[test]' (Playwright)") from e
    if not Path(CHROMIUM).exists():
        raise RuntimeError(f"bench view needs Debian's Chromium at {CHROMIUM} (apt-get install chromium)")
    rig, ep, port = f"bv{os.getpid()}", f"tcp/127.0.0.1:{bus.free_port()}", bus.free_port()
    profile = tempfile.mkdtemp(prefix="hil-bench-view-")
    view_cmd = [sys.executable, "-m", "experiment", "view", "participant", "--rig", rig, "--connect", ep]
    view_cmd += ["--port", str(port)] + (["--screen", screen] if screen else [])
    with bus.session(bus.Endpoints.hub([ep]), say=lambda m: None) as s:
        log = Path(profile) / "view.log"
        with open(log, "w") as out:
            token = page_token()  # the page's, as a session gives it to the views it starts
            env = {**os.environ, TOKEN_ENV: token}
            view = subprocess.Popen(view_cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, env=env)
        try:
            pub = s.declare_publisher(bus.Keys(rig).tracker("bench"), express=True)
            with sync_playwright() as pw:
                ctx = pw.chromium.launch_persistent_context(
                    profile,
                    executable_path=CHROMIUM,
                    headless=True,
                    args=FLAGS,
                    viewport={"width": size[0], "height": size[1]},
                )
                page = ctx.new_page()
                _open(page, page_url("127.0.0.1", port, token), log)
                bus.wait_matching(pub, 10.0)
                sent = stream(pub, seconds)
                time.sleep(0.5)
                frames = page.evaluate("() => window.__hil.frames")
                ctx.close()
        finally:
            view.send_signal(signal.SIGTERM)
            try:
                view.wait(10)
            except subprocess.TimeoutExpired:
                view.kill()
            shutil.rmtree(profile, ignore_errors=True)
    return {
        **latency(frames, sent, seconds),
        "camera": "wall (head-coupled)" if screen else "monitor",
        "viewport": list(size),
    }


def _open(page, url: str, log: Path) -> None:
    """Until the participant's page is up with web/participant.js installed (the view takes seconds to start)."""
    deadline = time.monotonic() + 60
    while True:
        try:
            page.goto(url, timeout=15000)
            page.wait_for_function(READY, timeout=30000)
            return
        except Exception as e:
            why = str(e).splitlines()[0]
            if time.monotonic() > deadline:
                said = " / ".join(log.read_text().strip().splitlines()[-3:])
                why = f"the participant's page did not come up ({why}); the view said: {said}"
                raise RuntimeError(why) from None
            time.sleep(0.5)


def stream(pub, seconds: float, warm: float = 2.0) -> dict[int, float]:
    """A 90 Hz tracker, walking across the room, on the lab's Runner for ``warm`` (the page
    settles) and then ``seconds`` s: the wall time each measured sample was sent, by its seq."""
    sent: dict[int, float] = {}
    runner = Runner(90.0)
    t0 = runner.clock.now()

    def tick(k: int, now: float) -> None:
        if now - t0 >= seconds + warm:
            runner.stop.set()
            return
        seq = k + 1  # a sample's seq is its deadline's
        y = 0.75 + 1.5 * math.sin(0.7 * seq / 90.0)
        msg = TrackerMessage(seq, now, 0.0, y, 1.0, 1.0, 0.0, 0.0, 0.0)
        wall = time.time()
        pub.put(encode_tracker(msg))
        if now - t0 >= warm:
            sent[seq] = wall

    runner.run(tick)
    return sent


def latency(frames: list, sent: dict[int, float], seconds: float) -> dict:
    """The frames that showed a measured sample: how long after its sending each was drawn."""
    lat = np.array([ms / 1e3 - sent[seq] for seq, ms in frames if seq in sent]) * 1e3
    if lat.size == 0:
        raise RuntimeError("no frame showed a measured sample")
    shown = {seq for seq, _ in frames if seq in sent}
    return {
        "latency_ms": {
            "median": float(np.median(lat)),
            "p95": float(np.percentile(lat, 95)),
            "max": float(lat.max()),
            "n": int(lat.size),
        },
        "frames_per_s": lat.size / seconds,
        "samples": len(sent),
        "samples_shown": len(shown),
    }
