"""The in-process bus: Zenoh's key expressions, samples, queries and liveliness between sessions
of one network — and one scenario run on a real Zenoh hub and clients on loopback and on a
MemoryNetwork, heard the same."""

import itertools
import random
import threading
import time

import pytest
import zenoh

from experiment.wire import bus
from experiment.wire.keyexpr import check_key, intersects
from experiment.wire.memory import MemoryNetwork

MEETS = [
    ("a/b", "a/b", True),
    ("a/b", "a/c", False),
    ("a/*", "a/b", True),
    ("a/*", "a", False),  # one chunk, never none
    ("a/*", "a/b/c", False),
    ("a/**", "a", True),  # any run of chunks, none too
    ("a/**", "a/b/c", True),
    ("a/**/c", "a/c", True),
    ("a/**/c", "a/b/d/c", True),
    ("a/**/c", "a/b/d", False),
    ("**", "x/y", True),
    ("*/b", "a/*", True),  # both sides wild: a/b is in both
    ("*/b/**", "**/c", True),
    ("hil/lab/ready/*", "hil/lab/ready/loop", True),
    ("hil/lab/ready/*", "hil/other/ready/loop", False),
    ("a/b$*", "a/bcd", True),  # $*: any run of characters inside a chunk
    ("a/b$*", "a/b", True),
    ("a/b$*", "a/cb", False),
    ("a/$*d", "a/b$*", True),  # b…d is in both
    ("a/b$*c", "a/$*d", False),
]


@pytest.mark.parametrize("a, b, meet", MEETS)
def test_key_expressions_meet_by_zenohs_rules_either_way_round(a, b, meet):
    assert intersects(a, b) is meet and intersects(b, a) is meet
    assert zenoh.KeyExpr(a).intersects(zenoh.KeyExpr(b)) is meet  # the table is Zenoh's


def test_keys_are_checked_and_matched_as_zenoh_does_for_every_short_expression():
    chunks = ["a", "b", "ab", "*", "**", "a$*", "$*b", "a$*b", "$*", "$*a$*", "a*", ""]
    keys = ["/".join(c) for n in (1, 2, 3) for c in itertools.product(chunks, repeat=n)] + ["a?b", "a#", "/a"]

    def zenoh_takes(key: str) -> bool:
        try:
            zenoh.KeyExpr(key)
            return True
        except zenoh.ZError:
            return False

    valid = []
    for key in keys:
        takes = zenoh_takes(key)
        if takes:
            valid.append(check_key(key))
        else:
            with pytest.raises(bus.ZError, match="Invalid Key Expr"):
                check_key(key)
    rng = random.Random(7)
    for a, b in ((rng.choice(valid), rng.choice(valid)) for _ in range(4000)):
        assert intersects(a, b) == zenoh.KeyExpr(a).intersects(zenoh.KeyExpr(b)), (a, b)


def drain(sub) -> list:
    out = []
    while (s := sub.try_recv()) is not None:
        att = s.attachment.to_bytes() if s.attachment is not None else None
        out.append((str(s.key_expr), s.payload.to_bytes(), str(s.kind), att))
    return out


def test_samples_reach_every_session_whose_key_meets_the_own_included_and_no_other_network():
    net = MemoryNetwork()
    a, b, stranger = net.session(), net.session(), MemoryNetwork().session()
    wild, deep, other = b.declare_subscriber("t/*", bus.fifo()), a.declare_subscriber("t/**", bus.fifo()), None
    called = []
    b.declare_subscriber("t/x/y$*", lambda s: called.append(s.payload.to_bytes()))
    other = stranger.declare_subscriber("**", bus.fifo())
    a.put("t/x", b"1")
    a.put("t/x/yz", "2", attachment=b"tag")
    pub = b.declare_publisher("t", express=True, priority=bus.Priority.REAL_TIME)
    pub.put(b"3")
    assert drain(wild) == [("t/x", b"1", "SampleKind.PUT", None)]
    assert [s[:2] for s in drain(deep)] == [("t/x", b"1"), ("t/x/yz", b"2"), ("t", b"3")]
    assert called == [b"2"] and other.try_recv() is None
    wild.undeclare()
    a.put("t/y", b"4")
    with pytest.raises(bus.ZError, match="Undeclared subscriber"):
        wild.try_recv()
    with pytest.raises(bus.ZError, match="Invalid Key Expr"):
        a.put("t//x", b"5")


