"""The experimenter's monitor in a real browser shows the running trial, the loop's health,
and the algorithm only when the session unblinds it."""

import math
import time

from experiment.view.monitor import run_monitor_view
from experiment.wire import bus
from experiment.wire.messages import VehicleMessage, encode_json, encode_vehicle

from .conftest import address, running, shot

ROGUE = 'vive<img src=x onerror="window.__pwned=1">'  # a device's name is whatever its bridge says


def test_the_monitor_shows_the_running_trial(hub, browser):
    s, ep, rig = hub
    keys = bus.Keys(rig)
    vehicle, state = s.declare_publisher(keys.vehicle), s.declare_publisher(keys.session_state)
    progress = s.declare_publisher(keys.session_progress)
    done = [
        {"number": 1, "attempt": 1, "scenario": "crossing", "color": "red", "status": "complete", "end": "complete",
         "T_end": 8.3, "flags": []},
        {"number": 2, "attempt": 1, "scenario": "crossing", "color": "green", "status": "aborted",
         "end": "aborted:experimenter", "T_end": None, "flags": []},
        {"number": 2, "attempt": 2, "scenario": "crossing", "color": "green", "status": "complete", "end": "timeout",
         "T_end": None, "flags": ["watchdog:tracker", "timeout"]},
    ]  # fmt: skip
    health, secret = s.declare_publisher(keys.health("loop")), s.declare_publisher(keys.session_unblinded)
    trial = {
        "block": 1,
        "scenario": "crossing",
        "color": "blue",
        "attempt": 1,
        "number": 3,
        "done": 2,
        "total": 6,
    }
    port = bus.free_port()
    with running(run_monitor_view, rig=rig, endpoints=bus.Endpoints.node([ep]), host="127.0.0.1", port=port):
        page = browser.new_page()
        page.set_viewport_size({"width": 1280, "height": 720})  # a desk monitor: the panel beside the scene
        page.goto(address(port))
        page.get_by_text("no trial running").wait_for(timeout=30000)
        for k in range(1, 200):
            x = 78.0 - 8.0 * k / 90
            vehicle.put(
                encode_vehicle(
                    VehicleMessage(
                        k,
                        time.monotonic(),
                        k,
                        "running",
                        "blue",
                        k / 90,
                        x,
                        8.0,
                        -0.5,
                        2.4,
                        0.0,
                        0.2,
                        1.0,
                        math.nan,
                        1.0,
                    )
                )
            )
            if k % 30 == 1:
                state.put(
                    encode_json(
                        {
                            "seq": k,
                            "phase": "trial",
                            "study": "pilot",
                            "trial": trial,
                            "instruction": "You want to cross in front of the vehicle." if k < 100 else "",
                            "elapsed": 65.0,
                            "scene": {},
                        }
                    )
                )
                progress.put(encode_json({"seq": k, "participant": "P01", "trials": done, "questionnaire": None}))
                health.put(
                    encode_json(
                        {
                            "node": "loop",
                            "ticks": 9000 + k,
                            "deadline_misses": 0,
                            "watchdog": "ok",
                            "scheduling": "fifo:20",
                            "inputs": {"tracker": {"accepted": 90 * k, "device": ROGUE}},
                        }
                    )
                )
            time.sleep(1 / 90)
        page.get_by_text("2 of 6 done").wait_for(timeout=10000)
        text = page.inner_text("body")
        assert "crossing" in text and "P01" in text and "running" in text and "blue" in text
        assert "deadline misses" in text and "fifo:20" in text and "vive" in text
        assert "read out: “You want to cross in front of the vehicle.”" in text  # kept while its trial runs
        assert "watchdog:tracker, timeout" in text and "aborted:experimenter" in text and "T_end 8.3 s" in text
        assert "RBDM" not in text  # blinded: colors only
        assert ROGUE in text and page.evaluate("() => window.__pwned === undefined")  # shown as text, never run
        for above in ("2 of 6 done", "read out:", "deadline misses", "joystick"):  # above the fold at 1280×720
            box = page.get_by_text(above).first.bounding_box()
            assert box is not None and box["y"] + box["height"] <= 720, (above, box)
        pixels = shot(page, "monitor")
        scene = pixels[:, : int(1280 * 0.66)]  # left of the panel
        blue = (scene[..., 2] > 140) & (scene[..., 1] < 120) & (scene[..., 0] < 90)  # the car's paint
        assert blue.sum() > 30, "the car, 60 m away, is out of the picture"
        for k in range(3):
            secret.put(encode_json({"seq": k, "color": "blue", "algorithm": "rbdm"}))
            time.sleep(0.2)
        page.get_by_text("RBDM").wait_for(timeout=10000)  # unblinded by the session, for the experimenter
