"""A client written from docs/WIRE.md and docs/schemas/ alone, as a game engine's would be:
it imports nothing from ``experiment`` and speaks Zenoh directly. Against a real loop node
on loopback it publishes a tracker and a joystick, starts a trial, checks every reply, event
and tick batch against the schemas and their seals, and follows the trial to its end."""

import hashlib
import hmac
import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import jsonschema
import zenoh

ROOT = Path(__file__).resolve().parents[2]
SCHEMAS = ROOT / "docs" / "schemas"
LAYOUTS = json.loads((SCHEMAS / "binary-messages.json").read_text())["messages"]


def schema(name: str) -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(json.loads((SCHEMAS / f"{name}.schema.json").read_text()))


def pack(kind: str, **values) -> bytes:
    """A binary message from its layout: magic and version filled in, fields in layout order."""
    spec = LAYOUTS[kind]
    values = {"magic": spec["magic"].encode(), "version": 1, **values}
    return struct.pack(spec["struct"], *(values[f["name"]] for f in spec["fields"] if f["type"] != "pad"))


def unpack(kind: str, payload: bytes) -> dict:
    spec = LAYOUTS[kind]
    names = [f["name"] for f in spec["fields"] if f["type"] != "pad"]
    return dict(zip(names, struct.unpack(spec["struct"], payload)))


# The room frame of WIRE.md: scene = R(yaw)·room + offset. With yaw = 90°, scene x = offset_x − room y
# and scene y (= y_ped) = room x + offset_y; so a pedestrian at (x_ped, y_ped) stands at room
# (y_ped − offset_y, offset_x − x_ped).
CALIBRATION = {"yaw": math.pi / 2, "offset_x": 0.5, "offset_y": -1.0}


def room(x_ped: float, y_ped: float) -> tuple[float, float]:
    return y_ped - CALIBRATION["offset_y"], CALIBRATION["offset_x"] - x_ped


class Pedestrian(threading.Thread):
    """A person at the start mark (y_ped 4.25 m) until told to walk across at 1.5 m/s, the
    crossing button pressed, on the tracker and joystick keys at 90 Hz."""

    def __init__(self, s, rig: str):
        super().__init__(daemon=True)
        self.tracker = s.declare_publisher(f"hil/{rig}/tracker/outsider")
        self.joystick = s.declare_publisher(f"hil/{rig}/joystick/outsider")
        self.walk_from: float | None = None
        self.stop = threading.Event()
        self.sent: list[tuple[float, float]] = []

    def run(self) -> None:
        seq, period, next_at = 0, 1 / 90, time.monotonic()
        while not self.stop.is_set():
            now = time.monotonic()
            y = 4.25 if self.walk_from is None else 4.25 - 1.5 * (now - self.walk_from)
            rx, ry = room(0.0, max(y, -4.0))
            seq += 1
            self.tracker.put(pack("tracker", seq=seq, t_src=now, x=rx, y=ry, z=1.0, qw=1.0, qx=0.0, qy=0.0, qz=0.0))
            self.joystick.put(pack("joystick", seq=seq, t_src=now, value=1.0))
            self.sent.append((rx, ry))
            next_at += period
            time.sleep(max(0.0, next_at - time.monotonic()))


def request(s, rig: str, req: dict) -> dict:
    """One request; every queryable answers (no consolidation), and only one may."""
    assert schema("control-request").is_valid(req) or req.get("trial") == "fast"
    replies = list(
        s.get(
            f"hil/{rig}/trial/control",
            payload=json.dumps(req).encode(),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=5.0,
        )
    )
    assert len(replies) <= 1, "a second node answers the rig's trial control"
    if not replies:
        return {}
    reply = json.loads(replies[0].ok.payload.to_bytes())
    schema("control-reply").validate(reply)
    return reply


def test_a_client_from_the_documents_alone_runs_a_full_trial(tmp_path):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    rig, endpoint = f"outsider{os.getpid()}", f"tcp/127.0.0.1:{port}"
    log = open(tmp_path / "loop.log", "w")
    loop = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "experiment",
            "loop",
            "--rig",
            rig,
            "--listen",
            endpoint,
            "--no-preload",
            "--no-realtime",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    conf = {
        "mode": "client",
        "connect": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                s = zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))
                break
            except zenoh.ZError:
                assert time.monotonic() < deadline and loop.poll() is None, (tmp_path / "loop.log").read_text()
                time.sleep(0.2)
        with s:
            _run_trial(s, rig)
    finally:
        loop.send_signal(signal.SIGINT)
        try:
            loop.wait(15)
        except subprocess.TimeoutExpired:
            loop.kill()
        log.close()


