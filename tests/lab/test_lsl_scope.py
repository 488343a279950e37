"""LSL discovery stays on this machine unless ``--lsl-scope lan`` says otherwise: the sockets liblsl
opens in the rig's processes (``bridge lsl``, ``lsl-out``), read from /proc as the loop's are in
test_nodes. liblsl answers resolve queries on its multicast port (16571); with the rig's config it
does so on loopback only, and sends its own queries to 127.0.0.1 with TTL 0. Its data (TCP) and time
(UDP) servers listen on every interface whatever the config (docs/WIRE.md, "Lab Streaming Layer")."""

import os
import random
import time

import pytest

from experiment.lab.lsl import MACHINE_CONFIG, config_path, predicate, use_lsl_config
from experiment.wire.bus import free_port
from tests.lab.test_nodes import _net_table, _sockets_of

use_lsl_config("machine")
pylsl = pytest.importorskip("pylsl")

MULTICAST_PORT, BASE_PORT, PORT_RANGE = 16571, 16572, 32  # liblsl's defaults, which the rig's config keeps


def _bound(pid: int) -> dict[str, list[tuple[str, int]]]:
    """(address hex, port) of the process's listening TCP and its UDP sockets."""
    owned = _sockets_of(pid)
    out: dict[str, list[tuple[str, int]]] = {"tcp": [], "udp": []}
    for table in ("tcp", "tcp6", "udp", "udp6"):
        for local, state, inode in _net_table(table):
            if inode in owned and (table.startswith("udp") or state == "0A"):
                addr, port = local.rsplit(":", 1)
                out[table[:3]].append((addr, int(port, 16)))
    return out


def _wait_for_responder(pid: int, timeout: float = 30.0) -> dict[str, list[tuple[str, int]]]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        socks = _bound(pid)
        if any(port == MULTICAST_PORT for _, port in socks["udp"]):
            return socks
        time.sleep(0.2)
    raise AssertionError(f"process {pid} opened no LSL responder in {timeout} s: {_bound(pid)}")


def test_the_rigs_lsl_processes_answer_discovery_on_loopback_only_unless_told_lan(rig):
    uid = f"{os.getpid()}x{random.randrange(1 << 30)}"
    name, endpoint = f"s{uid}", f"tcp/127.0.0.1:{free_port()}"
    mocap = pylsl.StreamOutlet(pylsl.StreamInfo(f"scope-{uid}", "MoCap", 3, 120.0, "float32", uid))
    own = os.environ.pop("LSLAPICFG")  # this process's liblsl has read it: the commands must set it themselves
    rig.start("loop", "--rig", name, "--listen", endpoint, "--no-preload", log="loop.log")
    bridge = rig.start("bridge", "lsl", "--tracker", f"scope-{uid}", "--rig", name, "--connect", endpoint, log="b.log")
    out = rig.start("lsl-out", "--rig", name, "--connect", endpoint, log="out.log")
    os.environ["LSLAPICFG"] = own  # inherited by the next: --lsl-scope lan must drop the rig's config
    lan = rig.start("lsl-out", "--rig", f"{name}w", "--connect", endpoint, "--lsl-scope", "lan", log="lan.log")
    socks = _wait_for_responder(out.pid)  # the outlets' resolve responders
    responders = [a for a, port in socks["udp"] if port == MULTICAST_PORT]
    assert responders and all(a == "0100007F" for a in responders), socks  # 127.0.0.1 only
    assert not any(len(a) > 8 for a, _ in socks["udp"] + socks["tcp"]), socks  # no IPv6 sockets
    data = [port for _, port in socks["tcp"] if BASE_PORT <= port < BASE_PORT + PORT_RANGE]
    assert data, socks  # the outlets' data servers, in liblsl's port range (on every interface)
    deadline = time.monotonic() + 30
    while not (b := _bound(bridge.pid))["udp"] and time.monotonic() < deadline:  # its resolver's query socket
        time.sleep(0.2)
    assert b["udp"] and b["tcp"] == [] and all(port != MULTICAST_PORT for _, port in b["udp"]), b  # answers nothing
    wide = _wait_for_responder(lan.pid)
    assert any(a == "00000000" for a, port in wide["udp"] if port == MULTICAST_PORT), wide  # the check can fail
    del mocap
    rig.stop()
    assert "--lsl-scope lan" in (rig.tmp / "lan.log").read_text()  # it says what it exposes
    assert config_path().read_text() == MACHINE_CONFIG


@pytest.mark.parametrize(
    ("query", "expected"),
    [
        ("Rigid1", "name='Rigid1'"),
        ("type='MoCap'", "type='MoCap'"),
        ("name='a' and hostname='b'", "name='a' and hostname='b'"),
    ],
)
def test_a_stream_is_named_or_queried(query, expected):
    assert predicate(query) == expected


@pytest.mark.parametrize(("query", "says"), [("", "got nothing"), ("type='MoCap", "unbalanced"), ("it's", "quote")])
def test_a_bad_stream_query_is_refused_naming_what_is_allowed(query, says):
    with pytest.raises(ValueError, match=says):
        predicate(query)
