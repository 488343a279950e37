"""Integration over real Zenoh on loopback, in separate processes: the loop node,
simulated participants, a recorder, and this test process as a third observer."""

import itertools
import os
import random
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiment.study.recorder import Recorder
from experiment.study.store import Store
from experiment.wire import bus
from experiment.wire.bus import ask, free_port
from experiment.wire.messages import (
    JoystickMessage,
    TrackerMessage,
    decode_json,
    decode_vehicle,
    encode_joystick,
    encode_json,
    encode_tracker,
)
from tests.conftest import Rig, own_misses

ROOT = Path(__file__).resolve().parents[2]


class LoopRig(Rig):
    """The conftest's :class:`Rig` with a loop node of its own on a free port, and helpers to add
    simulated participants and talk to the loop."""

    def __init__(self, tmp: Path):
        super().__init__(tmp)
        self.name = f"t{os.getpid()}x{random.randrange(1 << 30)}"
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.loop = self.start("loop", "--rig", self.name, "--listen", self.endpoint)

    def participant(self, scenario: str, seed: int = 1, *extra: str) -> subprocess.Popen:
        args = ("--scenario", scenario, "--seed", str(seed), "--rig", self.name, "--connect", self.endpoint)
        return self.start("sim-participant", *args, *extra)

    def session(self):
        return bus.session(bus.Endpoints.node([self.endpoint]), wait=30.0, say=lambda m: None)


@pytest.fixture
def rig(tmp_path):
    r = LoopRig(tmp_path)
    try:
        yield r
    finally:
        codes = r.stop()
    assert all(c == 0 for c in codes), f"a node did not exit cleanly: {codes}\n{r.logs()}"


def start(s, rig: LoopRig, **req) -> dict:
    """Start a trial once the participant's samples flow (the loop refuses before)."""
    deadline = time.monotonic() + 30.0
    while True:
        reply = ask(s, bus.Keys(rig.name), {"command": "start", **req}, timeout=30.0)
        if reply["ok"] or "stale" not in reply or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert reply["ok"], reply
    return reply


def wait_event(rec: Recorder, name: str, timeout: float, seen: list) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        seen.extend(rec.poll())
        for e in seen:
            if e["event"] == name:
                return e
        time.sleep(0.05)
    raise AssertionError(f"no '{name}' event within {timeout} s; saw {[e['event'] for e in seen]}")


def test_a_trial_over_zenoh_with_a_simulated_participant(rig, tmp_path, witness):
    rig.participant("crossing", 1)
    with rig.session() as s, Store(tmp_path / "store.sqlite", create=True) as store:
        vehicle = s.declare_subscriber(bus.Keys(rig.name).vehicle, bus.fifo(100_000))
        rec = Recorder(s, rig.name, store)
        request = {"algorithm": "rbdm", "scenario": "crossing", "color": "green", "geometry": {"veh_start": 45.0}}
        rec.expect("T1", start(s, rig, trial_id="T1", **request)["key"])  # 45 m: a trial of 9 s, not 14 s
        seen: list = []
        ended = wait_event(rec, "trial_ended", 60.0, seen)
        time.sleep(0.3)
        rec.poll()
        assert ended["end"] == "complete" and ended["flags"] == []
        assert 4.0 < ended["metrics"]["T_end"] < 30.0
        ticks = store.ticks("T1")
        assert len(ticks) == ended["ticks"] and [r.tick for r in ticks] == list(range(len(ticks)))
        assert any(r.y_ped < -1.75 for r in ticks)  # the simulated person crossed in front of the car
        states = []
        while (sample := vehicle.try_recv()) is not None:
            states.append(decode_vehicle(sample.payload.to_bytes()))
        running = [m for m in states if m.state == "running"]
        assert len(running) >= 0.95 * len(ticks) and {m.color for m in running} == {"green"}
        assert all(m.seq > p.seq for p, m in itertools.pairwise(states))
        stats = ask(s, bus.Keys(rig.name), {"command": "stats"})
        assert stats["inputs"]["tracker"]["device"] == "sim"
        started = next(e["monotonic"] for e in seen if e["event"] == "trial_started")
        assert own_misses(stats, witness) == [], f"trial started at {started}; slowest ticks {stats['slowest_ticks']}"