def _run_trial(s, rig: str) -> None:
    heard: dict[str, list] = {"events": [], "ticks": [], "vehicle": [], "health": []}
    lock = threading.Lock()

    def keep(kind):
        def callback(sample):
            tag = sample.attachment.to_bytes() if sample.attachment is not None else None
            with lock:
                heard[kind].append((sample.payload.to_bytes(), tag))

        return callback

    subs = [s.declare_subscriber(f"hil/{rig}/trial/{k}", keep(k)) for k in ("events", "ticks")]
    subs.append(s.declare_subscriber(f"hil/{rig}/vehicle", keep("vehicle")))
    subs.append(s.declare_subscriber(f"hil/{rig}/health/loop", keep("health")))
    person = Pedestrian(s, rig)
    person.start()
    try:
        refused = request(s, rig, {"v": 1, "command": "start", "algorithm": "nia", "trial": "fast"})
        deadline = time.monotonic() + 30
        while not refused:  # the node's queryable may take a moment to be known here
            assert time.monotonic() < deadline, "the loop node never answered"
            time.sleep(0.2)
            refused = request(s, rig, {"v": 1, "command": "start", "algorithm": "nia", "trial": "fast"})
        assert refused["ok"] is False and refused["error"].startswith("start.trial:")
        assert refused["code"] == "bad_request"  # what a client decides on; the text is for people
        start = {
            "v": 1,
            "command": "start",
            "trial_id": "outsider-1",
            "algorithm": "nia",
            "scenario": "crossing",
            "color": "green",
            "geometry": {"veh_start": 30.0},
            "calibration": CALIBRATION,
            "trial": {"end_delay": 0.5, "timeout": 30},
        }
        reply = request(s, rig, start)
        while not reply.get("ok"):  # refused while the node has not heard both inputs yet
            assert time.monotonic() < deadline, reply
            time.sleep(0.2)
            reply = request(s, rig, start)
        person.walk_from = time.monotonic()
        key = bytes.fromhex(reply["key"])
        assert reply["trial_id"] == "outsider-1"
        ended = None
        while ended is None:
            assert time.monotonic() < deadline + 30, "no trial_ended"
            time.sleep(0.1)
            with lock:
                events = [
                    json.loads(p) for p, tag in heard["events"] if tag == hmac.new(key, p, hashlib.sha256).digest()
                ]
            ended = next((e for e in events if e["event"] == "trial_ended"), None)
        time.sleep(0.3)  # the last batch is sent before the event; let it arrive
    finally:
        person.stop.set()
        person.join(2)
        for sub in subs:
            sub.undeclare()

    sealed = lambda p, tag: tag is not None and hmac.compare_digest(tag, hmac.new(key, p, hashlib.sha256).digest())  # noqa: E731
    assert all(sealed(p, tag) for p, tag in heard["events"] + heard["ticks"])
    events = [json.loads(p) for p, _ in heard["events"]]
    for e in events:
        schema("trial-event").validate(e)
    health = [json.loads(p) for p, _ in heard["health"]]
    for h in health:  # every field typed and documented: an unknown one fails here
        schema("health").validate(h)
    assert health and any(h["trial"] == "outsider-1" for h in health)
    assert events[0]["event"] == "trial_started" and events[0]["trial_id"] == "outsider-1"
    batches = [json.loads(p) for p, _ in heard["ticks"]]
    for b in batches:
        schema("tick-batch").validate(b)
    assert sorted(b["batch"] for b in batches) == list(range(ended["batches"]))
    fields = events[0]["fields"]
    rows = sorted((dict(zip(b["fields"], r)) for b in batches for r in b["rows"]), key=lambda r: r["tick"])
    assert [r["tick"] for r in rows] == list(range(ended["ticks"])) and b["fields"] == fields
    assert ended["end"] == "complete" and math.isfinite(ended["metrics"]["T_end"])
    # the loop saw what was sent, through the calibration: room → scene
    assert all(tuple(p) in set(person.sent) for p in ((r["tracker_x"], r["tracker_y"]) for r in rows))
    assert rows[0]["y_ped"] > 3.5 and rows[-1]["zone"] == 3 and abs(rows[-1]["x_ped"]) < 0.2
    assert {r["intention"] for r in rows[5:]} == {1.0}
    vehicle = [unpack("vehicle", p) for p, _ in heard["vehicle"]]
    codes = LAYOUTS["vehicle"]["codes"]
    running = [v for v in vehicle if codes["state"][v["state"]] in ("running", "minimal_risk")]
    assert running and {codes["color"][v["color"]] for v in running} == {"green"}
    assert max(v["tick"] for v in running) == ended["ticks"]  # the state after the last tick stepped
    assert codes["state"][vehicle[-1]["state"]] == "idle"  # after the end, the node idles again
    assert all(b > a for a, b in zip([v["seq"] for v in vehicle], [v["seq"] for v in vehicle][1:]))
