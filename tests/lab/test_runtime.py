"""The loop's inputs, runner and real-time process. The loop node runs here on the in-process
bus (experiment.wire.memory) with a simulated clock; over real Zenoh, in its own process, in
tests/lab/test_nodes.py."""

import math
import os
import subprocess
import sys

import pytest

from experiment.lab.clock import Runner, SimClock
from experiment.wire.inputs import InputSlot, Watchdog, inputs_of, new_slots
from experiment.wire.messages import JoystickMessage, TrackerMessage, encode_joystick, encode_tracker


def tracker(seq, t=0.0, y=4.0):
    return encode_tracker(TrackerMessage(seq, t, 0.0, y, 1.0, 1.0, 0.0, 0.0, 0.0))


def test_slot_keeps_the_latest_valid_sample_and_counts_the_rest():
    slot, _ = new_slots()
    assert slot.offer("vive", tracker(1), 0.00)
    assert not slot.offer("vive", b"garbage", 0.01)
    assert not slot.offer("vive", tracker(1), 0.02)  # duplicate
    assert not slot.offer("vive", tracker(0), 0.02)  # out of order
    assert not slot.offer("other", tracker(5), 0.02)  # a second tracker is ignored, never mixed in
    assert slot.offer("vive", tracker(2, y=3.0), 0.03)
    assert slot.latest.y == 3.0 and slot.latest.seq == 2
    c = slot.counts()
    assert c["accepted"] == 2 and c["rejected"] == 3 and c["by_reason"] == {"size": 1, "duplicate": 1, "order": 1}
    assert c["ignored"] == {"other": 1} and c["device"] == "vive"


def test_slot_accepts_a_restarted_sender_after_a_silence():
    slot, _ = new_slots()
    slot.offer("vive", tracker(500), 0.0)
    assert slot.offer("vive", tracker(1), 2.0)


def test_one_spoofed_sequence_number_costs_the_real_tracker_two_samples_not_a_second():
    slot, _ = new_slots()
    t = 0.0
    for seq in range(1, 11):
        assert slot.offer("vive", tracker(seq, t), t)
        t += 1 / 90
    assert slot.offer("vive", tracker(2**64 - 1, t, y=9.0), t)  # one forged sample: valid, so taken
    taken = []
    for seq in range(11, 101):
        t += 1 / 90
        taken.append(slot.offer("vive", tracker(seq, t), t))
    assert taken[:2] == [False, False] and all(taken[2:])  # resynchronised on the third real sample
    assert slot.latest.seq == 100 and slot.counts()["resyncs"] == 1 and slot.counts()["by_reason"] == {"order": 2}


def test_a_replayed_or_duplicated_sample_never_resynchronises():
    slot, _ = new_slots()
    for k, seq in enumerate([1, 2, 3, 3, 3, 2, 3, 1, 1, 2, 4]):
        slot.offer("vive", tracker(seq), k / 90)
    assert slot.latest.seq == 4 and slot.counts()["resyncs"] == 0 and slot.accepted == 4


def test_named_device_only():
    slot = InputSlot("tracker", new_slots()[0].decode, device="vive2")
    assert not slot.offer("vive1", tracker(1), 0.0) and slot.offer("vive2", tracker(1), 0.0)


def test_watchdog_timeouts():
    tr, jo = new_slots()
    wd = Watchdog(0.1, 0.5)
    tr.offer("a", tracker(1), 1.0)
    jo.offer("a", encode_joystick(JoystickMessage(1, 1.0, 1.0)), 1.0)
    assert wd.stale(tr, jo, 1.099) == ""
    assert wd.stale(tr, jo, 1.11) == "tracker"
    assert wd.stale(tr, jo, 1.51) == "tracker+joystick"
    assert inputs_of(tr, jo, "tracker").stale == "tracker"


def test_runner_skips_missed_ticks_instead_of_bursting():
    clock = SimClock()
    runner = Runner(90.0, clock)
    seen = []

    def tick(k, now):
        seen.append(k)
        if k == 3:
            clock.t += 0.035  # a slow tick: it ends at 68.3 ms, past the deadlines of ticks 4 and 5

    runner.run(tick, max_ticks=8)
    assert seen == [0, 1, 2, 3, 6, 7, 8, 9]  # 4 and 5 skipped, not run late in a burst; 6 runs 1.6 ms late
    assert runner.timing.missed == 2 and runner.timing.overruns == 1 and runner.timing.deadline_misses == 3
    assert math.isclose(runner.timing.compute_ms.values().max(), 35.0)


