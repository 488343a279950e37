"""Commands of the views: the participant's page and the experimenter's monitor."""

from __future__ import annotations

import sys
from pathlib import Path

from ..wire.bus import Endpoints
from ..wire.flags import page_host


def participant(args) -> int:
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


def monitor(args) -> int:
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
