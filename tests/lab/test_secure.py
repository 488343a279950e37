"""A secure lab over real Zenoh on loopback: mutual TLS with the lab's certificates and the
hub's access control. Rogue clients — a participant's view, a device, the experimenter's
monitor, a stranger with a certificate of the lab's CA, one of another CA — cannot read
start requests, start or stop trials, or put ticks and events, even with wildcard keys,
and a node holding a client's key cannot pose as the hub, while the session, the loop
and the simulated participant work as usual."""

import os
import random
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from experiment.core.loop import TickRecord
from experiment.study.recorder import Recorder
from experiment.study.store import Store
from experiment.wire import bus
from experiment.wire.bus import ask, free_port
from experiment.wire.messages import encode_json
from tests.conftest import heard_nonce, run_main, short_pilot
from tests.lab.conftest import _flags, loop_and_participant, tls

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _drain(sub) -> list[bytes]:
    out = []
    while (s := sub.try_recv()) is not None:
        out.append(s.payload.to_bytes())
    return out


def _keys(sub) -> list[str]:
    out = []
    while (s := sub.try_recv()) is not None:
        out.append(str(s.key_expr))
    return out


def unanswered(session, keys, req: dict, timeout: float = 2.0) -> bool:
    """The request got no reply at all (a refused query is dropped at the hub, never answered)."""
    try:
        ask(session, keys, req, timeout)
    except ConnectionError as e:
        return "no reply" in str(e)
    return False


def test_rogues_on_a_secure_rig_can_neither_read_nor_command_nor_forge(certs, tmp_path, rig):
    rig_name, endpoint = f"s{os.getpid()}x{random.randrange(1 << 30)}", f"tls/127.0.0.1:{free_port()}"
    keys = bus.Keys(rig_name)
    loop_and_participant(rig, certs, rig_name, endpoint)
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
            node("monitor") as monitor,
            node("stranger") as stranger,
            Store(tmp_path / "store.sqlite", create=True) as store,
        ):
            rec = Recorder(
                s, rig_name, store, verify=False
            )  # no seals checked: the access control alone keeps forgeries out
            ask(s, keys, {"command": "status"}, timeout=60.0)
            rogues = {"view": view, "device": device, "monitor": monitor, "stranger": stranger}
            spies = {
                name: {
                    "control": r.declare_queryable(keys.trial_control, bus.fifo(64)),
                    "ticks": r.declare_subscriber(keys.trial_ticks, bus.fifo(4096)),
                    "events": r.declare_subscriber(keys.trial_events, bus.fifo(1024)),
                    "everything": r.declare_subscriber(f"hil/{rig_name}/**", bus.fifo(100_000)),
                    "anything": r.declare_subscriber("**", bus.fifo(100_000)),
                    "vehicle": r.declare_subscriber(keys.vehicle, bus.fifo(100_000)),
                }
                for name, r in rogues.items()
            }
            time.sleep(0.5)  # declarations reach the hub (or are refused there)
            rogue_start = encode_json(
                {"command": "start", "trial_id": "R", "algorithm": "nia", "require_inputs": False}
            )
            start_req = {"command": "start", "trial_id": "R", "algorithm": "nia", "require_inputs": False}
            wildcards = (f"hil/{rig_name}/**", f"hil/{rig_name}/trial/*", "**")

            def probe(r):  # commands from a rogue get no answer at all, on any key
                return unanswered(r, keys, start_req), [bus.query(r, w, rogue_start, timeout=1.0) for w in wildcards]

            with ThreadPoolExecutor(len(rogues)) as pool:  # each probe waits out its timeout: all rogues at once
                probes = dict(zip(rogues, pool.map(probe, rogues.values()), strict=True))
            assert all(quiet and replies == [[]] * 3 for quiet, replies in probes.values()), probes
            deadline = time.monotonic() + 30
            start_t1 = {
                "command": "start",
                "trial_id": "T1",
                "algorithm": "rbdm",
                "scenario": "crossing",
                "color": "red",
            }
            start_t1["geometry"] = {"veh_start": 45.0}  # a trial of 9 s, not 14 s
            while not (reply := ask(s, keys, start_t1))["ok"]:
                assert time.monotonic() < deadline, reply
                time.sleep(0.1)
            time.sleep(1.0)
            stop_req = {"command": "stop", "reason": "rogue"}
            with ThreadPoolExecutor(len(rogues)) as pool:
                stopped = list(pool.map(lambda r: unanswered(r, keys, stop_req), rogues.values()))
            assert all(stopped), dict(zip(rogues, stopped, strict=True))
            for r in rogues.values():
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
            heard = {name: {k: _keys(spy.pop(k)) for k in ("everything", "anything")} for name, spy in spies.items()}
            got = {name: {k: _drain(sub) for k, sub in spy.items() if k != "control"} for name, spy in spies.items()}
            queries = {name: _drain(spy["control"]) for name, spy in spies.items()}
            ticks = store.ticks("T1")
            rejected = sum(rec.rejected.values())
    finally:
        codes = rig.stop()
    assert codes == [0, 0], (tmp_path / "loop.log").read_text()
    assert ended is not None and ended["end"] == "complete" and ended["ticks"] == len(ticks) > 100
    assert [r.tick for r in ticks] == list(range(len(ticks))) and max(r.x_veh for r in ticks) <= 80.0
    assert rejected == 0 and 12345.0 not in {r.x_veh for r in ticks}  # the forgeries never reached the session
    for name, seen in queries.items():  # a rogue's queryable hears its own requests, never the session's
        assert seen and not any(b'"T1"' in q or b"rbdm" in q for q in seen), (name, seen)
    own = {forged_batch, forged_end}  # a rogue's subscribers hear its own puts, and nothing of the rig's trial
    for name, seen in got.items():
        assert set(seen["ticks"]) | set(seen["events"]) <= own and seen["ticks"] and seen["events"], name
    for name, seen in heard.items():  # hil/<rig>/** and **: the rig's vehicle where the role may see it, its own puts
        for wildcard, ks in seen.items():
            assert set(ks) <= {keys.trial_ticks, keys.trial_events, keys.vehicle}, (name, wildcard)
            assert (keys.vehicle in ks) == (name in ("view", "monitor")), (name, wildcard)
    assert len(got["view"]["vehicle"]) > 100 and len(got["monitor"]["vehicle"]) > 100  # their roles' stream
    assert got["device"]["vehicle"] == got["stranger"]["vehicle"] == []