def test_iampdm_with_a_decision_delay_solves_beside_the_ticks_keeps_every_deadline_and_replays(rig, tmp_path, witness):
    """A 40-iteration warm solve takes ~12 ms: within its tick, a miss; on the decider thread,
    applied two ticks later, none — and the same ticks as a headless replay."""
    from experiment.replay.replay import Recording, replay

    rig.participant("crossing", 3)
    request = {"trial_id": "D1", "algorithm": "iampdm", "scenario": "crossing", "color": "blue"}
    request |= {"geometry": {"veh_start": 45.0}, "trial": {"timeout": 25.0, "decision_delay": 2}}
    with rig.session() as s, Store(tmp_path / "store.sqlite", create=True) as store:
        rec = Recorder(s, rig.name, store)
        before = ask(s, bus.Keys(rig.name), {"command": "stats", "reset": True})
        rec.expect("D1", start(s, rig, **request)["key"])
        seen: list = []
        ended = wait_event(rec, "trial_ended", 60.0, seen)
        time.sleep(0.3)
        rec.poll()
        stats = ask(s, bus.Keys(rig.name), {"command": "stats"})
        ticks = store.ticks("D1")
    assert before["ok"] and ended["end"] == "complete" and len(ticks) == ended["ticks"]
    assert all(r.tick % 9 == 2 for r in ticks if r.decided) and sum(r.decided for r in ticks) > 20
    assert own_misses(stats, witness) == [], str((stats["miss_windows"], stats["slowest_ticks"][:6]))
    r = replay(Recording("", "D1", {"command": "start", **request}, ticks, ended["end"]))
    assert r.identical, (r.first, r.differing_fields)


@pytest.mark.realtime  # the drift of trial time against the clock is the measurement
def test_a_stopped_loop_process_catches_up_so_trial_time_stays_wall_time(rig):
    """SIGSTOP freezes the loop node for 0.3 s, as an overloaded machine might: the ticks it
    missed are simulated, so the vehicle's trial time keeps pace with the clock."""
    rig.participant("remaining", 5)
    with rig.session() as s:
        keys = bus.Keys(rig.name)
        vehicle = s.declare_subscriber(keys.vehicle, bus.fifo(100_000))
        start(s, rig, trial_id="T5", algorithm="nia", scenario="remaining")
        time.sleep(1.0)
        os.kill(rig.loop.pid, signal.SIGSTOP)
        time.sleep(0.3)
        os.kill(rig.loop.pid, signal.SIGCONT)
        time.sleep(1.0)
        status = ask(s, keys, {"command": "status"})
        ask(s, keys, {"command": "stop", "reason": "test"})
        states = []
        while (sample := vehicle.try_recv()) is not None:
            states.append(decode_vehicle(sample.payload.to_bytes()))
    running = [m for m in states if m.state in ("running", "minimal_risk")]
    first = running[0]
    drift = [(m.t - first.t) - (m.t_src - first.t_src) for m in running]  # trial time minus wall time
    assert running[-1].t_src - first.t_src > 2.0
    assert max(abs(d) for d in drift) < 1.5 / 90, max(drift, key=abs)
    assert 20 <= status["ticks_simulated"] <= 40 and status["deadline_misses"] >= 20


def _garbage(rng: random.Random, k: int, kind: str) -> bytes:
    good = (
        encode_tracker(TrackerMessage(1, 0.0, 0.0, 2.0, 1.0, 1.0, 0.0, 0.0, 0.0))
        if kind == "tracker"
        else encode_joystick(JoystickMessage(1, 0.0, 0.5))
    )
    choice = k % 6
    if choice == 0:
        return bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 120)))
    if choice == 1:
        return good[: rng.randrange(0, len(good))]
    if choice == 2:
        return good[:4] + struct.pack("<H", 99) + good[6:]  # wrong schema version
    if choice == 3:
        return (
            encode_tracker(TrackerMessage(10**9 + k, 0.0, float("nan"), 2.0, 1.0, 1.0, 0.0, 0.0, 0.0))
            if kind == "tracker"
            else encode_joystick(JoystickMessage(10**9 + k, 0.0, 7.0))
        )
    if choice == 4:
        return good  # sequence number 1: out of order after the participant's
    return b"HILT" + bytes(rng.getrandbits(8) for _ in range(len(good) - 4))


