"""Setting a rig up with its own tracker (``experiment calibrate``): the tracker, held still
on each mark or corner the experimenter is asked for, is averaged over the bus; the fits
are :mod:`experiment.core.rig_fit`'s; the results are written into the YAML files the
lab already has (a protocol's ``calibration:``, a screen file's corners), comments kept."""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml

from ..core.rig_fit import Fit, fit_calibration, fit_wall
from ..core.scene import Calibration
from ..wire import bus
from ..wire.messages import WireError, decode_tracker

HOLD_STILL = 0.01  # [m] the samples' spread (standard deviation, per axis) a mark may have
CORNERS = ("lower left", "lower right", "upper right", "upper left")  # of the projected image, as seen
Corner = tuple[float, float, float]  # [m] a point of the wall, in room axes


def still_position(sub, seconds: float, spread: float = HOLD_STILL, timeout: float = 10.0) -> np.ndarray:
    """The tracker's mean room position over ``seconds`` of samples; an error if it moved
    (more than ``spread``) or fell silent. Samples that fail validation are dropped."""
    while sub.try_recv() is not None:  # what came before the experimenter said "here"
        pass
    got: list[tuple[float, float, float]] = []
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        sample = sub.try_recv()
        if sample is None:
            if time.monotonic() - start > timeout:
                break
            time.sleep(0.002)
            continue
        try:
            m = decode_tracker(sample.payload.to_bytes())
        except WireError:
            continue
        got.append((m.x, m.y, m.z))
    if len(got) < 10 * seconds:
        raise ValueError(f"only {len(got)} tracker samples in {seconds:g} s: is the tracker bridge running?")
    pts = np.asarray(got)
    moved = float(pts.std(axis=0).max())
    if moved > spread:
        raise ValueError(f"the tracker moved ({100 * moved:.1f} cm): hold it still on the mark")
    return pts.mean(axis=0)


def measure(
    points: list[str],
    sub,
    ask: Callable[[str], str],
    say: Callable[[str], None],
    seconds: float,
) -> list[np.ndarray]:
    """Each named point measured in turn: the experimenter places the tracker and presses Enter."""
    out = []
    for i, name in enumerate(points, start=1):
        while True:
            ask(f"[{i}/{len(points)}] put the tracker on the {name}, hold it still, press Enter > ")
            try:
                p = still_position(sub, seconds)
            except ValueError as e:
                say(f"   ✗ {e}; again")
                continue
            say(f"   ✓ room ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m")
            out.append(p)
            break
    return out


def report(fit: Fit, names: list[str], say: Callable[[str], None]) -> None:
    for name, r in zip(names, fit.residuals):
        say(f"   {name:42s} residual {100 * r:5.2f} cm")
    say(f"   rms {100 * fit.rms:.2f} cm, max {100 * max(fit.residuals):.2f} cm")
    if max(fit.residuals) > 0.05:
        say("   ⚠ a residual over 5 cm: a mark measured on the wrong spot, or marks taped off their place")


def calibration_yaml(cal: Calibration, fit: Fit) -> str:
    return (
        f"calibration: {{yaw: {cal.yaw:.6f}, offset_x: {cal.offset_x:.4f}, offset_y: {cal.offset_y:.4f}}}"
        f"   # experiment calibrate tracker, {time.strftime('%Y-%m-%d')}: rms {100 * fit.rms:.2f} cm"
    )


def write_calibration(path: Path, cal: Calibration, fit: Fit) -> None:
    """Replace the file's top-level ``calibration:`` (a line or a block) or add one; the
    rest of the file, comments included, stays as it was."""
    text = path.read_text() if path.exists() else ""
    line = calibration_yaml(cal, fit)
    block = re.compile(r"^calibration:.*\n(?:[ \t]+.*\n|[ \t]*\n)*", re.M)
    if block.search(text + "\n"):
        text = block.sub(line + "\n", text + "\n", count=1).rstrip("\n") + "\n"
    else:
        text = text + ("" if text.endswith("\n") or not text else "\n") + line + "\n"
    _replace(path, text)


def write_screen(path: Path, fit: Fit, pixels: tuple[int, int] = (1920, 1080)) -> None:
    """Put the fitted corners into a screen file (keeping its pixels, eye offset and comments),
    or make one."""
    ll, lr, ul = wall_corners(fit)
    stamp = f"experiment calibrate screen, {time.strftime('%Y-%m-%d')}: rms {100 * fit.rms:.2f} cm"
    if not path.exists():
        _replace(
            path,
            f"# the rig's wall screen ({stamp})\nscreen:\n  lower_left: {list(ll)}\n  lower_right: {list(lr)}\n"
            f"  upper_left: {list(ul)}\n  pixels: {list(pixels)}\neye_offset: [0.0, 0.0, 0.65]\n",
        )
        return
    text = path.read_text()
    for key, value in (("lower_left", ll), ("lower_right", lr), ("upper_left", ul)):
        found = re.search(rf"^(\s+){key}:.*$", text, re.M)
        if found is None:
            raise ValueError(f"{path}: screen.{key}: not found; expected a screen file (protocols/screen.yaml)")
        text = f"{text[: found.start()]}{found.group(1)}{key}: {list(value)}   # {stamp}{text[found.end() :]}"
    yaml.safe_load(text)  # still a YAML file
    _replace(path, text)


