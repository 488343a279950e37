"""The rig in a lab's LSL chain, over real liblsl and real Zenoh on loopback: a simulated mocap
system (a Y-up stream at 120 Hz) and a pedal drive a live trial through ``bridge lsl``; the rig's
outlet (``lsl-out``) is recorded with the mocap stream by a LabRecorder stand-in into an XDF file;
``import-xdf`` lines the markers up with the participant's stored trial."""

import json
import math
import os
import random
import re
import threading
import time

import jsonschema
import numpy as np
import pandas as pd
import pytest

from experiment.lab.lsl import use_lsl_config
from experiment.study.protocol import load_protocol
from experiment.study.recorder import Recorder
from experiment.study.registry import create_participant
from experiment.study.store import open_participant
from experiment.wire import bus
from experiment.wire.bus import ask, free_port
from tests.conftest import ROOT, run_main, tiny_protocol
from tests.lab.xdf_writer import Recorder as XdfRecorder

use_lsl_config("machine")  # before this process's first LSL call, as every command of the rig does
pylsl = pytest.importorskip("pylsl")

pytestmark = pytest.mark.realtime  # it measures latency: the machine to itself

RATE = 120.0  # [Hz] the simulated mocap system
START_Y = 4.25  # [m] the room's y of the start mark (the default calibration: y_ped = room y)


class Mocap:
    """A Y-up motion-capture system (OptiTrack's axes) with one rigid body, and a pedal: the
    participant stands on the start mark, then walks across at 1.4 m/s once ``walk`` is set."""

    def __init__(self, uid: str):
        info = pylsl.StreamInfo(f"mocap-{uid}", "MoCap", 7, RATE, "float32", f"mocap-{uid}")
        self.mocap = pylsl.StreamOutlet(info)
        self.pedal = pylsl.StreamOutlet(pylsl.StreamInfo(f"pedal-{uid}", "Pedal", 1, RATE, "float32", f"pedal-{uid}"))
        self.walk, self.stop = threading.Event(), threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        t0, k, y, walked = pylsl.local_clock(), 0, START_Y, None
        while not self.stop.is_set():
            deadline = t0 + k / RATE
            while (left := deadline - pylsl.local_clock()) > 0:
                time.sleep(left)
            now = pylsl.local_clock()
            if self.walk.is_set():
                walked = now if walked is None else walked
                y = START_Y - 1.4 * (now - walked)
            # room (x, y, z up) -> Y-up mocap (X, Y up, Z = -room y): the bridge maps x,-z,y back
            self.mocap.push_sample([0.3, 1.0, -y, 1.0, 0.0, 0.0, 0.0], now)
            self.pedal.push_sample([1.0], now)
            k += 1


@pytest.fixture
def lab(rig, tmp_path):
    uid = f"{os.getpid()}x{random.randrange(1 << 30)}"
    name, endpoint = f"l{uid}", f"tcp/127.0.0.1:{free_port()}"
    mocap = Mocap(uid)
    rig.start("loop", "--rig", name, "--listen", endpoint, "--no-preload", log="loop.log")
    rig.start(
        "bridge", "lsl", "--tracker", f"mocap-{uid}", "--joystick", f"type='Pedal' and name='pedal-{uid}'",
        "--axes", "x,-z,y", "--rig", name, "--connect", endpoint, log="bridge.log",
    )  # fmt: skip
    rig.start("lsl-out", "--rig", name, "--connect", endpoint, log="lsl-out.log")
    try:
        yield name, endpoint, uid, mocap
    finally:
        mocap.stop.set()


def _resolve(name: str) -> object:
    found = pylsl.resolve_byprop("name", name, 1, 30.0)
    assert found, f"no LSL stream {name}"
    return found[0]