def test_without_a_certificate_of_the_lab_a_node_cannot_even_connect(certs, tmp_path):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with bus.session(bus.Endpoints.hub([endpoint], tls=tls(certs, "loop")), say=lambda m: None):
        for ep in (
            bus.Endpoints.node([endpoint], tls=tls(certs, "session", "other")),  # another CA's session
            bus.Endpoints.node([endpoint.replace("tls/", "tcp/")]),  # no TLS at all
        ):
            with pytest.raises(ConnectionError), bus.session(ep, wait=2.0, say=lambda m: None):
                pass
        with bus.session(bus.Endpoints.node([endpoint], tls=tls(certs, "session")), wait=10.0, say=lambda m: None):
            pass  # the lab's session is let in


@pytest.mark.parametrize("role", ["view", "device", "monitor"])
def test_a_node_with_a_client_certificate_cannot_pose_as_the_hub(certs, role):
    """The participant's machine holds the view's key: as a hub, the session would tell it the
    algorithm of every start. Only the loop's certificate serves TLS."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    hub = bus.Endpoints.hub([endpoint], tls=tls(certs, role))
    session = bus.Endpoints.node([endpoint], tls=tls(certs, "session"))
    with (
        bus.session(hub, say=lambda m: None),
        pytest.raises(ConnectionError),
        bus.session(session, wait=2.0, say=lambda m: None),
    ):
        pass


def test_beyond_loopback_plain_tcp_is_refused_unless_insecure_and_tls_endpoints_need_certificates(cli_inprocess, certs):
    r = cli_inprocess("loop", "--listen", "tcp/0.0.0.0:7999", "--no-preload", check=False)
    assert r.returncode == 2 and "refusing to listen on tcp/0.0.0.0:7999 without TLS" in r.stderr
    assert "Traceback" not in r.stderr
    r = cli_inprocess("trial", "status", "--connect", "tcp/192.0.2.7:7447", check=False)
    assert r.returncode == 2 and "refusing to connect to tcp/192.0.2.7:7447 without TLS" in r.stderr
    r = cli_inprocess("trial", "status", "--connect", "tls/192.0.2.7:7447", check=False)
    assert r.returncode == 2 and "needs --tls-ca, --tls-cert and --tls-key" in r.stderr
    r = cli_inprocess("trial", "status", "--tls-ca", str(certs / "lab" / "ca.pem"), check=False)
    assert r.returncode == 2 and "no cert, key" in r.stderr


@pytest.mark.slow  # 45 s; the roles' permissions, TLS refusals and the views on a secure rig stay in the default run
def test_a_whole_session_runs_on_a_secure_rig_with_lab_files(certs, tmp_path, cli, rig):
    """The lab's recipe on loopback: the loop node and the session with lab files, the simulated
    participant with flags, each with its role's certificate; every trial stored complete."""
    rig_name, endpoint = f"w{os.getpid()}x{random.randrange(1 << 30)}", f"tls/127.0.0.1:{free_port()}"
    for role in ("loop", "session"):
        files = {
            k: str(certs / "lab" / f) for k, f in (("ca", "ca.pem"), ("cert", f"{role}.pem"), ("key", f"{role}.key"))
        }
        (tmp_path / f"{role}.yaml").write_text(
            f"tls: {{ca: {files['ca']}, cert: {files['cert']}, key: {files['key']}}}\n"
        )
    text = short_pilot()
    (tmp_path / "p.yaml").write_text(text.replace("scenarios: [crossing, delayed_remaining]", "scenarios: [crossing]"))
    run_main(
        "participant", "new", "--protocol", str(tmp_path / "p.yaml"), "--id", "W1", "--data", str(tmp_path / "data")
    )
    sim = ["sim-participant", "--scenario", "follow", "--connect", endpoint, *_flags(tls(certs, "simulated"))]
    rig.start("loop", "--listen", endpoint, "--lab", str(tmp_path / "loop.yaml"), "--rig", rig_name, log="loop.log")
    rig.start(*sim, "--rig", rig_name, log="sim.log")
    try:
        run = ["run", "W1", "--inputs", "sim", "--no-view", "--data", str(tmp_path / "data"), "--rig", rig_name]
        out = cli(*run, "--connect", endpoint, "--lab", str(tmp_path / "session.yaml"), timeout=300).stdout
    finally:
        codes = rig.stop()
    assert "session complete: 3 of 3 trials" in out, out
    assert codes == [0, 0], (tmp_path / "loop.log").read_text()


