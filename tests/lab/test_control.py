"""Trial control over real Zenoh: every field of every command checked, and no request
makes the loop build anything on its thread. The loop node runs in its own process, as in the
lab: what is tested is its real-time thread (no deadline missed) and its building off it."""

import os
import random
import time

import pytest

from experiment.wire import bus
from experiment.wire.bus import ask, free_port
from tests.conftest import own_misses


@pytest.fixture
def hub(rig):
    """A loop node (default solvers preloaded) and a simulated participant, each in its own process."""
    name, endpoint = f"c{os.getpid()}x{random.randrange(1 << 30)}", f"tcp/127.0.0.1:{free_port()}"
    rig.start("loop", "--rig", name, "--listen", endpoint, log="loop.log")
    person = ("sim-participant", "--scenario", "remaining")
    rig.start(*person, "--rig", name, "--connect", endpoint, log="sim-participant.log")
    with bus.session(bus.Endpoints.node([endpoint]), wait=30.0, say=lambda m: None) as s:
        yield s, bus.Keys(name)
    # the loop first, as this fixture always stopped them: the participant stopped first while the loop
    # still served it hung on SIGINT in 2 of 5 whole runs (not reproduced alone; noted in the issue)
    assert rig.stop(last_first=False) == [0, 0]


def test_unphysical_or_unbuilt_start_requests_are_refused_naming_the_field_without_a_missed_deadline(hub, witness):
    s, keys = hub
    before = ask(s, keys, {"command": "stats", "reset": True}, timeout=60.0)
    start = {"command": "start", "trial_id": "X1", "scenario": "crossing", "color": "red"}
    cases = [
        ({"algorithm": "rbdm", "trial": {"mrm_decel": 5.0}}, "start.trial.mrm_decel: 5.0 is out of range"),
        ({"algorithm": "rbdm", "trial": {"mrm_jerk": -100}}, "start.trial.mrm_jerk: -100.0 is out of range"),
        ({"algorithm": "nia", "trial": {"timeout": 1e12}}, "start.trial.timeout: 1000000000000.0 is out of range"),
        ({"algorithm": "iampdm", "parameters": {"horizon": 100, "dt": 0.02}}, "start.parameters: the iampdm solver"),
        ({"algorithm": "nia", "scenario": "jay walking"}, "start.scenario: 'jay walking' is not allowed"),
        ({"algorithm": "nia", "trial_id": "../../x"}, "start.trial_id"),
        ({"algorithm": "nia", "colour": "red"}, "start.colour: unknown key"),
        ({"algorithm": "rbdm", "parameters": {"a_min": 1.0}}, "start.parameters.a_min: 1.0 is out of range"),
    ]
    t0 = time.monotonic()
    for extra, message in cases:
        r = ask(s, keys, {**start, **extra})
        assert not r["ok"] and message in r["error"], (extra, r)
    assert "horizon=100, dt=0.02" in ask(s, keys, {**start, **cases[3][0]})["error"]
    r = ask(s, keys, {"command": "stop", "reason": "x" * 500})
    assert not r["ok"] and "stop.reason" in r["error"]
    r = ask(s, keys, {"command": "stats", "reset": "yes"})
    assert not r["ok"] and "stats.reset" in r["error"]
    assert time.monotonic() - t0 < 5.0  # refused at once: nothing was built
    after = ask(s, keys, {"command": "stats"})
    assert after["trial"] is None and after["ticks"] > before["ticks"]
    assert own_misses(after, witness) == [], after["miss_windows"]
    ok = ask(s, keys, {**start, "algorithm": "iampdm", "trial": {"timeout": 5.0}})  # the default solver is built
    assert ok["ok"], ok
    assert ask(s, keys, {"command": "stop", "reason": "test"})["ok"]


def test_prepare_builds_a_solver_between_trials_then_a_start_with_it_is_accepted(hub):
    s, keys = hub
    params = {"horizon": 12, "dt": 0.1, "compiled": False}
    start = {"command": "start", "trial_id": "P1", "algorithm": "iampdm", "parameters": params, "trial": {"timeout": 3}}
    ask(s, keys, {"command": "status"}, timeout=60.0)
    assert "not built on this loop node" in ask(s, keys, start)["error"]
    prepare = {"command": "prepare", "algorithm": "iampdm", "parameters": params}
    r = ask(s, keys, prepare)
    assert r["ok"] and r["ready"] is False and "horizon=12" in r["building"]
    deadline = time.monotonic() + 120
    while not r.get("ready") and time.monotonic() < deadline:
        time.sleep(0.2)
        r = ask(s, keys, prepare)
    assert r["ok"] and r["ready"] and r["built_s"] > 0, r
    assert ask(s, keys, start)["ok"]
    r = ask(s, keys, {**prepare, "parameters": {"horizon": 14}})
    assert not r["ok"] and "a trial is running" in r["error"]  # never while a trial runs
    assert ask(s, keys, {"command": "stop"})["ok"]
