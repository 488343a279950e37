"""A session in real time over Zenoh: the loop node (embedded unless --connect names
one), a recorder storing every tick and event, the session's panel for the browser views,
pre-flight checks of the devices, and, with simulated inputs, a simulated participant
process that also answers the questionnaires on the participant's page."""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from ..core.group import group_trial_metrics
from ..core.metrics import metrics_of_ticks
from ..core.outcome import TrialResult, aborted_end, end_of, flags_of
from ..lab.children import Child, Children, Terminated, ready_within
from ..lab.terminal import LineReader
from ..wire import bus
from ..wire.bus import ask, free_port
from ..wire.flags import TOKEN_ENV
from ..wire.messages import WireError, decode_joystick
from .kerbside import Kerbside
from .panel import PanelUI, SessionPanel
from .recorder import Recorder
from .session import run_session
from .store import TrialRow
from .trials import companions_of, pedestrian_devices, trial_request

PREFLIGHT_WINDOW = 2.0  # [s] over which the devices' sample rates are counted
KERB_WAIT = 60.0  # [s] a start waits at most this long for its pedestrians to be back on their kerb


def _silent_device(kind: str, rig: str, sim: bool, children: Children | None) -> str:
    """Where to look when a device sends nothing: the simulated participant's log, or the bridge to start."""
    if sim:
        person = next((c for c in children.started if c.node.startswith("sim-")), None) if children else None
        where = person.where() if person is not None else " (start it: experiment sim-participant --scenario follow)"
        return f"  — the simulated participant sends nothing{where}"
    bridge = "vive" if kind == "tracker" else "gamepad"
    return f"  — is the {bridge} bridge running? (experiment bridge {bridge} --rig {rig})"


def preflight(
    s,
    rig: str,
    sim: bool,
    say,
    ask_person=None,
    check_range: bool | None = None,
    panel=None,
    children=None,
    devices: Sequence[tuple[str, str]] = (),
) -> bool:
    """Tracker at about 90 Hz, joystick present, and (with a person, or in a rehearsal) moving
    over its full range when the participant is asked to press and release it; with several
    pedestrians, each of the ``devices`` (kind, name) their trials name."""
    keys = bus.Keys(rig)
    a = ask(s, keys, {"command": "status"}, timeout=30.0)
    if sim:  # announced ready, the simulated participant's first samples are on their way to the loop
        deadline = time.monotonic() + 10.0
        while not a["inputs"]["tracker"]["accepted"] and time.monotonic() < deadline:
            time.sleep(0.1)
            a = ask(s, keys, {"command": "status"})
    t0 = time.monotonic()
    time.sleep(PREFLIGHT_WINDOW)  # long enough that one stall of the machine does not fail a device
    b = ask(s, keys, {"command": "status"})
    elapsed = time.monotonic() - t0
    ok = True
    for kind, lo in (("tracker", 80), ("joystick", 10)):
        rate = round((b["inputs"][kind]["accepted"] - a["inputs"][kind]["accepted"]) / elapsed)
        good = rate >= lo
        ok &= good
        device = b["inputs"][kind]["device"]
        hint = "" if good else _silent_device(kind, rig, sim, children)
        say(
            f"{'✓' if good else '✗'} {kind}: {rate} samples/s from {device or 'no device'}"
            f"{' (expected ~90)' if kind == 'tracker' else ''}{hint}"
        )
        rejected = b["rejected"][kind] - a["rejected"][kind]
        if rejected:
            say(f"  ! {rejected} invalid {kind} samples were dropped in {elapsed:.1f} s")
    for kind, device in devices:  # a study of several pedestrians: every device its trials follow
        k, lo = f"{kind}/{device}", 80 if kind == "tracker" else 10
        rate = round((b["devices"].get(k, 0) - a["devices"].get(k, 0)) / elapsed)
        ok &= rate >= lo
        hint = "" if rate >= lo else f"  — nothing on hil/{rig}/{k}? (experiment bridge ... --device {device})"
        say(f"{'✓' if rate >= lo else '✗'} {kind} {device}: {rate} samples/s{hint}")
    if check_range is None:
        check_range = not sim
    if ok and check_range and ask_person is not None:
        sub = s.declare_subscriber(keys.joystick("*"), bus.fifo(4096))
        if panel is not None:
            panel.state("joystick_check")
        ask_person("Ask the participant to press the trigger fully and release it, then press Enter")
        seen: list[float] = []
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not (seen and min(seen) <= 0.05 and max(seen) >= 0.95):
            while (m := sub.try_recv()) is not None:
                try:
                    seen.append(decode_joystick(m.payload.to_bytes()).value)
                except WireError:
                    pass
            time.sleep(0.05)
        sub.undeclare()
        full = bool(seen) and min(seen) <= 0.05 and max(seen) >= 0.95
        ok &= full
        say(
            f"{'✓' if full else '✗'} joystick range: {min(seen, default=float('nan')):.2f} .. "
            f"{max(seen, default=float('nan')):.2f}"
            + ("" if full else "  — recalibrate: experiment bridge gamepad --calibrate 5")
        )
    return ok