def test_the_views_hear_what_they_need_on_a_secure_rig_and_the_participants_page_never_the_key(certs):
    """The browser views' roles: the participant's page hears the vehicle and the session's
    state and questionnaire and answers, never the unblinded key, even when it asks; the
    monitor hears the key the session unblinds and sends its buttons, and answers nothing;
    neither can pose as the session."""
    from experiment.study.panel import SessionPanel
    from experiment.study.protocol import load_protocol
    from experiment.view.feed import MONITOR, PARTICIPANT, Feed
    from experiment.wire.messages import VehicleMessage, decode_json, encode_json, encode_vehicle

    rig, endpoint = f"v{os.getpid()}x{random.randrange(1 << 30)}", f"tls/127.0.0.1:{free_port()}"
    keys, pilot = bus.Keys(rig), load_protocol(ROOT / "protocols" / "pilot.yaml")
    safe = pilot.questionnaires["quick"].items[0]
    node = lambda role: bus.session(  # noqa: E731
        bus.Endpoints.node([endpoint], tls=tls(certs, role)), wait=30.0, say=lambda m: None
    )
    with (
        bus.session(bus.Endpoints.hub([endpoint], tls=tls(certs, "loop")), say=lambda m: None) as hub,
        node("session") as s,
        node("view") as v,
        node("monitor") as m,
    ):
        panel = SessionPanel(s, rig, pilot, "P01", unblind={"red": "iampdm", "green": "rbdm", "blue": "nia"})
        page = Feed(v, rig, (*PARTICIPANT, "unblinded", "health"))  # the page asks for the key and the loop's health
        monitor, states = Feed(m, rig, MONITOR), m.declare_subscriber(keys.session_state, bus.fifo(1024))
        pose = {"state": v.declare_publisher(keys.session_state), "command": v.declare_queryable(keys.session_command)}
        time.sleep(0.5)  # declarations reach the hub (or are refused there)
        trial = {"trial_id": "P01-t001a1", "idx": 0, "block": 1, "scenario": "crossing", "color": "red", "attempt": 1}
        panel.state("trial", trial, "Cross when you want to.", done=0, total=3)
        vehicle = hub.declare_publisher(keys.vehicle)
        hub.put(keys.health("loop"), encode_json({"node": "loop", "deadline_misses": 0}))
        for k in range(30):
            pose["state"].put(b'{"v": 1, "phase": "done"}')  # the page poses as the session
            vehicle.put(encode_vehicle(VehicleMessage(k, time.monotonic(), k, "running", "red", *[1.0] * 9)))
            time.sleep(0.02)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and not (
            page.vehicle and page.state and monitor.unblinded and monitor.progress
        ):
            page.poll(time.monotonic())
            monitor.poll(time.monotonic())
            time.sleep(0.05)
        time.sleep(1.2)  # one more republication: the key would have reached the page by now
        page.poll(time.monotonic())
        monitor.poll(time.monotonic())
        # the buttons are the monitor's, and only the session answers them (no second reply from the page)
        panel.listen(("pause",))  # as a prompt of the session does
        assert bus.request(m, keys.session_command, {"command": "pause"}, timeout=3.0, who="the session")["ok"]
        assert panel.commands.get(timeout=1.0) == "pause"
        with pytest.raises(ConnectionError, match="no reply"):
            bus.request(v, keys.session_command, {"command": "quit"}, timeout=2.0, who="the session")
        got = {}
        asking = threading.Thread(
            target=lambda: got.update(value=panel.ask("quick", "After the block", 1, safe, "red", "Safe?", 1, 3))
        )
        asking.start()
        answer = {"v": 1, "questionnaire": "quick", "block": 1, "item": "safe", "color": "red"}
        answer["nonce"] = heard_nonce(v, keys, "safe:red")  # what the page hears, and the monitor cannot
        with pytest.raises(ConnectionError, match="no reply"):  # the monitor cannot answer for the participant
            bus.request(m, keys.session_answer, {**answer, "value": 15}, timeout=2.0, who="the session")
        replies = []
        answering = threading.Thread(
            target=lambda: replies.append(
                bus.request(v, keys.session_answer, {**answer, "value": 4}, 5.0, "the session")
            )
        )
        answering.start()
        asking.join(5.0)
        panel.stored("safe:red")
        answering.join(5.0)
        panel.close()
        heard_states = [decode_json(x.payload.to_bytes())["phase"] for x in iter(states.try_recv, None)]
        page_heard = [q.payload.to_bytes() for q in iter(pose["command"].try_recv, None)]
    assert got == {"value": 4} and replies and replies[0]["ok"]
    assert page.vehicle is not None and monitor.vehicle is not None
    # the page's forged "done" reached no one (an "idle" the panel republished before its trial state may)
    assert "trial" in heard_states and set(heard_states) <= {"idle", "trial"}
    assert not any(b"pause" in q for q in page_heard)  # the monitor's button never reached the page's queryable
    assert page.state["trial"]["color"] == "red" and "algorithm" not in str(page.state)
    assert "P01" not in str(page.state) and monitor.progress["participant"] == "P01"  # the id is the monitor's
    assert page.unblinded == {} and monitor.unblinded["algorithm"] == "iampdm"
    assert page.health == {} and monitor.health["node"] == "loop"  # the loop's health is the monitor's
    assert not page.rejected and not monitor.rejected, (page.rejected, monitor.rejected)


