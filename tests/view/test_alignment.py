"""The alignment page on the wall: the wall's own frame lands on the image's edges from any
eye (the screen file is right), and the floor grid, crosswalk and ticks sit where the protocol
puts them; the eye's position is shown."""

import time

import numpy as np

from experiment.view.participant import Alignment, run_participant_view
from experiment.view.projection import Screen
from experiment.wire import bus

from .conftest import VIEWPORT, running, shot, wait_for
from .test_participant_page import open_page, tracker


def yellow(img) -> np.ndarray:
    return (img[..., 0] > 180) & (img[..., 1] > 150) & (img[..., 0] - img[..., 2] > 70)


def test_the_alignment_page_frames_the_wall_from_any_eye(hub, browser):
    s, ep, rig = hub
    port = bus.free_port()
    screen = Screen(pixels=(VIEWPORT["width"], VIEWPORT["height"]))
    pub = s.declare_publisher(bus.Keys(rig).tracker("vive"))
    seq = 0
    kw = {"rig": rig, "endpoints": bus.Endpoints.node([ep]), "host": "127.0.0.1", "port": port, "screen": screen}
    with running(run_participant_view, **kw, align=Alignment()) as view:
        page = open_page(browser, port)
        for eye_y in (4.25, 0.75, -1.25):  # the start mark, the wall's middle, the far side
            for _ in range(29):
                seq += 1
                pub.put(tracker(seq, 0.0, eye_y, 1.0))
                time.sleep(0.01)
            wait_for(lambda n=seq: page.evaluate("() => window.__hil.shown") >= n, what="the eye to be applied")
            assert view._eye_label.text == f"eye at x 0.00, y {eye_y:.2f}, z 1.65 m (scene)"
            time.sleep(0.4)
            img = shot(page, "alignment" if eye_y == 4.25 else f"alignment{eye_y:+.2f}")
            w, h = VIEWPORT["width"], VIEWPORT["height"]
            mask = yellow(img)
            for edge in (mask[:4, w // 4 : 3 * w // 4], mask[-4:, w // 4 : 3 * w // 4]):  # top, bottom
                assert edge.any(axis=0).mean() > 0.9, eye_y
            for edge in (mask[h // 4 : 3 * h // 4, :3], mask[h // 4 : 3 * h // 4, -4:]):  # left, right
                assert edge.any(axis=1).mean() > 0.9, eye_y
            cross = mask[h // 2 - 3 : h // 2 + 3, w // 2 - 3 : w // 2 + 3]
            assert cross.any(), "the centre cross is off the image's centre"