def test_unnamed_slot_follows_a_new_device_only_after_the_old_one_fell_silent():
    slot, _ = new_slots()
    slot.offer("sim", tracker(10**9), 0.0)
    assert not slot.offer("other", tracker(1), 0.5)  # the followed device is alive: never mix
    assert slot.offer("other", tracker(1), 1.6)  # silent for over a second: follow the new one
    assert slot.device == "other" and slot.counts()["switches"] == 1


def test_a_stalled_tick_keeps_trial_time_equal_to_wall_time():
    """The runner skips the deadlines a stall swallowed; the loop node steps the trial once
    for each of them, so the vehicle is where it would be had the process not stalled."""
    from experiment.lab.loop_node import LoopConfig, LoopNode
    from experiment.wire.memory import MemoryNetwork

    clock = SimClock()
    with MemoryNetwork().session() as s:
        node = LoopNode(LoopConfig(rig="stall"), s, clock)
        tick, serve, seen = node.tick, node._serve, []

        def serve_and_start():  # a start request served at deadline 5
            serve()
            if node._k == 5:
                assert node._handle({"command": "start", "algorithm": "rbdm", "trial_id": "S"})["ok"]

        def stalling(k, now):
            node.tracker.offer("sim", tracker(k + 1, now), now)
            node.joystick.offer("sim", encode_joystick(JoystickMessage(k + 1, now, 0.0)), now)
            if k == 5:
                seen.append(("start", k, now))
            tick(k, now)
            if k in (40, 100):
                clock.t += 0.105 if k == 40 else 0.03  # stalls of 9.45 and 2.7 periods
            if node.world is not None:
                seen.append((k, now, node.world.tick))

        node.tick, node._serve = stalling, serve_and_start
        node.run(max_ticks=200)
    _, k0, t0 = seen[0]
    for k, now, ticks in seen[1:]:
        assert ticks == k - k0 + 1  # every deadline since the start was stepped, skipped or not
        assert abs((ticks - 1) / 90.0 - (now - t0)) < 1 / 90.0  # trial time is wall time
    assert node.runner.timing.missed == 8 + 1 and node.simulated == 8 + 1
    assert [r.tick for r in node.records] == list(range(len(node.records)))


def test_the_loop_node_tells_the_store_when_the_conflict_rule_acts():
    from experiment.lab.loop_node import LoopConfig, LoopNode
    from experiment.wire.memory import MemoryNetwork

    clock, events = SimClock(), []
    with MemoryNetwork().session() as s:
        node = LoopNode(LoopConfig(rig="conflict"), s, clock)
        tick, event = node.tick, node._event
        node._event = lambda name, **fields: (events.append((name, fields)), event(name, **fields))
        start = {"command": "start", "algorithm": "nia", "trial_id": "C", "geometry": {"veh_start": 5.0}}

        def walking_in(k, now):  # a pedestrian steps off the kerb as the trial starts, 5 m from the car
            node.tracker.offer("sim", tracker(k + 1, now, y=1.8 - 1.4 * now), now)
            node.joystick.offer("sim", encode_joystick(JoystickMessage(k + 1, now, 0.0)), now)
            if k == 0:
                assert node._handle(start)["ok"]
            tick(k, now)

        node.tick = walking_in
        node.run(max_ticks=60)
    conflicts = [f for name, f in events if name == "conflict"]
    assert len(conflicts) == 1 and conflicts[0]["action"] == "clear" and conflicts[0]["x_veh"] < 5.0
    assert [r.status for r in node.records].count("conflict_clear") > 30


