"""Commands of the lab's nodes — the loop hub, simulated participants, device bridges, rig
calibration, trial control, certificates: each one's flags, then its work."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from ..core.params import key_values
from ..wire.flags import add_bus_flags, add_realtime_flag, answer_delay, count, host_name, port, seconds


def add_loop(sub) -> None:
    lp = sub.add_parser("loop", help="the real-time decision loop node (the rig's Zenoh hub)")
    add_bus_flags(lp, hub=True)
    lp.add_argument("--tracker-device", help="take the tracker only from this device (default: the first heard)")
    lp.add_argument("--joystick-device", help="take the joystick only from this device")
    lp.add_argument("--tracker-timeout", type=seconds, default=0.1, help="watchdog: tracker silence [s] (0.1)")
    lp.add_argument("--joystick-timeout", type=seconds, default=0.5, help="watchdog: joystick silence [s] (0.5)")
    lp.add_argument("--no-preload", action="store_true", help="build the solvers at the first trial, not now")
    add_realtime_flag(lp)
    lp.set_defaults(func=loop)


def loop(args) -> int:
    from ..core.algorithms import NAMES
    from ..wire.bus import Endpoints
    from ..wire.inputs import Watchdog
    from .loop_node import LoopConfig, run_loop_node

    cfg = LoopConfig(
        rig=args.rig,
        tracker_device=args.tracker_device,
        joystick_device=args.joystick_device,
        watchdog=Watchdog(args.tracker_timeout, args.joystick_timeout),
    )
    run_loop_node(
        cfg,
        Endpoints.from_flags(args, hub=True),
        preload=() if args.no_preload else NAMES,
        realtime=not args.no_realtime,
    )
    return 0


def add_sim_participant(sub) -> None:
    from ..core.script import SCRIPTS

    sp = sub.add_parser("sim-participant", help="a simulated participant publishing tracker and joystick at 90 Hz")
    sp.add_argument(
        "--scenario",
        choices=(*SCRIPTS, "follow"),
        required=True,
        help="how to behave; follow: each trial's scenario, by the script the session's state gives",
    )
    sp.add_argument("--seed", type=count(0), default=0)
    sp.add_argument("--device", default="sim", help="device name in the keys (default sim)")
    sp.add_argument("--duration", type=seconds, help="stop after this many seconds (default: until interrupted)")
    sp.add_argument("--stop-tracker-after", type=float, help=argparse.SUPPRESS)
    companion = "a companion in a trial of several pedestrians: the kerb they start from"
    sp.add_argument("--kerb", choices=("near", "opposite"), default="near", help=f"{companion} (default near)")
    sp.add_argument("--offset", type=float, default=0.0, help="... and their place along it [m] (default 0)")
    sp.add_argument("--companion", type=int, choices=(1, 2, 3), help="with follow: play the trial's companion K")
    sp.add_argument(
        "--answer-delay", type=answer_delay, default=1.0, help="seconds the person takes per questionnaire answer (1.0)"
    )
    add_bus_flags(sp, hub=False)
    add_realtime_flag(sp)
    sp.set_defaults(func=sim_participant)


def sim_participant(args) -> int:
    from ..wire.bus import Endpoints
    from .sim_node import run_sim_participant

    counts = run_sim_participant(
        args.scenario,
        args.seed,
        args.rig,
        Endpoints.from_flags(args, hub=False),
        args.device,
        duration=args.duration,
        stop_tracker_after=args.stop_tracker_after,
        realtime=not args.no_realtime,
        answer_delay=args.answer_delay,
        kerb=args.kerb,
        offset=args.offset,
        companion=args.companion or 0,
    )
    print(json.dumps(counts), file=sys.stderr)
    return 0


def add_calibrate(sub) -> None:
    ca = sub.add_parser(
        "calibrate", help="set a rig up with its tracker: the room->scene transform, the wall's corners"
    )
    cas = ca.add_subparsers(dest="what", required=True)
    ct = cas.add_parser("tracker", help="the room->scene transform, from the tracker held on marks taped on the floor")
    ct.add_argument(
        "--protocol", help="the study's protocol: its geometry places the default marks (default: SPEC's geometry)"
    )
    ct.add_argument("--marks", help="YAML 'marks: {name: [x, y]}' in scene coordinates [m], three or more")
    ct.add_argument("--write", metavar="FILE", help="put the result into this protocol's calibration: (else printed)")
    cs = cas.add_parser("screen", help="the wall's four corners measured with the tracker, and an alignment page")
    cs.add_argument("--screen", required=True, help="the screen file to write (YAML, like protocols/screen.yaml)")
    cs.add_argument("--pixels", type=count(16), nargs=2, default=(1920, 1080), help="a new file: the projector's image")
    cs.add_argument("--host", default="127.0.0.1", help="address of the alignment page (default 127.0.0.1)")
    cs.add_argument("--port", type=port, default=8080, help="port of the alignment page (default 8080)")
    cs.add_argument("--no-page", action="store_true", help="measure only; do not start the alignment page")
    cs.add_argument("--protocol", help="the alignment page: the study's protocol, for its geometry and calibration")
    for c in (ct, cs):
        c.add_argument("--device", help="the tracker's device name (default: the first one heard)")
        c.add_argument("--seconds", type=seconds, default=1.5, help="samples averaged per point (default 1.5)")
        add_bus_flags(c, hub=False)
        c.set_defaults(func=calibrate)


def calibrate(args) -> int:
    """``experiment calibrate tracker|screen``: measure with the tracker, fit, report, write."""
    from ..wire import bus
    from ..wire.bus import Endpoints
    from . import calibrate as cal

    say = print
    with bus.session(Endpoints.from_flags(args, hub=False), wait=30.0, say=say) as s:
        sub = s.declare_subscriber(bus.Keys(args.rig).tracker(args.device or "*"), bus.fifo(4096))
        session = cal.tracker_session if args.what == "tracker" else cal.screen_session
        return session(args, s, sub, say)


def add_trial(sub) -> None:
    from ..core.algorithms import NAMES
    from ..core.script import SCRIPTS

    tr = sub.add_parser("trial", help="start, stop or ask a loop node about a trial, or prepare its solver")
    tr.add_argument("action", choices=("start", "stop", "status", "prepare"))
    tr.add_argument("--algorithm", choices=NAMES, default="nia")
    tr.add_argument("--scenario", choices=SCRIPTS)
    tr.add_argument("--color", choices=("red", "green", "blue"))
    tr.add_argument("--trial-id")
    tr.add_argument("--param", action="append", metavar="KEY=VALUE")
    tr.add_argument("--timeout", type=seconds, default=10.0)
    add_bus_flags(tr, hub=False)
    tr.set_defaults(func=trial)


def trial(args) -> int:
    from ..wire import bus
    from ..wire.bus import Endpoints, ask

    req: dict = {"command": args.action}
    if args.action == "start":
        req.update(
            algorithm=args.algorithm,
            scenario=args.scenario or "",
            color=args.color or "",
            trial_id=args.trial_id or "",
            parameters=key_values(args.param, "--param"),
        )
    if args.action == "prepare":  # build the solver for these parameters, waiting until it is ready
        req.update(algorithm=args.algorithm, parameters=key_values(args.param, "--param"))
    with bus.session(Endpoints.from_flags(args, hub=False), say=lambda m: print(m, file=sys.stderr)) as s:
        reply = ask(s, bus.Keys(args.rig), req, timeout=args.timeout)
        while args.action == "prepare" and reply.get("ok") and not reply.get("ready"):
            time.sleep(0.5)
            reply = ask(s, bus.Keys(args.rig), req, timeout=args.timeout)
    print(json.dumps(reply, indent=2))
    return 0 if reply.get("ok") else 1


def add_bridge(sub) -> None:
    br = sub.add_parser(
        "bridge", help="publish a real device: a gamepad trigger, a Vive tracker, or LSL streams (any mocap system)"
    )
    brs = br.add_subparsers(dest="device_kind", required=True)
    gp = brs.add_parser("gamepad", help="an SDL joystick axis or button as the crossing intention (pygame)")
    gp.add_argument("--joystick", type=int, default=0, help="SDL joystick number (default 0)")
    gp.add_argument("--source", choices=("axis", "button"))
    gp.add_argument("--index", type=int, help="axis or button number (default axis 5)")
    gp.add_argument("--released", type=float, help="raw value when released (see --calibrate)")
    gp.add_argument("--pressed", type=float, help="raw value when fully pressed")
    gp.add_argument("--dead-zone", type=float)
    gp.add_argument("--calibrate", type=seconds, metavar="SECONDS", help="print the raw range seen, then exit")
    gp.add_argument("--device", default="gamepad")
    gp.add_argument("--duration", type=seconds)
    add_bus_flags(gp, hub=False)
    add_realtime_flag(gp)
    gp.set_defaults(func=bridge)
    vv = brs.add_parser("vive", help="a Vive tracker's pose through OpenVR (SteamVR must run)")
    vv.add_argument("--serial", help="the tracker's serial number (default: the first tracker)")
    vv.add_argument("--device", default="vive")
    vv.add_argument("--duration", type=seconds)
    add_bus_flags(vv, hub=False)
    add_realtime_flag(vv)
    vv.set_defaults(func=bridge)
    add_lsl_bridge(brs)


LSL_SCOPES = ("machine", "lan")  # lsl.SCOPES, spelled here: building the parser imports no bus (tested)
LSL_AXES = ("x", "-x", "y", "-y", "z", "-z")  # lsl.AXES


def add_lsl_flag(p) -> None:
    p.add_argument(
        "--lsl-scope",
        choices=LSL_SCOPES,
        default="machine",
        help="LSL discovery: this machine only (default), or lan: liblsl's own configuration, the network's",
    )


def add_lsl_bridge(brs) -> None:
    ls = brs.add_parser(
        "lsl", help="any LSL stream as the tracker (a mocap system's) and, optionally, as the crossing intention"
    )
    ls.add_argument(
        "--tracker", required=True, metavar="NAME_OR_QUERY", help="the mocap stream: a name or type='MoCap'"
    )
    ls.add_argument("--joystick", metavar="NAME_OR_QUERY", help="the intention's stream (a response box, a pedal)")
    ls.add_argument("--rig-file", metavar="FILE", help="YAML with lsl: {tracker: {...}, joystick: {...}} mappings")
    ls.add_argument("--channels", type=_channels, help="the tracker stream's channels of its X,Y,Z (default 0,1,2)")
    ls.add_argument(
        "--axes", type=_axes, help="the stream's axes that are the room's x,y,z (default x,y,z; Y-up: x,-z,y)"
    )
    ls.add_argument("--scale", type=float, help="metres per unit of the tracker stream (default 1; millimetres: 0.001)")
    ls.add_argument("--intention-channel", type=int, help="the joystick stream's channel (default 0)")
    ls.add_argument("--source", choices=("axis", "button"), help="the channel is an axis (scaled) or a button (>= 0.5)")
    ls.add_argument("--released", type=float, help="the channel's value when released (default 0)")
    ls.add_argument("--pressed", type=float, help="the channel's value when fully pressed (default 1)")
    ls.add_argument("--wait", type=seconds, help="give up when the streams are not found in this time (default: wait)")
    ls.add_argument("--device", default="lsl", help="device name in the keys (default lsl)")
    ls.add_argument("--duration", type=seconds)
    add_lsl_flag(ls)
    add_bus_flags(ls, hub=False)
    add_realtime_flag(ls)
    ls.set_defaults(func=bridge)


def _channels(text: str) -> tuple[int, int, int]:
    parts = text.split(",")
    if len(parts) != 3 or not all(p.strip().isdigit() for p in parts):
        raise argparse.ArgumentTypeError(f"{text!r}: expected three channel numbers from 0, e.g. 0,1,2")
    a, b, c = (int(p) for p in parts)
    return a, b, c


def _axes(text: str) -> tuple[str, str, str]:
    parts = tuple(p.strip() for p in text.split(","))
    if len(parts) != 3 or not all(p in LSL_AXES for p in parts) or len({p[-1] for p in parts}) != 3:
        raise argparse.ArgumentTypeError(f"{text!r}: expected the stream's axes for room x,y,z, each once, e.g. x,-z,y")
    return parts[0], parts[1], parts[2]


def lsl_bridge(args) -> dict:
    from ..wire.bus import Endpoints
    from ..wire.yamlfile import load_yaml
    from . import lsl

    lsl.use_lsl_config(args.lsl_scope)
    section: dict = {}
    if args.rig_file:
        data, _ = load_yaml(args.rig_file)
        found = data.get("lsl", {}) if isinstance(data, dict) else None
        if not isinstance(found, dict) or set(found) - {"tracker", "joystick"}:
            raise ValueError(f"{args.rig_file}: lsl: expected a mapping with tracker: and joystick:")
        section = found
    x, y, z = args.channels or (None, None, None)
    ax, ay, az = args.axes or (None, None, None)
    flags = {"x_channel": x, "y_channel": y, "z_channel": z, "room_x": ax, "room_y": ay, "room_z": az}
    mapping = lsl.tracker_mapping(section.get("tracker"), {**flags, "scale": args.scale}, "lsl.tracker")
    given = {"index": args.intention_channel, "source": args.source, "released": args.released, "pressed": args.pressed}
    trigger = lsl.lsl_trigger(**(section.get("joystick") or {}), **{k: v for k, v in given.items() if v is not None})
    return lsl.run_lsl_bridge(
        args.tracker,
        args.joystick,
        mapping,
        trigger,
        args.rig,
        Endpoints.from_flags(args, hub=False),
        args.device,
        realtime=not args.no_realtime,
        wait=args.wait if args.wait is not None else math.inf,
        duration=args.duration,
    )


def add_lsl_out(sub) -> None:
    lo = sub.add_parser("lsl-out", help="the rig's LSL outlet: vehicle and pedestrian state, and trial markers")
    lo.add_argument("--rate", type=_rate, default=90.0, help="the state stream's nominal rate [Hz] (the loop's: 90)")
    lo.add_argument("--duration", type=seconds)
    add_lsl_flag(lo)
    add_bus_flags(lo, hub=False)
    lo.set_defaults(func=lsl_out)


def _rate(text: str) -> float:
    try:
        rate = float(text)
    except ValueError:
        rate = math.nan
    if not 1.0 <= rate <= 1000.0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a rate in [1, 1000] Hz")
    return rate


def lsl_out(args) -> int:
    from ..wire.bus import Endpoints
    from .lsl import use_lsl_config
    from .lsl_out import run_lsl_out

    use_lsl_config(args.lsl_scope)
    counts = run_lsl_out(args.rig, Endpoints.from_flags(args, hub=False), args.rate, args.duration)
    print(json.dumps(counts), file=sys.stderr)
    return 0


def bridge(args) -> int:
    from ..core.params import build
    from ..wire.bus import Endpoints
    from . import bridges

    ep = Endpoints.from_flags(args, hub=False)
    if args.device_kind == "lsl":
        print(json.dumps(lsl_bridge(args)), file=sys.stderr)
        return 0
    if args.device_kind == "gamepad":
        mapping = build(
            bridges.TriggerMapping,
            {
                k: v
                for k, v in {
                    "source": args.source,
                    "index": args.index,
                    "released": args.released,
                    "pressed": args.pressed,
                    "dead_zone": args.dead_zone,
                }.items()
                if v is not None
            },
            "bridge gamepad",
        )
        read, stick = bridges.pygame_reader(args.joystick, mapping)
        if args.calibrate:
            print(f"press and release the {mapping.source} {mapping.index} fully for {args.calibrate:g} s ...")
            lo, hi, released, pressed = bridges.calibrate(read, args.calibrate)
            print(f"raw range {lo:.3f} .. {hi:.3f}: use --released {released:.3f} --pressed {pressed:.3f}")
            return 0
        counts = bridges.run_gamepad_bridge(
            read, mapping, args.rig, ep, args.device, not args.no_realtime, stick, duration=args.duration
        )
    else:
        counts = bridges.run_vive_bridge(
            bridges.openvr_reader(args.serial),
            args.rig,
            ep,
            args.device,
            realtime=not args.no_realtime,
            duration=args.duration,
        )
    print(json.dumps(counts), file=sys.stderr)
    return 0


def add_lab_certs(sub) -> None:
    lc = sub.add_parser("lab-certs", help="a lab's certificate authority and a TLS certificate per role (openssl)")
    lc.add_argument("--out", required=True, help="directory for ca.pem, ca.key and <role>.pem, <role>.key")
    lc.add_argument(
        "--role",
        action="append",
        help="a role to make a certificate for (repeatable; default: loop, session, device, simulated, view, monitor)",
    )
    lc.add_argument(
        "--host",
        type=host_name,
        action="append",
        default=[],
        help="a name or address the hub is reached at (repeatable)",
    )
    lc.add_argument(
        "--hub",
        action="append",
        help="the role whose certificate serves TLS at --host (repeatable; default: loop, the rig's hub)",
    )
    lc.add_argument("--days", type=count(1), default=825, help="validity (default 825 days)")
    lc.set_defaults(func=lab_certs)


def lab_certs(args) -> int:
    from pathlib import Path

    from ..wire.access import ROLES
    from .certs import make_certs

    make_certs(Path(args.out), args.role or list(ROLES), args.host, args.days, args.hub or ["loop"])
    return 0