def prepare_solvers(s, rig: str, protocol, say, timeout: float = 600.0) -> bool:
    """Every parameter set of the protocol built on the loop node before the first trial (for
    each number of pedestrians its scenarios have), so that no start request ever waits for (or
    is refused for) a solver build."""
    keys = bus.Keys(rig)
    sizes = sorted({1 + len(sc.companions) for sc in protocol.scenarios.values()})
    for (name, params), n in ((a, n) for a in protocol.algorithms.items() for n in sizes):
        req = {"command": "prepare", "algorithm": name, "parameters": dataclasses.asdict(params)}
        req |= {"pedestrians": n} if n > 1 else {}
        deadline, told = time.monotonic() + timeout, False
        while True:
            r = ask(s, keys, req, timeout=30.0)
            if not r.get("ok"):
                say(f"✗ solvers: {r.get('error')}")
                return False
            if r.get("ready"):
                break
            if time.monotonic() > deadline:
                say(f"✗ solvers: the loop node is still building one after {timeout:g} s ({r.get('building')})")
                return False
            if not told:
                say(f"  the loop node builds a solver ({r.get('building')}) ...")
                told = True
            time.sleep(0.5)
    say(f"✓ solvers ready on the loop node for the protocol's {len(protocol.algorithms)} parameter sets")
    return True


def _hub_running(endpoints: bus.Endpoints) -> bool:
    try:
        with bus.session(endpoints, wait=0.5, say=lambda m: None):
            return True
    except ConnectionError:
        return False


class BusExecutor:
    """``--clock real``: the trial on a loop node over Zenoh; ticks and events stored by
    a recorder in this process as they arrive, sealed by the loop node that accepted the
    trial. A trial is complete only with every tick batch that node announced, and its
    metrics are computed from the ticks as stored."""

    def __init__(self, protocol, session, rig: str, recorder, say=print, timeout_margin: float = 30.0, children=None):
        self.protocol, self.s, self.rig, self.recorder = protocol, session, rig, recorder
        self.say = say
        self.margin = timeout_margin
        self.children = children  # the session's processes: one that ends, ends the wait
        self.kerbside = Kerbside(session, rig) if session is not None else None  # where they stand before a start

    def run(self, store, key: dict[str, str], t: TrialRow) -> TrialResult:
        keys = bus.Keys(self.rig)
        req = trial_request(self.protocol, key, t)
        if self.kerbside is not None:
            followed = None if req.get("pedestrians") else ask(self.s, keys, {"command": "status"})["inputs"]["tracker"]
            self.kerbside.wait(req, followed and followed["device"], self.say, KERB_WAIT)
        rejected = sum(self.recorder.rejected.values())
        deadline = time.monotonic() + 30.0
        while True:
            reply = ask(self.s, keys, req, timeout=10.0)
            if reply.get("ok") or "stale" not in reply or time.monotonic() > deadline:
                break
            time.sleep(0.1)  # the (simulated) participant's devices are still starting
        if not reply.get("ok"):
            raise RuntimeError(f"the loop node refused the trial: {reply.get('error')}")
        self.recorder.expect(t["trial_id"], reply["key"])
        limit = time.monotonic() + self.protocol.timing.timeout + self.margin
        try:
            while time.monotonic() < limit:
                for e in self.recorder.poll():
                    if e["event"] == "trial_ended" and e["trial_id"] == t["trial_id"]:
                        return self._as_stored(store, t, e, rejected)
                if self.children is not None and (why := self.children.failure()):
                    raise RuntimeError(f"trial {t['trial_id']} cannot end: {why}")
                time.sleep(0.05)
        except KeyboardInterrupt as e:  # Ctrl-C aborts the trial, SIGTERM the session: the loop's trial stops
            reason = "session_ended" if isinstance(e, Terminated) else "experimenter"
            ask(self.s, keys, {"command": "stop", "reason": reason})
            time.sleep(0.2)  # its last tick batches, stored as the aborted attempt's
            self.recorder.poll()
            raise
        raise RuntimeError(f"trial {t['trial_id']} did not end; is the loop node running?")

    def _as_stored(self, store, t: TrialRow, ended: dict, rejected_before: int) -> TrialResult:
        """The trial's result from what the store holds once the last batch is in."""
        tid, geometry = t["trial_id"], self.protocol.street(t["scenario"])[0]
        n, batches = int(ended["ticks"]), set(range(int(ended.get("batches", 0))))
        if ended.get("error"):  # the loop node could not end it properly: the attempt is aborted
            self.say(f"   ! trial {tid}: {ended['error']}; the trial is run again")
        deadline = time.monotonic() + 3.0
        while self.recorder.batches[tid] != batches and time.monotonic() < deadline:
            time.sleep(0.05)
            self.recorder.poll()
        ticks, rows = store.ticks(tid), store.companion_ticks(tid)
        end = end_of(ended["end"])
        others = len(self.protocol.scenarios[t["scenario"]].companions)  # a trial of several: their rows too
        if (
            [r.tick for r in ticks] != list(range(n))
            or self.recorder.batches[tid] != batches
            or len(rows) != others * n
        ):
            self.say(f"   ! {len(ticks)} of the {n} ticks the loop node sent arrived: the trial is run again")
            end = aborted_end("incomplete")
        rejected = Counter(self.recorder.rejected)
        if sum(rejected.values()) > rejected_before:
            counts = ", ".join(f"{k} {v}" for k, v in sorted(rejected.items()))
            self.say(f"   ! messages on the rig's trial keys rejected, never stored (so far: {counts})")
            store.add_event("messages_rejected", tid, **rejected)
        metrics = group_trial_metrics(ticks, geometry, rows) if others else metrics_of_ticks(ticks, geometry)
        return TrialResult(end, metrics, flags_of(ended["flags"]), len(ticks))


