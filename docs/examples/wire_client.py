"""A client of the rig written from docs/WIRE.md and docs/schemas/ alone, as a game engine's
would be: it imports nothing of the project and speaks Zenoh directly. Against a loop node
it publishes a tracker and a joystick at 90 Hz, starts a trial, checks every reply, event,
tick batch and health message against the schemas and every seal against the trial's key,
follows the trial to its end, and meanwhile joins a second time mid-trial, as a view would,
to learn the trial's street. tests/wire/test_outsider_client.py runs it in CI.
"""

import hashlib
import hmac
import json
import math
import struct
import threading
import time
from pathlib import Path

import jsonschema
import zenoh

SCHEMAS = Path(__file__).resolve().parents[1] / "schemas"  # docs/schemas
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


def run_trial(s, rig: str, conf: dict) -> dict:
    """Publish a pedestrian, start a trial, follow it to its end and check everything heard;
    a second session joins mid-trial and learns the street (:func:`join_mid_trial`)."""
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
        time.sleep(1.0)
        joined = join_mid_trial(conf, rig)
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
    return {"ended": ended, "joined": joined, "events": len(events), "batches": len(batches), "health": len(health)}


def join_mid_trial(conf: dict, rig: str) -> dict:
    """What a view that starts while a trial runs does: ask the loop node for the trial's scene
    (WIRE.md, "The running trial's scene") and hear the vehicle at the street it describes."""
    with zenoh.open(zenoh.Config.from_json5(json.dumps(conf))) as s:
        heard: list[bytes] = []
        sub = s.declare_subscriber(f"hil/{rig}/vehicle", lambda sample: heard.append(sample.payload.to_bytes()))
        replies = list(s.get(f"hil/{rig}/trial/scene", timeout=5.0))
        assert len(replies) == 1 and replies[0].ok is not None, "the loop node must answer the scene query"
        scene = json.loads(replies[0].ok.payload.to_bytes())
        schema("trial-scene").validate(scene)
        time.sleep(0.5)
        sub.undeclare()
    vehicle = [unpack("vehicle", p) for p in heard]
    assert vehicle and all(len(p) == LAYOUTS["vehicle"]["size"] for p in heard)
    return {"scene": scene, "vehicle": len(vehicle)}


def main() -> int:
    """``python docs/examples/wire_client.py --connect tcp/127.0.0.1:7447 --rig lab``: one trial."""
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447")
    p.add_argument("--rig", default="lab")
    args = p.parse_args()
    conf = {
        "mode": "client",
        "connect": {"endpoints": [args.connect]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    with zenoh.open(zenoh.Config.from_json5(json.dumps(conf))) as s:
        out = run_trial(s, args.rig, conf)
    print(json.dumps({"end": out["ended"]["end"], "ticks": out["ended"]["ticks"], "scene": out["joined"]["scene"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