def test_fuzzed_inputs_are_rejected_and_counted_without_missing_a_deadline(rig, witness):
    rig.participant("crossing", 3)
    n = 10_000
    with rig.session() as s:
        keys = bus.Keys(rig.name)
        # IAMPDM's solves beside the ticks (a decision delay): what is timed here is the junk's cost
        start(s, rig, trial_id="T3", algorithm="iampdm", scenario="crossing", trial={"decision_delay": 2})
        time.sleep(1.0)
        before = ask(s, keys, {"command": "stats", "reset": True})
        pubs = {kind: s.declare_publisher(getattr(keys, kind)("sim")) for kind in ("tracker", "joystick")}
        rng = random.Random(0)
        for k in range(n):
            for kind, pub in pubs.items():
                pub.put(_garbage(rng, k, kind))
            if k % 500 == 499:
                time.sleep(0.01)
        deadline = time.monotonic() + 10.0  # the loop takes 64 samples a tick: a flood waits its turn
        while (after := ask(s, keys, {"command": "stats"}))["inputs_waiting"] and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(0.6)
        after = ask(s, keys, {"command": "stats"})
        assert after["trial"] == "T3", "the trial must still be running"
        assert after["inputs_overflowed"] == 0
        for kind in ("tracker", "joystick"):
            assert after["rejected"][kind] - before["rejected"][kind] == n, after["inputs"][kind]
        assert own_misses(after, witness) == [], str((after["miss_windows"], after["slowest_ticks"][:6]))
        assert after["inputs"]["tracker"]["accepted"] > before["inputs"]["tracker"]["accepted"] + 45


@pytest.mark.realtime  # the ticks between the last sample and the brake are the measurement
def test_a_silent_tracker_brakes_within_a_tick_flags_the_trial_and_stores_an_event(rig, tmp_path):
    rig.participant("remaining", 4, "--stop-tracker-after", "2.0")
    with rig.session() as s, Store(tmp_path / "store.sqlite", create=True) as store:
        rec = Recorder(s, rig.name, store)
        rec.expect(
            "T4", start(s, rig, trial_id="T4", algorithm="rbdm", scenario="remaining", trial={"timeout": 5.0})["key"]
        )
        seen: list = []
        ended = wait_event(rec, "trial_ended", 30.0, seen)
        time.sleep(0.3)
        rec.poll()
    assert "watchdog:tracker" in ended["flags"]
    with Store(tmp_path / "store.sqlite") as store:  # as stored, read back by a new connection
        events = [e["event"] for e in store.events("T4")]
        ticks = store.ticks("T4")
    assert "watchdog" in events and "trial_ended" in events
    first_stale = next(i for i, r in enumerate(ticks) if r.stale)
    last_fresh = max(i for i, r in enumerate(ticks[:first_stale]) if r.tracker_t != ticks[i - 1].tracker_t)
    # silence > 100 ms, at 90 Hz: the 10th tick after the last sample (one tick of slack for arrival jitter)
    assert 9 <= first_stale - last_fresh <= 11, (first_stale, last_fresh)
    assert ticks[first_stale].status == "watchdog:tracker" and ticks[first_stale].a_cmd < 0
    assert all(r.a_cmd <= 0 for r in ticks[first_stale:])
    assert ticks[-1].v_veh < ticks[first_stale].v_veh