def test_a_callback_that_raises_is_told_and_never_reaches_the_sender(capsys):
    net = MemoryNetwork()
    a = net.session()
    a.declare_subscriber("k", lambda s: 1 / 0)
    heard = a.declare_subscriber("k", bus.fifo())
    a.put("k", b"x")  # does not raise
    assert heard.try_recv().payload.to_bytes() == b"x" and "ZeroDivisionError" in capsys.readouterr().err


def test_a_publisher_matches_once_a_subscriber_hears_it():
    net = MemoryNetwork()
    a, b = net.session(), net.session()
    pub = a.declare_publisher("m/x")
    assert not pub.matching_status.matching and not bus.wait_matching(pub, 0.05)
    sub = b.declare_subscriber("m/*", lambda s: None)
    assert pub.matching_status.matching and bus.wait_matching(pub, 0.05)
    sub.undeclare()
    assert not pub.matching_status.matching


def serve(queryable, answer, count=1):
    """A thread answering ``count`` queries, as a node's loop would, then dropping each."""

    def run():
        for _ in range(count):
            q = queryable.recv()
            try:
                answer(q)
            finally:
                q.drop()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_a_get_hears_every_queryable_and_ends_once_all_dropped_their_query():
    net = MemoryNetwork()
    a, b, c = net.session(), net.session(), net.session()
    qa, qc = a.declare_queryable("svc/*", bus.fifo()), c.declare_queryable("svc/1", bus.fifo())
    serve(qa, lambda q: q.reply(q.key_expr, b"a:" + q.payload.to_bytes()))
    serve(qc, lambda q: q.reply("svc/1", b"c"))
    t0 = time.monotonic()
    replies = sorted(r.ok.payload.to_bytes() for r in b.get("svc/1", payload=b"hi", timeout=5.0))
    assert replies == [b"a:hi", b"c"] and time.monotonic() - t0 < 1.0  # never waits for the timeout
    assert bus.query(b, "nothing/here", b"", timeout=5.0) == []  # no queryable: at once
    for q in (qa, qc):
        serve(q, lambda q: q.reply(q.key_expr, b"{}"))
    with pytest.raises(ConnectionError, match="2 nodes answer on svc/1"):
        bus.request(b, "svc/1", {"command": "status"})


def test_an_unanswered_query_ends_with_zenohs_timeout_and_a_query_let_go_ends_at_once():
    net = MemoryNetwork()
    a, b = net.session(), net.session()
    held = a.declare_queryable("q", bus.fifo())
    t0 = time.monotonic()
    replies = list(b.get("q", timeout=0.2))
    assert [r.err.payload.to_bytes() for r in replies] == [b"Timeout"] and replies[0].ok is None
    assert 0.2 <= time.monotonic() - t0 < 1.0
    q = held.try_recv()
    with pytest.raises(bus.ZError, match="does not intersect"):
        q.reply("other", b"x")
    del q  # dropped by no longer being held, as Zenoh's is
    got = []
    b.get("q", handler=got.append, timeout=5.0)  # to a callback: returns at once
    query = held.try_recv()
    query.reply("q", b"late but in time")
    del query
    assert [r.ok.payload.to_bytes() for r in got] == [b"late but in time"]


