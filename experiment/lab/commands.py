"""Commands of the lab's nodes: the loop hub, simulated participants, device bridges, trial control."""

from __future__ import annotations

import json
import sys
import time

from ..core.params import key_values
from ..wire.bus import Endpoints


def loop(args) -> int:
    from ..core.algorithms import NAMES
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


def sim_participant(args) -> int:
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
    )
    print(json.dumps(counts), file=sys.stderr)
    return 0


def calibrate(args) -> int:
    """``experiment calibrate tracker|screen``: measure with the tracker, fit, report, write."""
    from ..wire import bus
    from . import calibrate as cal

    say = print
    with bus.session(Endpoints.from_flags(args, hub=False), wait=30.0, say=say) as s:
        sub = s.declare_subscriber(bus.Keys(args.rig).tracker(args.device or "*"), bus.fifo(4096))
        session = cal.tracker_session if args.what == "tracker" else cal.screen_session
        return session(args, s, sub, say)


def trial(args) -> int:
    from ..wire import bus
    from ..wire.bus import ask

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


def bridge(args) -> int:
    from ..core.params import build
    from . import bridges

    ep = Endpoints.from_flags(args, hub=False)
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


def lab_certs(args) -> int:
    from pathlib import Path

    from ..wire.access import ROLES
    from .certs import make_certs

    make_certs(Path(args.out), args.role or list(ROLES), args.host, args.days, args.hub or ["loop"])
    return 0