@dataclass(frozen=True)
class View:
    """A browser view the session starts: ``experiment view KIND ARGS``, served at ``url``."""

    kind: str  # participant or monitor
    args: tuple[str, ...]  # --host, --port, --screen ...
    url: str  # with the page's token
    label: str  # in words, as the terminal names it
    token: str = ""  # the page's token (view/server.py), given to the view in its environment


@dataclass
class Live:
    """How a live session runs (``experiment run`` and ``experiment demo`` fill it)."""

    rig: str = "lab"
    endpoints: bus.Endpoints | None = None  # from the command's flags (TLS too); None: the default hub
    connect: bool = False  # --connect named a running hub: use it, embed nothing
    sim: bool = False  # a simulated participant instead of devices
    rehearse: bool = False  # with sim: the experimenter's prompts and checks as with a person
    answers: str = "browser"  # questionnaires on the participant's page, or typed in the terminal
    auto_start: bool = False  # trials start by themselves (after instruction_time)
    instruction_time: float = 0.0  # [s] the instruction shows before an automatic start
    answer_delay: float = 0.3  # [s] a simulated participant's time per answer
    unblind_monitor: bool = False  # the monitor may show the algorithm behind each color
    views: list[View] = field(default_factory=list)  # views to start, each when the hub listens
    view_commands: bool = False  # print the commands that start the views elsewhere (run --no-views)
    say: Callable[[str], None] = print
    out: TextIO | None = None  # where the terminal UI writes (default stdout)


def live_session(store, protocol, live: Live) -> dict:
    """Real devices: the rig's hub on the default endpoint (a running ``experiment loop``, or
    one embedded now), which the device bridges reach without flags. Simulated inputs: a
    private hub on a free port, so rehearsals never meet a lab's devices. On a secure rig
    (TLS) the loop node runs on the hub with its own certificate, and the views with theirs:
    neither is started here. Every process started here is waited for until it announces
    itself ready, and ends with the session. Returns the session's result and the loop's
    deadline misses."""
    say = live.say
    rig = live.rig
    logs = Path(store.path).parent
    endpoints = live.endpoints or bus.Endpoints.node()
    given = live.connect
    secure = endpoints.tls is not None
    if live.sim and not given:  # a private rig: rehearsals never meet a lab's devices or certificates
        endpoints, rig = bus.Endpoints.node([f"tcp/127.0.0.1:{free_port()}"]), f"{rig}{os.getpid()}"
        secure = False
    elif live.sim and secure:  # a rehearsal on the lab's rig: the simulated participant has a certificate of its own
        say(
            "a simulated participant on a secure rig: start it with the simulated role's certificate "
            "(experiment sim-participant --scenario follow --lab FILE)"
        )
    endpoint = endpoints.connect[0]
    keys = bus.Keys(rig)
    with Children(say) as children:
        if given or (not live.sim and _hub_running(endpoints)):
            loop = Child("loop", f"the loop node at {endpoint}")
            say(f"using the loop node at {endpoint} (rig '{rig}')")
        elif secure:
            raise ConnectionError(
                f"no loop node answers at {endpoint}: on a secure rig, start it on the hub first "
                "(experiment loop --lab FILE, with the loop's certificate)"
            )
        else:
            tm = protocol.timing
            args = ["loop", "--rig", rig, "--listen", endpoint, "--tracker-timeout", str(tm.tracker_timeout)]
            args += ["--joystick-timeout", str(tm.joystick_timeout)]
            within = ready_within(builds=len(protocol.algorithms))
            loop = children.start("loop", "the loop node", args, logs / "loop.log", within)
            say(f"loop node starting on {endpoint}, rig '{rig}' (log: {logs / 'loop.log'})")
        # the hub listens before it builds its solvers: the others start once it does, and connect at once
        with bus.session(endpoints, wait=loop.within, say=say, give_up=loop.failure) as s:
            waiting = [loop]
            if live.sim and not secure:  # the simulated participant, and the companions of a study of several
                waiting += _simulated(children, store, protocol, live, rig, endpoint, logs)
            views = [] if secure else live.views
            if secure and live.views:
                say("a secure rig: start the views on their machines with their certificates (view … --lab FILE)")
            for v in views:
                args = ["view", v.kind, *v.args, "--rig", rig, "--connect", endpoint]
                env = {TOKEN_ENV: v.token} if v.token else {}
                waiting.append(children.start(f"view-{v.kind}", v.label, args, logs / f"view-{v.kind}.log", env=env))
            if live.view_commands and not secure:
                say("start the views (on this machine, or on another one with --connect there):")
                for kind in ("participant", "monitor"):
                    say(f"  experiment view {kind} --rig {rig} --connect {endpoint}")
            urls = {f"view-{v.kind}": v for v in views}

            def ready(c: Child) -> None:
                v = urls.get(c.node)
                say(f"  {v.label:24s}{v.url}" if v else f"✓ {c.what} ready ({time.monotonic() - c.started:.1f} s)")

            children.wait_ready(s, keys, waiting, on_ready=ready)
            return _session(s, store, protocol, live, rig, children)