def test_liveliness_tokens_are_heard_put_and_deleted_and_withdrawn_when_a_session_closes():
    net = MemoryNetwork()
    a, b, c = net.session(), net.session(), net.session()
    bus.announce(a, bus.Keys("r"), "loop")
    since = bus.readiness(b, bus.Keys("r"))  # with history
    now_on = b.liveliness().declare_subscriber(bus.Keys("r").ready("*"), bus.fifo())
    view = bus.announce(c, bus.Keys("r"), "view")
    view.undeclare()
    bus.announce(c, bus.Keys("r"), "bridge")
    c.close()
    c.close()  # once is enough
    changes = [("view", True), ("view", False), ("bridge", True), ("bridge", False)]
    assert bus.ready_changes(since) == [("loop", True), *changes] and bus.ready_changes(now_on) == changes
    with pytest.raises(bus.ZError, match="session closed"):
        c.put("k", b"x")


# -- one scenario, on Zenoh and on the in-process bus -------------------------------------------------
def scenario(hub, a, b, settle) -> dict:
    """What each subscriber hears and each get gets, with ``settle`` where Zenoh's declarations
    need a moment to reach the other sessions."""
    wild, deep = b.declare_subscriber("c/*", bus.fifo()), hub.declare_subscriber("c/**", bus.fifo())
    called: list = []
    b.declare_subscriber("c/x/y$*", lambda s: called.append((str(s.key_expr), s.payload.to_bytes())))
    served = a.declare_queryable("c/svc/*", bus.fifo())
    token = a.liveliness().declare_token("c/ready/a")
    settle()
    late = b.liveliness().declare_subscriber("c/ready/*", bus.fifo(), history=True)
    settle()
    a.put("c/x", b"1")
    a.put("c/x/yz", b"2", attachment=b"tag")
    b.put("c", b"3")
    hub.put("c/x/y/z", b"4")
    answering = serve(served, lambda q: q.reply(q.key_expr, b"re:" + q.payload.to_bytes()))
    answered = [(str(r.ok.key_expr), r.ok.payload.to_bytes()) for r in b.get("c/svc/1", payload=b"hi", timeout=5.0)]
    answering.join(5)
    unanswered = [(r.ok, r.err.payload.to_bytes()) for r in b.get("c/svc/2", timeout=0.3)]
    nobody = list(b.get("c/none", timeout=0.3))
    served.try_recv().drop()
    held = [b.liveliness().declare_token("c/ready/b")]  # held: Zenoh withdraws a token let go
    token.undeclare()
    held.append(a.liveliness().declare_token("c/ready/a2"))
    settle()
    a.close()
    settle()
    return {
        "wild": drain(wild),
        "deep": sorted(drain(deep)),  # in order per sender only
        "called": called,
        "answered": answered,
        "unanswered": unanswered,
        "nobody": nobody,
        "ready": [(k, kind) for k, _, kind, _ in drain(late)],
    }


def test_zenoh_and_the_memory_bus_hear_one_scenario_the_same():
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    quiet = {"say": lambda m: None}
    with (
        bus.session(bus.Endpoints.hub([ep]), **quiet) as hub,
        bus.session(bus.Endpoints.node([ep]), **quiet) as a,
        bus.session(bus.Endpoints.node([ep]), **quiet) as b,
    ):
        on_zenoh = scenario(hub, a, b, lambda: time.sleep(0.3))
    net = MemoryNetwork()
    in_memory = scenario(net.session(), net.session(), net.session(), lambda: None)
    assert in_memory == on_zenoh
    assert on_zenoh["ready"] == [
        ("c/ready/a", "SampleKind.PUT"),
        ("c/ready/b", "SampleKind.PUT"),
        ("c/ready/a", "SampleKind.DELETE"),
        ("c/ready/a2", "SampleKind.PUT"),
        ("c/ready/a2", "SampleKind.DELETE"),
    ]
    assert on_zenoh["answered"] == [("c/svc/1", b"re:hi")] and on_zenoh["unanswered"] == [(None, b"Timeout")]
