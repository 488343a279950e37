"""A secure lab over real Zenoh on loopback: mutual TLS with the lab's certificates and the
hub's access control. Rogue clients — a participant's view, a device, a stranger with a
certificate of the lab's CA, one of another CA — cannot read start requests, start or
stop trials, or put ticks and events, while the session, the loop and the simulated
participant work as usual."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiment.core.loop import TickRecord
from experiment.study.recorder import Recorder
from experiment.study.store import Store
from experiment.wire import bus
from experiment.wire.access import Tls
from experiment.wire.bus import ask, free_port
from experiment.wire.messages import encode_json

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    run = lambda *a: subprocess.run([sys.executable, "-m", "experiment", *a], cwd=ROOT, env=ENV, check=True)  # noqa: E731
    run("lab-certs", "--out", str(d / "lab"))
    run("lab-certs", "--out", str(d / "lab"), "--role", "stranger")  # the lab's CA, but no role of the lab
    run("lab-certs", "--out", str(d / "other"), "--role", "session")  # a session certificate of another CA
    return d


def tls(certs: Path, role: str, lab: str = "lab") -> Tls:
    return Tls(str(certs / "lab" / "ca.pem"), str(certs / lab / f"{role}.pem"), str(certs / lab / f"{role}.key"))


def _flags(t: Tls) -> list[str]:
    return ["--tls-ca", t.ca, "--tls-cert", t.cert, "--tls-key", t.key]


def _drain(sub) -> list[bytes]:
    out = []
    while (s := sub.try_recv()) is not None:
        out.append(s.payload.to_bytes())
    return out


def test_rogues_on_a_secure_rig_can_neither_read_nor_command_nor_forge(certs, tmp_path):
    rig, endpoint = f"s{os.getpid()}x{random.randrange(1 << 30)}", f"tls/127.0.0.1:{free_port()}"
    keys = bus.Keys(rig)
    spawn = lambda args, log: subprocess.Popen(  # noqa: E731
        [sys.executable, "-m", "experiment", *args, "--rig", rig],
        cwd=ROOT,
        env=ENV,
        stdout=open(tmp_path / log, "w"),
        stderr=subprocess.STDOUT,
    )
    procs = [
        spawn(["loop", "--listen", endpoint, *_flags(tls(certs, "loop"))], "loop.log"),
        spawn(
            ["sim-participant", "--scenario", "crossing", "--connect", endpoint, *_flags(tls(certs, "simulated"))],
            "sim.log",
        ),
    ]
    node = lambda role, lab="lab": bus.session(  # noqa: E731
        bus.Endpoints.node([endpoint], tls=tls(certs, role, lab)), wait=30.0, say=lambda m: None
    )
    forged_rows = [[k, *([12345.0] * 11), "mpc", *([0.0] * (len(TickRecord._fields) - 13))] for k in range(9)]
    forged_batch = encode_json({"trial_id": "T1", "batch": 0, "fields": list(TickRecord._fields), "rows": forged_rows})
    forged_end = encode_json({"event": "trial_ended", "trial_id": "T1", "t": 999.0, "end": "complete", "ticks": 9})
    try:
        with (
            node("session") as s,
            node("view") as view,
            node("device") as device,
            node("stranger") as stranger,
            Store(tmp_path / "store.sqlite", create=True) as store,
        ):
            rec = Recorder(
                s, rig, store, verify=False
            )  # no seals checked: the access control alone keeps forgeries out
            ask(s, keys, {"command": "status"}, timeout=60.0)
            rogues = {"view": view, "device": device, "stranger": stranger}
            spies = {
                name: {
                    "control": r.declare_queryable(keys.trial_control, bus.fifo(64)),
                    "ticks": r.declare_subscriber(keys.trial_ticks, bus.fifo(4096)),
                    "events": r.declare_subscriber(keys.trial_events, bus.fifo(1024)),
                    "everything": r.declare_subscriber(f"hil/{rig}/**", bus.fifo(100_000)),
                    "vehicle": r.declare_subscriber(keys.vehicle, bus.fifo(100_000)),
                }
                for name, r in rogues.items()
            }
            time.sleep(0.5)  # declarations reach the hub (or are refused there)
            for r in rogues.values():  # commands from a rogue get no answer at all
                with pytest.raises(ConnectionError, match="no reply"):
                    ask(
                        r, keys, {"command": "start", "trial_id": "R", "algorithm": "nia", "require_inputs": False}, 2.0
                    )
            deadline = time.monotonic() + 30
            while not (reply := ask(s, keys, {"command": "start", "trial_id": "T1", "algorithm": "rbdm",
                                                  "scenario": "crossing", "color": "red"}))["ok"]:  # fmt: skip
                assert time.monotonic() < deadline, reply
                time.sleep(0.1)
            time.sleep(1.0)
            for r in rogues.values():
                with pytest.raises(ConnectionError, match="no reply"):
                    ask(r, keys, {"command": "stop", "reason": "rogue"}, 2.0)
                for _ in range(20):
                    r.put(keys.trial_ticks, forged_batch)
                    r.put(keys.trial_events, forged_end)
            assert ask(s, keys, {"command": "status"})["trial"] == "T1"  # still running: no rogue stopped it
            ended = None
            while ended is None and time.monotonic() < deadline + 60:
                ended = next((e for e in rec.poll() if e["event"] == "trial_ended"), None)
                time.sleep(0.05)
            time.sleep(0.3)
            rec.poll()
            got = {name: {k: _drain(sub) for k, sub in spy.items() if k != "control"} for name, spy in spies.items()}
            queries = {name: _drain(spy["control"]) for name, spy in spies.items()}
            ticks = store.ticks("T1")
            rejected = sum(rec.rejected.values())
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        codes = [p.wait(15) for p in procs]
    assert codes == [0, 0], (tmp_path / "loop.log").read_text()
    assert ended is not None and ended["end"] == "complete" and ended["ticks"] == len(ticks) > 100
    assert [r.tick for r in ticks] == list(range(len(ticks))) and max(r.x_veh for r in ticks) <= 80.0
    assert rejected == 0 and 12345.0 not in {r.x_veh for r in ticks}  # the forgeries never reached the session
    for name, seen in queries.items():  # a rogue's queryable hears its own requests, never the session's
        assert seen and not any(b'"T1"' in q or b"rbdm" in q for q in seen), (name, seen)
    own = {forged_batch, forged_end}  # a rogue's subscribers hear its own puts, and nothing of the rig's trial
    for name, seen in got.items():
        assert set(seen["ticks"]) | set(seen["events"]) <= own and seen["ticks"] and seen["events"], name
        others = {m for m in seen["everything"] if m not in own}  # hil/<rig>/**: only what the role may see
        assert all(m.startswith(b"HILV") for m in others) and (name != "stranger" or not others), name
    assert len(got["view"]["vehicle"]) > 100 and len(got["device"]["vehicle"]) > 100  # their role's one stream
    assert got["stranger"]["vehicle"] == []


def test_without_a_certificate_of_the_lab_a_node_cannot_even_connect(certs, tmp_path):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with bus.session(bus.Endpoints.hub([endpoint], tls=tls(certs, "loop")), say=lambda m: None):
        for ep in (
            bus.Endpoints.node([endpoint], tls=tls(certs, "session", "other")),  # another CA's session
            bus.Endpoints.node([endpoint.replace("tls/", "tcp/")]),  # no TLS at all
        ):
            with pytest.raises(ConnectionError), bus.session(ep, wait=2.0, say=lambda m: None):
                pass


def test_beyond_loopback_plain_tcp_is_refused_unless_insecure_and_tls_endpoints_need_certificates(cli, certs):
    r = cli("loop", "--listen", "tcp/0.0.0.0:7999", "--no-preload", check=False)
    assert r.returncode == 2 and "refusing to listen on tcp/0.0.0.0:7999 without TLS" in r.stderr
    assert "Traceback" not in r.stderr
    r = cli("trial", "status", "--connect", "tcp/192.0.2.7:7447", check=False)
    assert r.returncode == 2 and "refusing to connect to tcp/192.0.2.7:7447 without TLS" in r.stderr
    r = cli("trial", "status", "--connect", "tls/192.0.2.7:7447", check=False)
    assert r.returncode == 2 and "needs --tls-ca, --tls-cert and --tls-key" in r.stderr
    r = cli("trial", "status", "--tls-ca", str(certs / "lab" / "ca.pem"), check=False)
    assert r.returncode == 2 and "no cert, key" in r.stderr