def test_a_mocap_stream_drives_a_trial_recorded_to_xdf_and_imported_onto_the_trial(lab, rig, tmp_path):
    name, endpoint, uid, mocap = lab
    data = tmp_path / "data"
    pid = create_participant(data, load_protocol(tiny_protocol(tmp_path)), "L1")
    with open_participant(data, pid) as store:
        first = store.trials()[0]
    infos = [_resolve(f"hil-{name}-state"), _resolve(f"hil-{name}-markers"), _resolve(f"mocap-{uid}")]
    xdf = tmp_path / "session.xdf"
    recorder = XdfRecorder(xdf, infos)
    keys = bus.Keys(name)
    with (
        bus.session(bus.Endpoints.node([endpoint]), wait=30.0, say=lambda m: None) as s,
        open_participant(data, pid) as store,
    ):
        rec = Recorder(s, name, store)
        health = s.declare_subscriber(keys.health("bridge-lsl"), bus.fifo(64))
        state = s.declare_publisher(keys.session_state)
        deadline = time.monotonic() + 60
        while True:  # the bridge's samples reach the loop: its start is no longer refused as stale
            req = {"command": "start", "algorithm": "rbdm", "scenario": first["scenario"], "color": first["color"]}
            reply = ask(s, keys, {**req, "trial_id": first["trial_id"], "trial": {"timeout": 5.0}}, timeout=30.0)
            if reply["ok"] or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        assert reply["ok"], (reply, rig.logs())
        rec.expect(first["trial_id"], reply["key"])
        time.sleep(1.0)
        mocap.walk.set()
        events, ended = [], None
        while ended is None and time.monotonic() < deadline + 30:
            events += rec.poll()
            ended = next((e for e in events if e["event"] == "trial_ended"), None)
            time.sleep(0.05)
        assert ended is not None, rig.logs()
        time.sleep(0.5)
        events += rec.poll()
        for phase in ("questionnaire", "after_trial"):  # the session's state, as it publishes it
            state.put(json.dumps({"v": 1, "seq": 1, "phase": phase, "questionnaire": "quick", "block": 1}).encode())
            time.sleep(0.3)
        stats = ask(s, keys, {"command": "stats"})
        bridge = [json.loads(h.payload.to_bytes()) for h in iter(health.try_recv, None)]
        ticks = store.ticks(first["trial_id"])
        store.set_trial(first["trial_id"], "complete", end_reason=ended["end"], ticks=len(ticks))
    time.sleep(0.5)
    recorder.close()

    started = next(e for e in events if e["event"] == "trial_started")
    assert len(ticks) == ended["ticks"] and ticks, "every tick stored"
    # the mapping: room y from the Y-up stream's -Z, the participant's walk seen by the loop
    assert abs(ticks[0].tracker_y - START_Y) < 0.01 and ticks[-1].tracker_y < START_Y - 1.0, ticks[-1]
    assert all(r.joystick == 1.0 for r in ticks[5:])
    # push -> the tick that used the sample: its age at the tick, on the loop's clock
    age = np.array([(started["monotonic"] + r.t) - r.tracker_t for r in ticks if math.isfinite(r.tracker_t)]) * 1e3
    median, p99 = float(np.median(age)), float(np.percentile(age, 99))
    print(f"\nLSL push -> loop tick: median {median:.2f} ms, p99 {p99:.2f} ms, max {age.max():.2f} ms "
          f"({age.size} ticks); push -> arrival at the loop {stats['latency_ms']}")  # fmt: skip
    (tmp_path.parent / "lsl_latency.json").write_text(json.dumps({"median": median, "p99": p99, "n": int(age.size)}))
    assert 0.0 <= median < 11.0 and p99 < 20.0, (median, p99)  # a 120 Hz sample waits at most one 90 Hz tick
    assert "stale" not in " ".join(ended["flags"]) and not any(f.startswith("watchdog") for f in ended["flags"])

    assert bridge and bridge[-1]["inputs"]["tracker"]["published"] > 0, bridge  # its health, as WIRE.md has it
    for h in bridge:
        jsonschema.validate(h, json.loads((ROOT / "docs" / "schemas" / "bridge-health.schema.json").read_text()))

    rc = run_main("import-xdf", xdf, "--participant", pid, "--data", data)
    assert "1 trial(s) lined up" in rc.stdout, rc
    folder = data / pid / "xdf"
    trials = pd.read_csv(folder / "xdf_trials.csv")
    markers = pd.read_csv(folder / "xdf_markers.csv")
    mocap_rows = pd.read_csv(folder / f"xdf_mocap_{uid}.csv")
    assert len(trials) == 1 and trials["trial"][0] == first["trial_id"]
    assert abs(trials["end_error_ms"][0]) < 1.0 and abs(trials["clock_offset_ms"][0]) < 1.0, trials.to_dict()
    mine = markers[markers["trial"] == first["trial_id"]]
    kinds = set(mine["marker"])
    assert {"trial_start", "trial_end", "vehicle_state", "decision"} <= kinds, kinds
    start = mine[mine["marker"] == "trial_start"].iloc[0]
    assert abs(start["t"]) < 1e-3 and json.loads(start["data"])["color"] == first["color"]
    end = mine[mine["marker"] == "trial_end"].iloc[0]
    assert abs(end["t"] - ended["t"]) < 1e-3
    tick_t = np.array([*(r.t for r in ticks), ended["t"]])  # the ticks, and the one that ended the trial
    for _, m in mine.iterrows():  # every marker of the trial on one of its ticks, within 1 ms
        assert np.min(np.abs(tick_t - m["t"])) < 1e-3, m.to_dict()
    assert {"questionnaire_start", "questionnaire_end"} <= set(markers["marker"])
    assert len(mocap_rows) > 0.9 * RATE * ended["t"] and mocap_rows["t"].between(0, ended["t"] + 1e-3).all()
    words = set(re.findall(r"[a-z]+", " ".join(markers["marker"]) + " ".join(markers["data"]).lower()))
    assert not words & {"iampdm", "rbdm", "nia", "algorithm"}, words  # the blinded marker stream

    out = tmp_path / "export"
    run_main("export", pid, "--data", data, "--out", out)
    assert (out / "xdf_markers.csv").is_file() and (out / f"xdf_mocap_{uid}.csv").is_file()