def test_on_a_secure_rig_each_role_announces_only_its_own_readiness_and_the_session_hears_it(certs):
    """Readiness tokens pass the hub's access control like any message: the session hears the
    loop's, a view's and a device's, and none that a role may not give (a view posing as the loop)."""
    rig, endpoint = f"r{os.getpid()}x{random.randrange(1 << 30)}", f"tls/127.0.0.1:{free_port()}"
    keys = bus.Keys(rig)
    node = lambda role: bus.session(  # noqa: E731
        bus.Endpoints.node([endpoint], tls=tls(certs, role)), wait=30.0, say=lambda m: None
    )
    with (
        bus.session(bus.Endpoints.hub([endpoint], tls=tls(certs, "loop")), say=lambda m: None) as hub,
        node("session") as s,
        node("view") as v,
        node("device") as d,
        node("monitor") as m,
        node("view") as page,
    ):
        heard = bus.readiness(s, keys)
        spy = bus.readiness(page, keys)  # a participant's page may not watch the rig's processes
        tokens = [bus.announce(hub, keys, "loop"), bus.announce(v, keys, "view-participant")]
        tokens += [bus.announce(d, keys, "bridge-vive"), bus.announce(m, keys, "view-monitor")]
        tokens += [bus.announce(v, keys, "loop-forged"), bus.announce(d, keys, "view-monitor")]
        tokens += [bus.announce(m, keys, "loop")]  # a monitor posing as the loop: refused, so one token of 'loop'
        tokens += [bus.announce(v, keys, "view-participant-2")]  # pedestrian 2's page, a token of its own
        time.sleep(1.0)
        changes = bus.ready_changes(heard)
        assert sorted(changes) == [
            ("bridge-vive", True),
            ("loop", True),
            ("view-monitor", True),
            ("view-participant", True),
            ("view-participant-2", True),
        ]
        assert bus.ready_changes(spy) == []
        for t in tokens:
            t.undeclare()