def test_the_outbox_counts_its_failures_by_kind_and_logs_the_first_of_each():
    import threading
    import time

    from experiment.lab.runtime import Outbox

    logged, gate = [], threading.Event()
    box = Outbox(lambda *a: None, capacity=1, log=logged.append)

    def taken() -> None:  # the outbox has taken the last job from its queue of one
        while not box.q.empty():
            time.sleep(0.001)

    for fn, job in ((lambda: 1 / 0, "health"), (lambda: 1 / 0, "health"), (lambda: {}["x"], "reply")):
        box.call(fn, job)
        taken()
    box.call(gate.wait, "slow")
    taken()  # the slow job runs: one more fits in the queue, the next does not
    box.call(lambda: None, "ticks")
    box.call(lambda: None, "ticks")
    gate.set()
    box.close()
    assert box.failures == {"health: ZeroDivisionError": 2, "reply: KeyError": 1, "ticks: full": 1}
    assert box.dropped == 4
    assert len(logged) == 2 and "health failed" in logged[0] and "ZeroDivisionError" in logged[0]


def test_a_trial_whose_metrics_fail_still_ends_at_once_and_says_why():
    """Its trial_ended goes out as the trial ends — aborted:internal, no metrics, the cause
    named — instead of never (a session waited 30 s, then asked whether the loop node runs)."""
    import json
    from pathlib import Path

    import jsonschema

    from experiment.lab.loop_node import LoopConfig, LoopNode
    from experiment.wire import bus
    from experiment.wire.messages import decode_json

    def failing(ticks, geometry):
        raise ZeroDivisionError("a bug in the metrics")

    clock, sent, logged = SimClock(), [], []
    with bus.session(bus.Endpoints("peer", (), ())) as s:
        node = LoopNode(LoopConfig(rig="failing"), s, clock)
        node.messages.metrics = failing
        node.outbox.send = lambda key, payload, tag=None: sent.append((key, decode_json(payload)))
        node.outbox.log = logged.append
        tick = node.tick
        start = {"command": "start", "algorithm": "nia", "trial_id": "F", "trial": {"timeout": 1.0}}

        def standing(k, now):  # a pedestrian waiting in the safe zone
            node.tracker.offer("sim", tracker(k + 1, now, y=4.0), now)
            node.joystick.offer("sim", encode_joystick(JoystickMessage(k + 1, now, 0.0)), now)
            if k == 0:
                assert node._handle(start)["ok"]
            tick(k, now)

        node.tick = standing
        node.run(max_ticks=120)
    ended = [m for key, m in sent if key == node.keys.trial_events and m["event"] == "trial_ended"]
    assert len(ended) == 1 and ended[0]["end"] == "aborted:internal" and ended[0]["flags"] == ["timeout"]
    assert ended[0]["ticks"] == 90 and ended[0]["metrics"] == {"T_end": None, "TTC_avg": None, "DST_avg": None}
    assert ended[0]["error"].endswith("ZeroDivisionError: a bug in the metrics")
    assert node.outbox.failures == {"trial_ended: ZeroDivisionError": 1} and len(logged) == 1
    health = node.health()
    assert health["outbox_failures"] == {"trial_ended: ZeroDivisionError": 1} and health["outbox_dropped"] == 1
    schemas = Path(__file__).resolve().parents[2] / "docs" / "schemas"
    for name, msg in (("trial-event", ended[0]), ("health", {"v": 1, **health})):
        jsonschema.validate(msg, json.loads((schemas / f"{name}.schema.json").read_text()))


QOS = "/dev/cpu_dma_latency"


def _wakeup_latency_us() -> int:
    with open(QOS, "rb") as f:
        return int.from_bytes(f.read(4), sys.byteorder)


@pytest.mark.realtime  # the PM QoS request is the machine's: no other test's loop node may hold one meanwhile
def test_a_real_time_process_keeps_idle_cpus_polling_while_it_lives():
    """The PM QoS request is held for the process's life and ends with it, even on SIGKILL."""
    if not os.access(QOS, os.W_OK):
        pytest.skip(f"{QOS} is not writable here: the nodes run without fast wake-ups")
    before = _wakeup_latency_us()
    if before == 0:
        pytest.skip("another process already keeps idle CPUs polling")
    code = "from experiment.lab.runtime import realtime_process as r; print(r(), flush=True); input()"
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        said = p.stdout.readline()
        held = _wakeup_latency_us()
    finally:
        p.kill()
        p.wait(10)
    assert "idle cpus poll" in said and held == 0
    assert _wakeup_latency_us() == before
