"""Replay in the browser: a recorded trial played into the participant's view and the
experimenter's monitor, at 0.25×–4×, with pause and seek, for debriefing.

The views are the live ones, unchanged, in processes of their own: they hear the vehicle,
the tracker and the session's state on a private rig on loopback, which this player
publishes from the recorded ticks as the loop node and the session would (of a trial of
several pedestrians, every one of them too: replay_group.py). The monitor shows colors
only, as in a session; nothing here reads the color key.
"""

from __future__ import annotations

import math
import os
import queue
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..core.metrics import metrics_of_ticks
from ..core.params import build
from ..core.scene import Calibration, Geometry, scene_json
from ..core.traffic import road_users_of
from ..lab.children import PARENT_ENV
from ..lab.clock import Runner
from ..wire import bus
from ..wire.flags import LOOPBACK, TOKEN_ENV, page_token, page_url
from ..wire.messages import (
    TrackerMessage,
    VehicleMessage,
    WireError,
    decode_json,
    encode_json,
    encode_tracker,
    encode_vehicle,
    refused,
    trial_number,
    vehicle_message,
)
from .replay_group import EYE_HEIGHT, Group

SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0)  # playback speeds, slowest to fastest
FRAME_RATE = 90.0  # [Hz] frames published: the participant's view draws at the tracker's 90 Hz
STEP = 1.0  # [s] of trial time a '<' or '>' moves
REPUBLISH = 1.0  # [s] the session's state again, for a page that (re)connects
HELP = (
    "controls (type, then Enter): Enter pause/play (or play, pause) · + faster · - slower · > ahead 1 s · < back 1 s · "
    "a number: go to that time [s] · x0.5: that speed · r restart · q quit"
)

if TYPE_CHECKING:  # the recording is handed in by the replay command; the view only reads it
    from ..replay.replay import Recording


@dataclass
class Playback:
    """Where a replay stands in its trial: time, speed, paused. No clock: ``advance`` is told
    how much wall time passed."""

    duration: float  # [s] of the recording
    position: float = 0.0  # [s] trial time shown
    speed: float = 1.0
    paused: bool = False

    def advance(self, wall: float) -> None:
        """Move on by ``wall`` seconds of wall time; stop (paused) at the recording's end."""
        if not self.paused:
            self.seek(self.position + wall * self.speed)
            if self.position >= self.duration:
                self.paused = True

    def seek(self, t: float) -> None:
        self.position = min(max(t, 0.0), self.duration)

    def set_speed(self, speed: float) -> None:
        if not SPEEDS[0] <= speed <= SPEEDS[-1]:
            raise ValueError(f"speed {speed:g}× is not allowed; allowed: {SPEEDS[0]:g}× to {SPEEDS[-1]:g}×")
        self.speed = speed

    def faster(self, steps: int = 1) -> None:
        i = min(range(len(SPEEDS)), key=lambda k: abs(SPEEDS[k] - self.speed))
        self.speed = SPEEDS[min(max(i + steps, 0), len(SPEEDS) - 1)]

    def toggle(self) -> None:
        if self.paused and self.position >= self.duration:
            self.position = 0.0  # play again from the start
        self.paused = not self.paused

    def describe(self) -> str:
        state = "paused" if self.paused else "playing"
        return f"t {self.position:5.1f} of {self.duration:.1f} s · {self.speed:g}× · {state}"


def command(p: Playback, line: str) -> bool:
    """Apply one typed command (``HELP``); False to quit. A command not understood raises
    ValueError saying what is allowed."""
    text = line.strip().lower()
    if text in ("", "p", " "):
        p.toggle()
    elif text in ("play", "pause"):
        if text == "play" and p.position >= p.duration:
            p.position = 0.0  # play again from the start
        p.paused = text == "pause"
    elif text == "q":
        return False
    elif text == "r":
        p.seek(0.0)
        p.paused = False
    elif text.startswith(("x", "speed")):
        p.set_speed(_number(text.removeprefix("speed").removeprefix("x").strip().rstrip("×"), line))
    elif set(text) <= set("+-<> "):
        for c in text.replace(" ", ""):
            if c in "+-":
                p.faster(1 if c == "+" else -1)
            else:
                p.seek(p.position + (STEP if c == ">" else -STEP))
    else:
        p.seek(_number(text.removeprefix("t").strip(), line))
    return True