@pytest.mark.slow
@pytest.mark.parametrize("busy", [0, 2])
def test_ten_minutes_of_iampdm_with_a_participant_in_another_process(rig, witness, busy):
    """With ``busy`` loops at ``nice -n 19`` beside it (a lab PC's other work), IAMPDM solving
    beside the ticks (a protocol's default decision_delay: 2): not one deadline missed of its own."""
    rig.participant("delayed_crossing", 10)
    spin = [subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
    try:
        with rig.session() as s:
            keys = bus.Keys(rig.name)
            t0 = time.monotonic()
            k = 0
            while time.monotonic() - t0 < 600:
                status = ask(s, keys, {"command": "status"})
                if status["trial"] is None:
                    k += 1
                    request = {"algorithm": "iampdm", "scenario": "delayed_crossing", "trial": {"decision_delay": 2}}
                    start(s, rig, trial_id=f"L{k}", **request)
                time.sleep(0.5)
            st = ask(s, keys, {"command": "stats"}, timeout=30.0)
    finally:
        for p in spin:
            p.kill()
            p.wait()
    print({k: st[k] for k in ("ticks", "deadline_misses", "compute_ms", "lateness_ms", "trials_run", "slowest_ticks")})
    assert st["ticks"] >= 600 * 90 * 0.99 and own_misses(st, witness) == [] and st["trials_run"] >= 20


@pytest.mark.slow
@pytest.mark.realtime
def test_the_live_preflight_with_a_simulated_participant_passes_20_times_in_20(tmp_path):
    """As ``experiment run --inputs sim`` starts: a fresh loop node and participant each time."""
    from experiment.study.live import preflight

    failures = []
    for i in range(20):
        (tmp_path / str(i)).mkdir()
        rig = LoopRig(tmp_path / str(i))
        try:
            rig.participant("follow", i)
            said: list[str] = []
            with rig.session() as s:
                if not preflight(s, rig.name, True, said.append):
                    failures.append(said)
        finally:
            assert all(c == 0 for c in rig.stop()), rig.logs()
    assert not failures, failures


# -- What holds no deadline: these share the machine --------------------------------------------


def _sockets_of(pid: int) -> set[str]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def _net_table(name: str) -> list[tuple[str, str, str]]:
    rows = []
    for line in Path(f"/proc/net/{name}").read_text().splitlines()[1:]:
        parts = line.split()
        rows.append((parts[1], parts[3], parts[9]))  # local address, state, inode
    return rows


def test_default_config_listens_on_loopback_only_and_sends_no_multicast(rig, tmp_path):
    rig.participant("remaining", 2)
    rig.start("record", "--rig", rig.name, "--connect", rig.endpoint, "--out", str(tmp_path / "r.sqlite"))
    with rig.session() as s:
        start(s, rig, trial_id="T2", algorithm="nia", scenario="remaining")
        time.sleep(2.0)
        pids = [p.pid for p in rig.procs] + [os.getpid()]
        owned = set().union(*(_sockets_of(pid) for pid in pids))
        listening, udp = [], []
        for table in ("tcp", "tcp6"):
            listening += [local for local, state, inode in _net_table(table) if inode in owned and state == "0A"]
        for table in ("udp", "udp6"):
            udp += [local for local, _, inode in _net_table(table) if inode in owned]
        assert listening, "the loop node should listen"
        assert all(local.split(":")[0] == "0100007F" for local in listening), listening  # 127.0.0.1
        assert udp == [], f"UDP sockets (scouting/multicast) opened: {udp}"
        ask(s, bus.Keys(rig.name), {"command": "stop", "reason": "test"})


def test_bad_control_requests_get_a_clear_reply_and_the_loop_stays_up(rig):
    with rig.session() as s:
        keys = bus.Keys(rig.name)
        r = ask(s, keys, {"command": "start", "algorithm": "mpc"}, timeout=30.0)
        assert not r["ok"] and "allowed: iampdm, rbdm, nia" in r["error"]
        r = ask(s, keys, {"command": "start", "algorithm": "rbdm", "parameters": {"tau_rb": "soon"}})
        assert not r["ok"] and "tau_rb" in r["error"]
        r = ask(s, keys, {"command": "start", "algorithm": "nia", "trial": {"rate": 120}, "require_inputs": False})
        assert not r["ok"] and "120 Hz, but this loop node runs at 90 Hz" in r["error"]
        assert r["code"] == "bad_request"
        r = ask(s, keys, {"command": "dance"})
        assert not r["ok"] and "allowed: start, stop, status" in r["error"] and r["code"] == "unknown_command"
        r = ask(s, keys, {"command": "stop"})
        assert (r["ok"], r["code"]) == (False, "not_running")
        raw = bus.query(s, keys.trial_control, encode_json({"command": "status"})[:-1] + b', "v": true}', 5.0)
        assert raw and decode_json(raw[0])["code"] == "malformed"  # v: true is not version 1
        assert "Error" not in decode_json(raw[0])["error"]  # no Python in what a client reads
        assert bus.query(s, keys.trial_control, b"\xff\x00not json", 5.0)
        assert ask(s, keys, {"command": "status"})["ok"]