def wall_corners(fit: Fit) -> tuple[Corner, Corner, Corner]:
    """What :func:`fit_wall` fitted: the lower left, lower right and upper left corners."""
    return cast("tuple[Corner, Corner, Corner]", fit.value)  # Fit.value, typed object, holds either fit's result


def _replace(path: Path, text: str) -> None:
    """Write by rename: a crash leaves the old file or the new one, never half of one."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def marks_of(marks_file: str | None, protocol_file: str | None) -> dict[str, tuple[float, float]]:
    """The floor marks to measure: a marks file's, or the defaults placed by the protocol's
    geometry (SPEC's without one). Errors name the file, the key and what is allowed."""
    from ..core.params import ConfigError, build
    from ..core.rig_fit import floor_marks
    from ..core.scene import Geometry

    if marks_file is None:
        geometry: dict[str, Any] = {}
        if protocol_file is not None:
            protocol = _yaml_file(Path(protocol_file)) or {}
            if not isinstance(protocol, dict):
                raise ConfigError(f"{protocol_file}: expected a mapping at the top level")
            geometry = protocol.get("geometry") or {}
        return floor_marks(build(Geometry, geometry, f"{protocol_file}: geometry"))
    data = _yaml_file(Path(marks_file))
    marks = data.get("marks") if isinstance(data, dict) else None
    if not isinstance(marks, dict) or len(marks) < 3:
        raise ConfigError(f"{marks_file}: marks: expected three or more 'name: [x, y]' in scene coordinates [m]")
    out: dict[str, tuple[float, float]] = {}
    for name, xy in marks.items():
        ok = isinstance(xy, list) and len(xy) == 2
        if not ok or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) < 1000 for v in xy):
            raise ConfigError(f"{marks_file}: marks.{name}: {xy!r} is not allowed; expected [x, y] in metres")
        out[str(name)] = (float(xy[0]), float(xy[1]))
    return out


def _yaml_file(path: Path) -> object:
    """The file's YAML, whatever it holds; errors name the file."""
    from ..core.params import ConfigError

    try:
        return yaml.safe_load(path.read_text())
    except OSError as e:
        raise ConfigError(f"{path}: cannot read it ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML ({e})") from None


def tracker_session(args, s, sub, say: Callable[[str], None]) -> int:
    """``experiment calibrate tracker``: the floor marks measured, the transform fitted and
    reported, and written into the protocol (or printed)."""
    marks = marks_of(args.marks, args.protocol)
    say(f"{len(marks)} marks on the floor, in scene coordinates [m] (x along the road, y across it):")
    for name, (x, y) in marks.items():
        say(f"   {name:42s} ({x:6.2f}, {y:6.2f})")
    measured = measure(list(marks), sub, input, say, args.seconds)
    fit = fit_calibration([(float(p[0]), float(p[1])) for p in measured], list(marks.values()))
    c = fit.value
    assert isinstance(c, Calibration)  # Fit.value, typed object, holds either fit's result
    say(f"room → scene: yaw {math.degrees(c.yaw):.2f}°, offset ({c.offset_x:.3f}, {c.offset_y:.3f}) m")
    report(fit, list(marks), say)
    if args.write:
        write_calibration(Path(args.write), c, fit)
        say(f"written to {args.write} (calibration:); participants created from now on use it")
    else:
        say(calibration_yaml(c, fit))
        say("put this line into the study's protocol, or run again with --write PROTOCOL")
    return 0


def screen_session(args, s, sub, say: Callable[[str], None]) -> int:
    """``experiment calibrate screen``: the alignment page on the wall (once a screen file
    exists), the four corners measured, the file written, and the page shown again with it."""
    import tempfile

    from .children import Children

    path, keys = Path(args.screen), bus.Keys(args.rig)
    log = Path(tempfile.gettempdir()) / f"hil-align-{args.rig}.log"
    connect = [x for e in (args.connect or ["tcp/127.0.0.1:7447"]) for x in ("--connect", e)]
    with Children(say) as children:

        def page() -> None:
            if args.no_page or not path.exists():
                return
            children.stop()
            view = ["view", "participant", "--align", "--screen", str(path), "--host", args.host]
            view += ["--protocol", args.protocol] if args.protocol else []
            child = children.start(
                "view-participant",
                "the alignment page",
                [*view, "--port", str(args.port), "--rig", args.rig, *connect],
                log,
            )
            children.wait_ready(s, keys, [child])
            say(f"alignment page on the wall: http://{args.host}:{args.port}  (full screen: F11; log {log})")

        page()
        say("the four corners of the projected image, as the participant sees them; the tracker's centre on each:")
        fit = fit_wall(*measure([f"{c} corner" for c in CORNERS], sub, input, say, args.seconds))
        ll, lr, ul = wall_corners(fit)
        width, height = math.dist(ll, lr), math.dist(ll, ul)
        say(f"the wall: {width:.3f} m × {height:.3f} m, lower left at ({ll[0]:.3f}, {ll[1]:.3f}, {ll[2]:.3f}) m")
        report(fit, [f"{c} corner" for c in CORNERS], say)
        write_screen(path, fit, tuple(args.pixels))
        say(f"written to {path}")
        if not args.no_page:
            page()
            input("check the alignment: the frame on the wall's edges, the grid on the floor's marks; Enter ends > ")
    return 0