def _number(text: str, line: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{line.strip()!r} is not a command; {HELP}") from None
    if not math.isfinite(value):
        raise ValueError(f"{line.strip()!r}: expected a finite number")
    return value


# -- what the views hear ----------------------------------------------------------------------------


class Frames:
    """The messages of a recorded trial, as the loop node and the session would send them."""

    def __init__(self, rec: Recording, rate: float):
        self.rec, self.rate = rec, rate
        info = rec.info or {}
        self.color = str(rec.request.get("color") or info.get("color") or "")
        g = build(Geometry, rec.request.get("geometry"), "start.geometry")
        cal = build(Calibration, rec.request.get("calibration"), "start.calibration")
        self.t_end = metrics_of_ticks(rec.ticks, g)["T_end"]
        users = road_users_of(rec.request.get("traffic"), "start.traffic", g)
        self.scene = scene_json(g, cal, (rec.request.get("trial") or {}).get("ehmi", False), users)
        self.trial: dict[str, Any] = {k: info[k] for k in ("block", "scenario", "attempt", "total") if k in info}
        self.trial.update(color=self.color)
        if "idx" in info:
            self.trial["number"] = trial_number(info["idx"])

    def tick_at(self, t: float) -> int:
        return min(int(t * self.rate + 1e-9), len(self.rec.ticks) - 1)

    def vehicle(self, k: int, seq: int, now: float) -> VehicleMessage:
        r = self.rec.ticks[k]
        state = "minimal_risk" if r.stale or r.status.startswith("watchdog:") else "running"
        return vehicle_message(seq, now, state, r, self.color, self.t_end if r.t >= self.t_end else math.nan)

    def tracker(self, k: int, seq: int, now: float) -> TrackerMessage | None:
        r = self.rec.ticks[k]
        if r.tracker_x != r.tracker_x:  # no sample yet
            return None
        return TrackerMessage(seq, now, r.tracker_x, r.tracker_y, EYE_HEIGHT, 1.0, 0.0, 0.0, 0.0)

    def state(self, p: Playback, study: str) -> dict:
        return {
            "phase": "trial",
            "study": study,
            "trial": self.trial,
            "instruction": "",
            "scene": self.scene,
            "elapsed": p.position,
            "replay": {"t": p.position, "duration": p.duration, "speed": p.speed, "paused": p.paused},
        }


BUTTONS = {"start": "r", "repeat": "r", "pause": "pause", "resume": "play", "quit": "q"}


def _button(p: Playback, q) -> bool:
    """The monitor's session buttons, for a replay: Start and Repeat last play from the start,
    Pause and Resume pause and play, Quit ends the replay (False)."""
    try:
        cmd = decode_json(q.payload.to_bytes() if q.payload is not None else b"").get("command")
    except WireError as e:
        q.reply(q.key_expr, encode_json(refused("malformed", f"not a valid message: {e}")))
        return True
    if cmd not in BUTTONS:
        q.reply(
            q.key_expr,
            encode_json(refused("unknown_command", f"unknown command {cmd!r}; allowed: {', '.join(BUTTONS)}")),
        )
        return True
    q.reply(q.key_expr, encode_json({"ok": True, "command": cmd}))
    if BUTTONS[cmd] in ("pause", "play"):
        p.paused = BUTTONS[cmd] == "pause"
        return True
    return command(p, BUTTONS[cmd])


def publish(s, rig: str, rec: Recording, commands: queue.Queue, p: Playback, study: str = "", say=print, alive=None):
    """Publish the recording frame by frame until a command quits (``commands`` holds typed
    lines; None: the terminal closed, play on) or ``alive()`` turns false. Every tick a frame
    passes is sent, in order, so the monitor's plots are whole; a slow-motion frame repeats
    the tick it shows, so the participant's view never extrapolates the car far. The frames
    run on the lab's Runner: a frame a stalled machine skipped still moves the playback on."""
    player = Player(s, rig, rec, p, study)
    buttons = s.declare_queryable(bus.Keys(rig).session_command, bus.fifo(16))  # the monitor's session buttons
    heard = Heard(commands, buttons, p, say)
    runner = Runner(FRAME_RATE)

    def tick(k: int, now: float) -> None:
        if (alive is not None and not alive()) or not heard.go_on():
            runner.stop.set()
            return
        player.frame(k, now)

    runner.run(tick)


class Heard:
    """What a replay is told between its frames: lines typed, the monitor's buttons."""

    def __init__(self, commands: queue.Queue, buttons, p: Playback, say):
        self.commands, self.buttons, self.p, self.say = commands, buttons, p, say
        self.reading = True  # until the terminal closes

    def go_on(self) -> bool:
        """Apply what was typed or pressed since the last frame; False to quit."""
        while self.reading:
            try:
                line = self.commands.get_nowait()
            except queue.Empty:
                break
            if line is None:
                self.reading = False
                break
            try:
                if not command(self.p, line):
                    return False
            except ValueError as e:
                self.say(str(e))
        while (q := self.buttons.try_recv()) is not None:
            if not _button(self.p, q):
                return False
        return True


class Player:
    """The messages of one frame of a replay, published as the loop node and the session would."""

    def __init__(self, s, rig: str, rec: Recording, p: Playback, study: str):
        keys = bus.Keys(rig)
        self.rec, self.p, self.study = rec, p, study
        self.frames = Frames(rec, float((rec.request.get("trial") or {}).get("rate", 90.0)))
        self.pub_vehicle = s.declare_publisher(keys.vehicle)
        self.group = Group(s, rig, rec, self.frames.scene, self.frames.color)  # a trial of several pedestrians
        self.pub_tracker = s.declare_publisher(keys.tracker(self.group.first_tracker))
        self.pub_state = s.declare_publisher(keys.session_state)
        self.pub_progress = s.declare_publisher(keys.session_progress)  # for the monitor only: whose trial this is
        self.progress: dict = {"participant": f"{rec.participant} (replay)", "trials": [], "questionnaire": None}
        self.seq, self.shown, self.k = 0, -1, 0  # messages sent, the tick shown, the last frame's deadline
        self.mode: tuple[float, bool] | None = None  # (speed, paused) the session's state last said
        self.last_state, self.last_told, self.said = -math.inf, -math.inf, ""

    def frame(self, k: int, now: float) -> None:
        """The frame of deadline ``k``: the playback moved on by the frame periods since the last."""
        p, frames = self.p, self.frames
        p.advance((k - self.k) / FRAME_RATE)
        self.k = k
        target = frames.tick_at(p.position)
        if not (p.paused and target == self.shown):
            ahead = 0 <= self.shown < target <= self.shown + 8  # played on (a seek jumps)
            for i in range(self.shown + 1, target + 1) if ahead else (target,):
                self.seq += 1
                self.pub_vehicle.put(encode_vehicle(vm := frames.vehicle(i, self.seq, now)))
                self.group.tick(frames.rec.ticks[i], vm.tick, self.seq, now)
                m = frames.tracker(i, self.seq, now)
                if m is not None:
                    self.pub_tracker.put(encode_tracker(m))
            self.shown = target
        self.group.serve()
        if (p.speed, p.paused) != self.mode or now - self.last_state >= REPUBLISH:
            self.pub_state.put(encode_json({**frames.state(p, self.study), "seq": self.seq}))
            self.pub_progress.put(encode_json({**self.progress, "seq": self.seq}))
            self.mode, self.last_state = (p.speed, p.paused), now
            self.last_told = -math.inf
        if now - self.last_told >= 0.2 and (told := p.describe()) != self.said:
            print(f"\r{told}   ", end="" if sys.stderr.isatty() else "\n", file=sys.stderr, flush=True)
            self.said, self.last_told = told, now


# -- the command ------------------------------------------------------------------------------------


def play(
    rec: Recording,
    participant_port: int = 8080,
    monitor_port: int = 8081,
    host: str = "127.0.0.1",
    screen: str | None = None,
    speed: float = 1.0,
    start: float = 0.0,
    study: str = "",
    commands: queue.Queue | None = None,
    say: Callable[[str], None] = print,
    on_ready: Callable[[dict], None] | None = None,
) -> None:
    """``experiment replay ID --trial N --view``: the views in processes of their own on a
    private rig on loopback, the recording published into them until 'q' (or ``commands``
    ends). ``on_ready`` is told the pages' addresses once the views are up."""
    from ..wire.flags import free_port_from

    if not rec.ticks:
        raise ValueError(f"{rec.trial_id}: no ticks to replay")
    rate = float((rec.request.get("trial") or {}).get("rate", 90.0))
    p = Playback(duration=(len(rec.ticks) - 1) / rate)
    p.set_speed(speed)
    if not 0.0 <= start <= p.duration:
        raise ValueError(f"--start {start:g}: expected a time from 0 to {p.duration:.2f} s (the recording)")
    p.seek(start)
    rig, endpoint = f"replay{os.getpid()}", f"tcp/127.0.0.1:{bus.free_port()}"
    pport = free_port_from(participant_port, host)
    mport = free_port_from(monitor_port if monitor_port != pport else pport + 1, host)
    tokens = {"participant": page_token(), "monitor": page_token()}
    urls = {name: page_url(host, p, tokens[name]) for name, p in (("participant", pport), ("monitor", mport))}
    logs = Path(tempfile.mkdtemp(prefix="hil-replay-view-"))
    procs = []
    with bus.session(bus.Endpoints.hub([endpoint]), say=say) as s:
        try:
            for name, port in (("participant", pport), ("monitor", mport)):
                extra = ["--screen", screen] if screen and name == "participant" else []
                cmd = ["view", name, "--host", host, "--port", str(port), *extra, "--rig", rig, "--connect", endpoint]
                cmd += [] if host in LOOPBACK else ["--insecure"]  # replay --view --insecure said so
                # the token in the environment (never in ps); PARENT_ENV: the view dies with this process
                env = {**os.environ, TOKEN_ENV: tokens[name], PARENT_ENV: str(os.getpid())}
                with open(logs / f"{name}.log", "a") as log:  # the child keeps its own descriptor
                    procs.append(
                        subprocess.Popen([sys.executable, "-m", "experiment", *cmd], stdout=log, stderr=log, env=env)
                    )
            _wait_ready(s, rig, urls, procs, logs)
            say(f"replay of {rec.trial_id} ({rec.ticks[-1].t:.1f} s) in the browser, rig '{rig}' (logs: {logs})")
            say(f"  participant's view      {urls['participant']}")
            say(f"  experimenter's monitor  {urls['monitor']}")
            say(f"  {HELP}")
            if on_ready is not None:
                on_ready(urls)
            typed = commands if commands is not None else _terminal()
            publish(s, rig, rec, typed, p, study, say, _alive(procs, logs, say))
        except KeyboardInterrupt:
            pass
        finally:
            print(file=sys.stderr)
            for proc in procs:
                proc.send_signal(signal.SIGTERM)
            for proc in procs:
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()


def _wait_ready(s, rig: str, urls: dict[str, str], procs, logs: Path, timeout: float = 60.0) -> None:
    """Until both views say on the bus they are ready (viser takes seconds to start): then their
    pages answer and they hear the rig — a page that answers may not hear it yet, and a paused
    replay publishes its frame once. Or say why not."""
    ready, waiting = bus.readiness(s, bus.Keys(rig)), set(urls)
    deadline = time.monotonic() + timeout
    while waiting:
        waiting -= {node.removeprefix("view-") for node, up in bus.ready_changes(ready) if up}
        if waiting and (any(proc.poll() is not None for proc in procs) or time.monotonic() > deadline):
            where = ", ".join(urls[name].rsplit("/", 2)[0] for name in sorted(waiting))
            raise ConnectionError(f"the views did not start ({where}); see their logs in {logs}")
        time.sleep(0.1)
    ready.undeclare()


def _alive(procs, logs: Path, say):
    def alive() -> bool:
        for proc in procs:
            if proc.poll() is not None:
                say(f"a view ended (exit {proc.returncode}); see {logs}")
                return False
        return True

    return alive


def _terminal() -> queue.Queue:
    from ..lab.terminal import LineReader

    return LineReader().lines
