"""The participant's page in a real browser: the street and the approaching car, a camera
only the tracker moves, and the exact off-axis projection."""

import math
import time

import numpy as np
import pytest
from scipy import ndimage

from experiment.view.participant import run_participant_view
from experiment.view.projection import Screen, project
from experiment.wire import bus
from experiment.wire.messages import TrackerMessage, VehicleMessage, encode_tracker, encode_vehicle

from .conftest import VIEWPORT, address, running, settled_shot, shot, wait_for


def vehicle(seq: int, x: float, color: str = "red", state: str = "running") -> bytes:
    return encode_vehicle(
        VehicleMessage(seq, time.monotonic(), seq, state, color, seq / 90, x, 8.0, 0.0, 4.0, 0.0, 0.0, 0.0, math.nan)
    )


def tracker(seq: int, x: float, y: float, z: float = 1.0) -> bytes:
    return encode_tracker(TrackerMessage(seq, time.monotonic(), x, y, z, 1.0, 0.0, 0.0, 0.0))


def open_page(browser, port: int, query: str = ""):
    page = browser.new_page()
    page.goto(address(port) + query)
    page.wait_for_function("window.__hil && window.__hil.configure && window.__hil.frames", timeout=30000)
    return page


def red_pixels(img) -> int:
    """Pixels of the red car's paint, however it is lit."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.sum((r > 70) & (r > 2.5 * g) & (r > 2.5 * b)))


def test_the_page_shows_the_street_and_the_car_coming_closer(hub, browser):
    s, ep, rig = hub
    port = bus.free_port()
    keys = bus.Keys(rig)
    pub = s.declare_publisher(keys.vehicle)
    with running(run_participant_view, rig=rig, endpoints=bus.Endpoints.node([ep]), host="127.0.0.1", port=port):
        page = open_page(browser, port)
        for seq in range(1, 20):
            pub.put(vehicle(seq, 70.0))
            time.sleep(0.02)
        time.sleep(1.5)
        far = shot(page, "participant-far")
        for seq in range(20, 40):
            pub.put(vehicle(seq, 10.0))
            time.sleep(0.02)
        time.sleep(1.5)
        near = shot(page, "participant")
    assert far.std() > 20 and len(np.unique(far.reshape(-1, 3) // 16, axis=0)) > 20  # a scene, not a blank page
    assert np.abs(far - near).mean() > 0.3  # the car moved
    assert red_pixels(near) > 4 * max(red_pixels(far), 1) and red_pixels(near) > 500  # and grew as it came


def test_no_mouse_wheel_touch_or_key_moves_the_camera(hub, browser):
    _s, ep, rig = hub
    port = bus.free_port()
    with running(run_participant_view, rig=rig, endpoints=bus.Endpoints.node([ep]), host="127.0.0.1", port=port):
        # at a fixed resolution: under load, viser's adaptive one steps down and back, and every edge moves
        page = open_page(browser, port, "?fixedDpr=1")
        before = settled_shot(page, "locked-before")
        matrix = page.evaluate("() => window.__viserMutable.camera.matrixWorld.elements.slice()")
        page.mouse.move(320, 180)
        page.mouse.down()
        page.mouse.move(100, 60, steps=10)
        page.mouse.up()
        page.mouse.down(button="right")
        page.mouse.move(500, 300, steps=10)
        page.mouse.up(button="right")
        page.mouse.wheel(0, 800)
        for key in ("w", "a", "s", "d", "ArrowUp", "ArrowLeft", "q", "e"):
            page.keyboard.press(key)
        time.sleep(1.0)
        after = shot(page, "locked-after")
        assert page.evaluate("() => window.__viserMutable.camera.matrixWorld.elements.slice()") == pytest.approx(matrix)
    assert np.abs(before - after).mean() < 0.5


MARKERS = {  # scene positions [m] and a color nothing else in the street has
    "magenta": ((5.0, 0.5, 1.4), (255, 0, 255)),
    "cyan": ((8.0, -2.0, 2.6), (0, 255, 255)),
    "yellow": ((4.0, 3.0, 0.9), (255, 255, 0)),
}


def centroid(img, rgb) -> tuple[float, float]:
    top = img.max(axis=2).astype(float)
    # a lit marker keeps its hue: its full channels near the brightest, its empty ones far below
    score = top > 50
    for i, w in enumerate(rgb):
        score &= img[..., i] > 0.6 * top if w else img[..., i] < 0.55 * top
    blobs, n = ndimage.label(score)
    assert n, f"marker {rgb} not found"
    largest = 1 + int(np.argmax(ndimage.sum(score, blobs, range(1, n + 1))))  # the marker, not a stray pixel
    ys, xs = np.nonzero(blobs == largest)
    assert len(xs) > 10, f"marker {rgb} not found"
    return float(xs.mean()) + 0.5, float(ys.mean()) + 0.5  # pixel centres


def test_markers_land_within_a_pixel_of_the_analytic_off_axis_projection(hub, browser):
    s, ep, rig = hub
    port = bus.free_port()
    screen = Screen(pixels=(VIEWPORT["width"], VIEWPORT["height"]))
    pub = s.declare_publisher(bus.Keys(rig).tracker("vive"))
    endpoints = bus.Endpoints.node([ep])
    shots, seq = {}, 0
    with running(run_participant_view, rig=rig, endpoints=endpoints, host="127.0.0.1", port=port, screen=screen) as v:
        for name, (pos, rgb) in MARKERS.items():
            # a thin square parallel to the screen: its image is a square centred on its centre's image
            v.server.scene.add_box(f"/marker/{name}", dimensions=(0.01, 0.3, 0.3), color=rgb, position=pos)
        page = open_page(browser, port)
        for eye_y in (0.75, 2.75, -1.25):  # the screen's centre line, and 2 m to either side
            for _ in range(29):
                seq += 1
                pub.put(tracker(seq, 0.0, eye_y, 1.0))
                time.sleep(0.01)
            wait_for(lambda n=seq: page.evaluate("() => window.__hil.shown") >= n, what="the eye to be applied")
            time.sleep(0.5)
            shots[eye_y] = shot(page, f"projection-{eye_y:+.2f}")
    for eye_y, img in shots.items():
        eye = (0.0, eye_y, 1.0 + screen.eye_offset[2])
        errors = {}
        for name, (pos, rgb) in MARKERS.items():
            u, v_ = project(eye, pos, screen)
            cu, cv = centroid(img, rgb)
            errors[name] = math.hypot(cu - u, cv - v_)
            assert errors[name] <= 1.0, (eye_y, name, (cu, cv), (u, v_))
        print(f"eye y {eye_y:+.2f} m: marker errors " + ", ".join(f"{k} {v:.2f} px" for k, v in errors.items()))


def test_a_view_that_joins_mid_trial_on_a_loop_only_rig_draws_that_trials_street(browser, tmp_path):
    """No session speaks: the view asks the loop node for the running trial's scene
    (trial/scene) and draws the street at its scale, the car in its color."""
    import json
    import os
    import signal
    import subprocess
    import sys

    import jsonschema

    from tests.conftest import ROOT

    rig, ep = f"j{os.getpid()}x{time.monotonic_ns() % 100000}", f"tcp/127.0.0.1:{bus.free_port()}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "experiment", "loop", "--rig", rig, "--listen", ep, "--no-preload", "--no-realtime"]
    loop = subprocess.Popen(cmd, env=env, stdout=open(tmp_path / "loop.log", "w"), stderr=subprocess.STDOUT)
    port, keys = bus.free_port(), bus.Keys(rig)
    start = {"command": "start", "algorithm": "nia", "color": "blue", "scenario": "crossing", "require_inputs": False}
    start |= {"geometry": {"lane_width": 6.0, "veh_start": 40.0}, "trial": {"timeout": 60}}
    try:
        with bus.session(bus.Endpoints.node([ep]), wait=30.0, say=lambda m: None) as s:
            bus.ask(s, keys, {"command": "status"}, timeout=60.0)
            assert bus.ask(s, keys, start)["ok"]
            time.sleep(0.5)  # the trial runs; only now does the view start
            kw = {"rig": rig, "endpoints": bus.Endpoints.node([ep]), "host": "127.0.0.1", "port": port}
            with running(run_participant_view, **kw) as view:
                page = open_page(browser, port)
                wait_for(lambda: view.geometry.lane_width == 6.0, 20, "the trial's street")
                time.sleep(1.0)
                img = shot(page, "participant-joined-mid-trial")
                scene = dict(view.feed.scene)
            bus.ask(s, keys, {"command": "stop", "reason": "seen"})
    finally:
        loop.send_signal(signal.SIGINT)
        loop.wait(15)
    schema = json.loads((ROOT / "docs" / "schemas" / "trial-scene.schema.json").read_text())
    jsonschema.validate(scene, schema)
    assert scene["running"] and scene["color"] == "blue" and scene["scene"]["geometry"]["lane_width"] == 6.0
    assert "nia" not in json.dumps(scene) and "trial_id" not in scene  # never the algorithm, nor an id
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert int(np.sum((b > 90) & (b > 2 * r) & (b > 1.3 * g))) > 50  # the blue car, drawn
    assert img[:15, 280:360].mean() > 150  # under a daylight sky, not the black of a page without one


def yellow_pixels(img) -> int:
    """Pixels of the first road user's yellow paint, however it is lit."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.sum((r > 110) & (g > 0.7 * r) & (r > 2.5 * b)))


