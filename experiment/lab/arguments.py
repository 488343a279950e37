"""The ``experiment`` subcommands of the lab's nodes — the loop hub, simulated participants,
device bridges, rig calibration, trial control, certificates: argument parsing only; the
work is in :mod:`experiment.lab.commands`."""

from __future__ import annotations

import argparse
import ipaddress
import re

from ..wire.flags import add_bus_flags, add_realtime_flag, answer_delay, count, flag_type, port, seconds

_DNS = re.compile(
    r"^(?=.{1,253}$)([A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$"
)


def _host_name(text: str) -> str | None:
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        return text if _DNS.match(text) else None


host_name = flag_type(_host_name, bool, "a DNS name (letters, digits, '-' and dots) or an IP address")


def add_lab_commands(sub) -> None:
    from ..core.algorithms import NAMES
    from ..core.people import BEHAVIOURS, SCENARIOS

    lp = sub.add_parser("loop", help="the real-time decision loop node (the rig's Zenoh hub)")
    add_bus_flags(lp, hub=True)
    lp.add_argument("--tracker-device", help="take the tracker only from this device (default: the first heard)")
    lp.add_argument("--joystick-device", help="take the joystick only from this device")
    lp.add_argument("--tracker-timeout", type=seconds, default=0.1, help="watchdog: tracker silence [s] (0.1)")
    lp.add_argument("--joystick-timeout", type=seconds, default=0.5, help="watchdog: joystick silence [s] (0.5)")
    lp.add_argument("--no-preload", action="store_true", help="build the solvers at the first trial, not now")
    add_realtime_flag(lp)
    lp.set_defaults(func="lab.commands:loop")

    sp = sub.add_parser("sim-participant", help="a simulated participant publishing tracker and joystick at 90 Hz")
    sp.add_argument(
        "--scenario",
        choices=(*BEHAVIOURS, "follow"),
        required=True,
        help="how to behave; follow: as each trial_started event says",
    )
    sp.add_argument("--seed", type=count(0), default=0)
    sp.add_argument("--device", default="sim", help="device name in the keys (default sim)")
    sp.add_argument("--duration", type=seconds, help="stop after this many seconds (default: until interrupted)")
    sp.add_argument("--stop-tracker-after", type=float, help=argparse.SUPPRESS)
    sp.add_argument(
        "--answer-delay", type=answer_delay, default=1.0, help="seconds the person takes per questionnaire answer (1.0)"
    )
    add_bus_flags(sp, hub=False)
    add_realtime_flag(sp)
    sp.set_defaults(func="lab.commands:sim_participant")

    br = sub.add_parser("bridge", help="publish a real device: a gamepad trigger or a Vive tracker")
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
    gp.set_defaults(func="lab.commands:bridge")
    vv = brs.add_parser("vive", help="a Vive tracker's pose through OpenVR (SteamVR must run)")
    vv.add_argument("--serial", help="the tracker's serial number (default: the first tracker)")
    vv.add_argument("--device", default="vive")
    vv.add_argument("--duration", type=seconds)
    add_bus_flags(vv, hub=False)
    add_realtime_flag(vv)
    vv.set_defaults(func="lab.commands:bridge")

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
        c.set_defaults(func="lab.commands:calibrate")

    tr = sub.add_parser("trial", help="start, stop or ask a loop node about a trial, or prepare its solver")
    tr.add_argument("action", choices=("start", "stop", "status", "prepare"))
    tr.add_argument("--algorithm", choices=NAMES, default="nia")
    tr.add_argument("--scenario", choices=SCENARIOS)
    tr.add_argument("--color", choices=("red", "green", "blue"))
    tr.add_argument("--trial-id")
    tr.add_argument("--param", action="append", metavar="KEY=VALUE")
    tr.add_argument("--timeout", type=seconds, default=10.0)
    add_bus_flags(tr, hub=False)
    tr.set_defaults(func="lab.commands:trial")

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
    lc.set_defaults(func="lab.commands:lab_certs")
