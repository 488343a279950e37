"""The client of docs/examples/, written from docs/WIRE.md and docs/schemas/ alone, against a
real loop node on loopback: a full trial, every message checked against the schemas and its
seal, and a second session that joins mid-trial and learns the street."""

import importlib.util
import json
import os
import socket
import time
from pathlib import Path

import zenoh

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("wire_client", ROOT / "docs" / "examples" / "wire_client.py")
client = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(client)


def test_a_client_from_the_documents_alone_runs_a_full_trial(tmp_path, rig):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    name, endpoint = f"outsider{os.getpid()}", f"tcp/127.0.0.1:{port}"
    loop = rig.start("loop", "--rig", name, "--listen", endpoint, "--no-preload", "--no-realtime", log="loop.log")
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
            out = client.run_trial(s, name, conf)
    finally:
        rig.stop()
    joined = out["joined"]["scene"]
    assert joined["running"] and joined["color"] == "green" and joined["scene"]["geometry"]["veh_start"] == 30.0
    assert out["health"] and out["batches"] and out["ended"]["end"] == "complete"