def test_other_road_users_are_drawn_on_their_lane_where_their_script_puts_them_on_both_pages(browser, tmp_path):
    """A loop-only rig runs a trial on a two-lane street with a car standing on the far lane
    20 m up the road: the participant's page draws it (yellow, where none was before) and both
    views place it where its script says; the next trial, without traffic, has none."""
    import os
    import signal
    import subprocess
    import sys

    from experiment.core.traffic import RoadUser
    from experiment.view.monitor import run_monitor_view
    from tests.conftest import ROOT

    rig, ep = f"r{os.getpid()}x{time.monotonic_ns() % 100000}", f"tcp/127.0.0.1:{bus.free_port()}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "experiment", "loop", "--rig", rig, "--listen", ep, "--no-preload", "--no-realtime"]
    loop = subprocess.Popen(cmd, env=env, stdout=open(tmp_path / "loop.log", "w"), stderr=subprocess.STDOUT)
    keys, pport, mport = bus.Keys(rig), bus.free_port(), bus.free_port()
    standing = {"lane": 1, "distance": 20.0, "speed": 0.0}  # in view, beyond the lane the test vehicle comes on
    start = {"command": "start", "algorithm": "nia", "color": "blue", "require_inputs": False}
    start |= {"geometry": {"lanes": 2, "veh_start": 60.0}, "trial": {"timeout": 60}}
    kw = {"rig": rig, "endpoints": bus.Endpoints.node([ep]), "host": "127.0.0.1"}
    try:
        with (
            bus.session(bus.Endpoints.node([ep]), wait=30.0, say=lambda m: None) as s,
            running(run_participant_view, **kw, port=pport) as view,
            running(run_monitor_view, **kw, port=mport) as monitor,
        ):
            bus.ask(s, keys, {"command": "status"}, timeout=60.0)
            page = open_page(browser, pport)
            assert bus.ask(s, keys, {**start, "traffic": [standing]})["ok"]
            wait_for(lambda: len(view.traffic.cars) == 1 and view.traffic.cars[0].frame.visible, 20, "the road user")
            wait_for(lambda: len(monitor.traffic.cars) == 1, 20, "the road user on the monitor")
            time.sleep(1.0)
            with_traffic = shot(page, "participant-traffic")
            u = RoadUser(**standing)
            for v in (view, monitor):
                assert v.traffic.users == (u,)
                assert tuple(v.traffic.cars[0].frame.position) == pytest.approx((20.0, -v.geometry.lane_width, 0.0))
            bus.ask(s, keys, {"command": "stop", "reason": "seen"})
            time.sleep(0.5)
            assert bus.ask(s, keys, start)["ok"]
            wait_for(lambda: view.traffic.users == () and view.car.frame.visible, 20, "a trial without traffic")
            time.sleep(1.0)
            without = shot(page, "participant-no-traffic")
            bus.ask(s, keys, {"command": "stop", "reason": "seen"})
    finally:
        loop.send_signal(signal.SIGINT)
        loop.wait(15)
    assert yellow_pixels(with_traffic) > 200 and yellow_pixels(without) < 20, (
        yellow_pixels(with_traffic),
        yellow_pixels(without),
    )
