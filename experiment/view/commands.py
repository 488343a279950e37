"""Commands of the views: the participant's page and the experimenter's monitor."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..wire.flags import add_bus_flags, page_host, port


def add_view(sub) -> None:
    vw = sub.add_parser("view", help="the browser views: the participant's page and the experimenter's monitor")
    vws = vw.add_subparsers(dest="view", required=True)
    _add_participant(vws)
    _add_monitor(vws)


def _add_participant(vws) -> None:
    vp = vws.add_parser(
        "participant", help="the street and the car as the participant sees them, and the questionnaires"
    )
    vp.add_argument("--host", default="127.0.0.1", help="address to serve the page on (default 127.0.0.1)")
    vp.add_argument("--port", type=port, default=8080, help="port of the page (default 8080)")
    vp.add_argument(
        "--screen", help="the rig's wall screen (YAML, e.g. protocols/screen.yaml): head-coupled projection"
    )
    vp.add_argument(
        "--align", action="store_true", help="the alignment page: floor grid, crosswalk, 1 m ticks, the wall's frame"
    )
    vp.add_argument("--protocol", help="--align: the study's protocol, for its geometry and calibration")
    vp.add_argument(
        "--pedestrian",
        type=pedestrian_number,
        default=1,
        metavar="K",
        help="in a trial of several pedestrians, the page is pedestrian K's (1-4, default 1): "
        "the camera follows their tracker, the others are drawn",
    )
    add_bus_flags(vp, hub=False)
    vp.set_defaults(func=participant)


def pedestrian_number(text: str) -> int:
    """``--pedestrian``: a pedestrian's number in a trial, 1 to 4."""
    from ..wire.messages import MAX_PEDESTRIANS

    try:
        k = int(text)
    except ValueError:
        k = 0
    if not 1 <= k <= MAX_PEDESTRIANS:
        raise argparse.ArgumentTypeError(f"{text!r} is not a pedestrian's number; allowed: 1 to {MAX_PEDESTRIANS}")
    return k


def participant(args) -> int:
    from ..wire.bus import Endpoints
    from .participant import run_participant_view
    from .projection import load_screen

    screen = load_screen(Path(args.screen)) if args.screen else None
    page_host(args.host, args.insecure, "participant's view")
    run_participant_view(
        args.rig,
        Endpoints.from_flags(args, hub=False),
        args.host,
        args.port,
        screen,
        say=lambda m: print(m, file=sys.stderr, flush=True),
        align=alignment(args.protocol) if args.align else None,
        pedestrian=args.pedestrian,
    )
    return 0


def alignment(protocol: str | None):
    """The alignment page's floor marks and room→scene calibration: the protocol's
    ``geometry`` and ``calibration`` (SPEC's defaults without one)."""
    import yaml

    from ..core.params import ConfigError, build
    from ..core.scene import Calibration, Geometry
    from .participant import Alignment

    if protocol is None:
        return Alignment()
    try:
        data = yaml.safe_load(Path(protocol).read_text()) or {}
    except (OSError, yaml.YAMLError) as e:
        raise ConfigError(f"{protocol}: cannot read it as YAML ({e})") from None
    return Alignment(
        build(Geometry, data.get("geometry") or {}, f"{protocol}: geometry"),
        build(Calibration, data.get("calibration") or {}, f"{protocol}: calibration"),
    )


def _add_monitor(vws) -> None:
    vm = vws.add_parser("monitor", help="the experimenter's monitor: bird's-eye view, live plots, timing, controls")
    vm.add_argument("--host", default="127.0.0.1", help="address to serve the page on (default 127.0.0.1)")
    vm.add_argument("--port", type=port, default=8081, help="port of the page (default 8081)")
    add_bus_flags(vm, hub=False)
    vm.set_defaults(func=monitor)


def monitor(args) -> int:
    from ..wire.bus import Endpoints
    from .monitor import run_monitor_view

    page_host(args.host, args.insecure, "experimenter's monitor")
    run_monitor_view(
        args.rig,
        Endpoints.from_flags(args, hub=False),
        args.host,
        args.port,
        say=lambda m: print(m, file=sys.stderr, flush=True),
    )
    return 0
