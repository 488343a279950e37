"""Readiness: a process others wait for announces itself on the bus once it serves; a waiter
names one that ended or overran, with its log's last line — never a fixed sleep."""

import pytest

from experiment.lab.children import Children, last_line
from experiment.wire import bus


def test_a_waiter_hears_readiness_and_names_a_process_that_ended_or_overran(tmp_path):
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    rig = "kids"
    said = []
    with bus.session(bus.Endpoints.hub([ep])) as s, Children(said.append) as children:
        person = ["sim-participant", "--scenario", "follow", "--rig", rig, "--connect", ep, "--no-realtime"]
        ok = children.start("sim-sim", "the simulated participant", person, tmp_path / "sim.log")
        broken = children.start("broken", "the broken node", ["sim-participant", "--scenario", "x"], tmp_path / "b.log")
        silent = ["record", "--out", str(tmp_path / "r.sqlite"), "--rig", rig, "--connect", ep]
        mute = children.start("recorder", "the recorder", silent, tmp_path / "r.log", within=3.0)
        heard = []
        children.wait_ready(s, bus.Keys(rig), [ok], on_ready=heard.append)
        assert heard == [ok] and ok.ready
        with pytest.raises(RuntimeError) as e:
            children.wait_ready(s, bus.Keys(rig), [broken])
        message = str(e.value)
        assert "the broken node ended (exit 2) before it was ready" in message
        assert f"its log {tmp_path / 'b.log'} ends: “" in message and "invalid choice: 'x'" in message
        assert last_line(tmp_path / "b.log") in message
        with pytest.raises(RuntimeError, match=r"the recorder was not ready after 3 s; its log .*r\.log"):
            children.wait_ready(s, bus.Keys(rig), [mute])
        procs = [c.proc for c in children.started]
    assert all(p.poll() is not None for p in procs)  # every child ended with the session