def _simulated(children: Children, store, protocol, live: Live, rig: str, endpoint: str, logs: Path) -> list[Child]:
    """One simulated person for the session, told each trial's scenario; in a study of several
    pedestrians on p1, with a simulated companion per companion slot, each a person of their own."""
    p = store.meta("participant")
    seed = p["seed"] * 1009 + p["index"]
    args = ["sim-participant", "--scenario", "follow", "--seed", str(seed), "--rig", rig, "--connect", endpoint]
    args += ["--answer-delay", str(live.answer_delay)]
    group = companions_of(protocol)
    node = "sim-p1" if group else "sim-sim"  # its readiness token: sim-<its device>
    first = ["--device", "p1"] if group else []
    started = [children.start(node, "the simulated participant", [*args, *first], logs / "sim-participant.log")]
    for k in range(1, group + 1):
        extra = ["--device", f"p{k + 1}", "--companion", str(k), "--seed", str(seed + 7919 * k)]
        # where they stand before the session names their trial: the first scenario's place for them
        slot = next(sc.companions[k - 1] for sc in protocol.scenarios.values() if len(sc.companions) >= k)
        extra += ["--kerb", slot.kerb, "--offset", str(slot.offset)]
        log = logs / f"sim-companion-{k}.log"
        started.append(children.start(f"sim-p{k + 1}", f"simulated companion {k}", [*args, *extra], log))
    return started


def _session(s, store, protocol, live: Live, rig: str, children: Children) -> dict:
    say = live.say
    rec = Recorder(s, rig, store)
    pid = store.meta("participant")["id"]
    panel = SessionPanel(s, rig, protocol, pid, unblind=store.color_key() if live.unblind_monitor else None)
    try:
        terminal = LineReader() if not live.sim or live.rehearse or live.answers == "terminal" else None
        ui = PanelUI(
            protocol,
            panel,
            live.answers,
            live.auto_start,
            live.instruction_time,
            reader=terminal,
            out=live.out or sys.stdout,
        )
        panel.state("preflight")
        check = not live.sim or live.rehearse

        def ask_person(m: str) -> str:
            return ui.input(f"{m} > ")

        devices = pedestrian_devices(protocol)
        if not prepare_solvers(s, rig, protocol, say) or not preflight(
            s, rig, live.sim, say, ask_person, check, panel, children, devices
        ):
            say("pre-flight checks failed: fix what is marked ✗ and run again")
            return {"result": "preflight", "deadline_misses": None, "miss_windows": [], "slowest_ticks": []}
        ex = BusExecutor(protocol, s, rig, rec, say=say, children=children)
        result = run_session(store, protocol, ex, ui, say=say)
        st = ask(s, bus.Keys(rig), {"command": "stats"})
        time.sleep(0.3)  # the views show the final state
        return {"result": result, **{k: st.get(k) for k in ("deadline_misses", "miss_windows", "slowest_ticks")}}
    finally:
        panel.close()
        rec.close()
