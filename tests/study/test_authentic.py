"""Trial data that cannot be forged, in the default loopback rig: a rogue on the bus
publishes forged trial_ended events and tick batches for the session's trial ids while a
real-time session runs; none of it is stored, and every trial is complete with its own ticks."""

import os
import random
import secrets
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from experiment.core.loop import TickRecord
from experiment.study.store import open_participant, trial_id
from experiment.wire import bus
from experiment.wire.bus import ask, free_port
from experiment.wire.messages import encode_json, seal
from tests.conftest import run_main, tiny_protocol

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _forge(s, keys: bus.Keys, pid: str, stop: threading.Event) -> int:
    """What the attacker of issue #11 sent: complete trials of 9 ticks, T_end 999 s, x_veh 12345."""
    fields = list(TickRecord._fields)
    row = [0.0] * len(fields)
    row[fields.index("x_veh")], row[fields.index("status")], row[fields.index("stale")] = 12345.0, "mpc", ""
    n = 0
    while not stop.is_set():
        for idx in range(3):
            tid = trial_id(pid, idx, 1)
            rows = [[k, *row[1:]] for k in range(9)]
            batch = encode_json({"trial_id": tid, "batch": 0, "fields": fields, "rows": rows})
            s.put(keys.trial_ticks, batch)  # no seal
            s.put(keys.trial_ticks, batch, attachment=seal(secrets.token_bytes(32), batch))  # a wrong one
            ended = {"event": "trial_ended", "trial_id": tid, "t": 999.0, "end": "complete", "ticks": 9}
            ended |= {"batches": 1, "metrics": {"T_end": 999.0, "TTC_avg": 1.0, "DST_avg": 1.0}, "flags": []}
            s.put(keys.trial_events, encode_json(ended))
            n += 3
        time.sleep(0.02)
    return n


def test_forged_ticks_and_trial_ended_events_are_rejected_counted_and_never_stored(tmp_path, cli):
    tiny = tiny_protocol(tmp_path)
    tiny.write_text(tiny.read_text().replace("veh_start: 45.0", "veh_start: 30.0"))  # 7 s trials
    run_main("participant", "new", "--protocol", str(tmp_path / "tiny.yaml"), "--id", "A1", "--data", str(tmp_path))
    rig, endpoint = f"a{os.getpid()}x{random.randrange(1 << 30)}", f"tcp/127.0.0.1:{free_port()}"
    loop = subprocess.Popen(
        [sys.executable, "-m", "experiment", "loop", "--rig", rig, "--listen", endpoint],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    stop, sent = threading.Event(), []
    try:
        with bus.session(bus.Endpoints.node([endpoint]), wait=30.0, say=lambda m: None) as s:
            keys = bus.Keys(rig)
            ask(s, keys, {"command": "status"}, timeout=60.0)
            forger = threading.Thread(target=lambda: sent.append(_forge(s, keys, "A1", stop)))
            forger.start()
            time.sleep(0.5)  # forgeries are on the bus before the first real trial
            args = ("run", "A1", "--inputs", "sim", "--connect", endpoint, "--rig", rig, "--no-view")
            out = cli(*args, "--data", str(tmp_path), timeout=300).stdout
            stop.set()
            forger.join()
    finally:
        loop.send_signal(signal.SIGINT)
        loop.wait(15)
    assert sent and sent[0] > 100
    assert "session complete: 3 of 3 trials" in out, out
    assert "rejected, never stored" in out and "forged" in out and "unknown_trial" in out
    with open_participant(tmp_path, "A1") as st:
        trials = [t for t in st.trials() if t["status"] == "complete"]
        assert len(trials) == 3
        for t in trials:
            ticks = st.ticks(t["trial_id"])
            assert t["ticks"] == len(ticks) > 9 and [r.tick for r in ticks] == list(range(len(ticks)))
            assert max(r.x_veh for r in ticks) <= 80.0 and t["T_end"] < 60.0
            ended = [e for e in st.events(t["trial_id"]) if e["event"] == "trial_ended"]
            assert len(ended) == 1 and ended[0]["ticks"] == len(ticks)  # only the loop node's own
        rejected = [e for e in st.events() if e["event"] == "messages_rejected"]
        assert rejected and rejected[-1]["forged"] > 0
        assert st.con.execute("SELECT count(*) FROM ticks WHERE x_veh = 12345").fetchone()[0] == 0


def test_a_second_node_answering_trial_control_is_an_impostor_and_is_not_trusted():
    endpoint, keys = f"tcp/127.0.0.1:{free_port()}", bus.Keys(f"i{os.getpid()}")
    with (
        bus.session(bus.Endpoints.hub([endpoint]), say=lambda m: None) as hub,
        bus.session(bus.Endpoints.node([endpoint]), say=lambda m: None) as rogue,
        bus.session(bus.Endpoints.node([endpoint]), say=lambda m: None) as session,
    ):
        for node, name in ((hub, "loop"), (rogue, "impostor")):
            node.declare_queryable(
                keys.trial_control,
                lambda q, name=name: q.reply(keys.trial_control, encode_json({"ok": True, "node": name})),
            )
        time.sleep(0.3)
        with pytest.raises(ConnectionError, match="2 nodes answer on"):
            ask(session, keys, {"command": "status"})


def test_a_sealed_event_that_comes_before_its_key_is_held_then_verified_and_an_unknown_one_rejected(tmp_path):
    """The start reply (with the key) and the trial's first events travel different paths;
    trial_started often comes first. The recorder holds it until the key comes (or HOLD
    passes), so nothing sealed is lost to the order of arrival and nothing unsealed is kept."""
    from experiment.study.recorder import Recorder
    from experiment.study.store import Store

    ep, keys = f"tcp/127.0.0.1:{free_port()}", bus.Keys(f"h{os.getpid()}")
    key = secrets.token_bytes(32)
    quiet = {"say": lambda m: None}
    with (
        bus.session(bus.Endpoints.hub([ep]), **quiet) as loop,
        bus.session(bus.Endpoints.node([ep]), **quiet) as s,
        Store(tmp_path / "store.sqlite", create=True) as store,
    ):
        rec = Recorder(s, keys.rig, store, hold=0.5)
        time.sleep(0.3)  # the subscribers are matched
        for tid in ("T1", "T2"):  # T1's key will come, T2's never
            started = encode_json({"event": "trial_started", "trial_id": tid, "t": 0.0, "fields": [], "scenario": "x"})
            loop.put(keys.trial_events, started, attachment=seal(key, started))
        time.sleep(0.2)
        before = rec.poll()  # both held: no key yet
        held = dict(rec.rejected)
        rec.expect("T1", key.hex())
        after = rec.poll()
        time.sleep(0.6)
        rec.poll()  # T2's hold is over
        stored = [e["trial_id"] for e in store.events()]
        rec.close()
    assert before == [] and held == {}
    assert [e["trial_id"] for e in after] == ["T1"] and stored == ["T1"]
    assert rec.rejected == {"unknown_trial": 1}
