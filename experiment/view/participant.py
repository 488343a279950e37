"""The participant's view: the street and the car in the trial's color, seen from the
tracked eye through the rig's wall screen (or a plain perspective camera for a monitor),
a dark screen with the instruction between trials, and the questionnaires, full screen.
In a trial of several pedestrians the page is one pedestrian's (``--pedestrian K``): its
camera follows the tracker the trial names for them, and it draws the others (view/group.py).

A Zenoh node like any other: it hears the vehicle, the tracker and the session's state and
questionnaire (docs/WIRE.md) and never the store or the color key, so that a game engine
could take its place. Rendering runs in this process at the tracker's 90 Hz; the loop never
waits for it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.params import ConfigError, build
from ..core.scene import Calibration, Geometry
from ..core.traffic import road_users_of
from ..wire import bus
from ..wire.messages import SESSION_PHASES
from .feed import PARTICIPANT, Feed
from .gamepad import Moment, moments
from .group import PageGroup
from .modal import Modals
from .projection import Screen
from .server import serve_view
from .street import SKY, Traffic, add_car, add_lights, add_street, add_traffic
from .viser_shim import run_js

WEB = Path(__file__).resolve().parents[2] / "web"
RATE = 90.0  # [Hz] frames, the tracker's rate
EXTRAPOLATE = 0.05  # [s] at most, of the car's motion since its last message
MONITOR_HEADING = (1.0, -0.3, -0.07)  # a desk monitor looks along the street, towards the car
DARK = tuple(p for p in SESSION_PHASES if p != "trial")  # the street shows only during a trial
PHASE_TEXT = {
    "joystick_check": ("Please press the button", "Press the button fully, then release it."),
    "paused": ("Short break", "The experiment continues in a moment."),
    "done": ("Thank you", "The session is complete."),
}


def web_file(name: str) -> str:
    path = WEB / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: the participant's view needs the repository's web/ folder")
    return path.read_text()


class ParticipantView:
    """One viser server drawing what the participant sees, fed by ``Feed``."""

    def __init__(
        self,
        server,
        s,
        rig: str,
        screen: Screen | None = None,
        say=print,
        align: Alignment | None = None,
        pedestrian: int = 1,
    ):
        self.server, self.s, self.keys, self.say = server, s, bus.Keys(rig), say
        self.pedestrian, self.mirrored = pedestrian, False  # whose page; on the opposite kerb
        self.screen = screen
        self.feed = Feed(s, rig, PARTICIPANT)
        self.align = align
        self.geometry, self.calibration = Geometry(), align.calibration if align else Calibration()
        self.js = web_file("participant.js")
        self.phase = ""
        self.color: str | None = None
        self.dark = False
        self._eye_seq = -1
        self.modals = Modals(self._request)  # each page's own
        self._pad: Moment = (-math.inf, 0.0, 0.0, 0.0)  # the gamepad's last moment (gamepad.moments)
        gui = server.gui
        gui.configure_theme(dark_mode=True, show_logo=False, show_share_button=False)
        gui.add_html(f"<style>{web_file('participant.css')}</style>")
        add_lights(server.scene)
        server.scene.configure_fog(80.0, 450.0, color=SKY)
        self.traffic = Traffic((), [])  # the other road users' cars
        self.group = PageGroup(server.scene, pedestrian)  # the other pedestrians of a trial of several
        self._build(align.geometry if align else Geometry())
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self.modals.gone)
        self._background(dark=False)
        self.dark = align is not None  # a black sky behind the pattern
        self._eye_label = None
        if align is not None:
            self._eye_label = add_alignment(server.scene, self.geometry, self._wall())

    # -- scene ------------------------------------------------------------------------------------
    def _build(self, g: Geometry) -> None:
        self.geometry = g
        if self.align is None:  # the alignment page: its pattern alone, nothing in front of the wall
            add_street(self.server.scene, g)
        self.car = add_car(self.server.scene, g)
        self.car.frame.visible = False
        self.color = None  # a new car: painted in the trial's color at its next frame

    def _background(self, dark: bool) -> None:
        self.server.scene.set_global_visibility(not dark)
        self.dark = dark
        sky = json.dumps({"sky": None if dark else list(SKY)})
        for client in self.server.get_clients().values():
            run_js(client, f"window.__hil&&window.__hil.configure&&window.__hil.configure({sky})")

    def _wall(self) -> Screen | None:
        return self.screen.in_scene(self.calibration) if self.screen is not None else None

    def _camera_config(self) -> dict:
        wall = self._wall()
        sky = None if self.dark else list(SKY)
        if wall is None:
            return {"mode": "monitor", "fov": 55.0, "heading": list(MONITOR_HEADING), "sky": sky}
        return {"mode": "wall", "screen": wall.as_json(), "sky": sky}

    def _connect(self, client) -> None:
        cfg = json.dumps(self._camera_config())
        run_js(client, self.js)
        run_js(
            client,
            f"(function c(){{if(!window.__hil||!window.__hil.configure)return setTimeout(c,50);"
            f"window.__hil.configure({cfg});}})();",
        )
        self._eye_seq = -1
        self.modals.connect(client)
        client.flush()

    # -- one frame --------------------------------------------------------------------------------
    def frame(self, now: float) -> None:
        changed = self.feed.poll(now)
        if "state" in changed:
            self._session(self.feed.state)
        if "scene" in changed:
            self._own(self.feed.scene)
        if "scene" in changed and not self.feed.state and self.align is None and self.feed.scene.get("scene"):
            self._scene(self.feed.scene["scene"], "the loop node's")  # no session: a loop-only rig
        if "questionnaire" in changed or "state" in changed:
            self._questionnaire(self.feed.questionnaire)
        vm = self.feed.vehicle
        showing = vm is not None and vm.state in ("running", "minimal_risk") and self.phase in ("", "trial")
        if vm is not None and showing:
            ahead = min(max(now - self.feed.vehicle_rx, 0.0), EXTRAPOLATE)
            self.car.place(vm.x_veh - vm.v_veh * ahead)
            self.traffic.place(vm.t + ahead)
            if vm.color != self.color:
                self.car.repaint(vm.color)
                self.color = vm.color
            self.car.light(int(vm.ehmi), now)
        if self.car.frame.visible != showing:
            self.car.frame.visible = showing
        self.traffic.show(showing)
        self.group.draw(self.feed.pedestrians if showing else None, self.geometry, self.mirrored)
        if "tracker" in changed:
            self._eye()
        self._gamepad(now)
        self.server.flush()

    def _own(self, scene: dict) -> None:
        """The page's pedestrian in the trial that starts: the tracker the scene names for
        them (none named, a trial of one: the first heard, as ever) and their kerb; kept
        between trials."""
        if not scene.get("running"):
            return
        group = scene.get("pedestrians")
        me = group[self.pedestrian - 1] if isinstance(group, list) and len(group) >= self.pedestrian else None
        me = me if isinstance(me, dict) else {}
        device = me.get("tracker")
        self.feed.follow_tracker(device if isinstance(device, str) and device else None)
        self.mirrored = me.get("kerb") == "opposite"

    def _gamepad(self, now: float) -> None:
        for moment in moments(self.feed.answering, self._pad, now):
            self.modals.pad(*moment)
            self._pad = moment

    def _eye(self) -> None:
        tm = self.feed.tracker.latest
        if tm is None or tm.seq == self._eye_seq:
            return
        self._eye_seq = tm.seq
        x, y = self.calibration.to_scene(tm.x, tm.y)
        off = wall.eye_offset if (wall := self._wall()) is not None else (0.0, 0.0, 0.65)
        e = f"{tm.seq},{x + off[0]:.5f},{y + off[1]:.5f},{tm.z + off[2]:.5f}"
        if self._eye_label is not None:
            self._eye_label.text = f"eye at x {x + off[0]:.2f}, y {y + off[1]:.2f}, z {tm.z + off[2]:.2f} m (scene)"
        js = f"window.__hil&&window.__hil.setEye&&window.__hil.setEye({e})"
        for client in self.server.get_clients().values():
            run_js(client, js)

    # -- the session: phases and the questionnaire -------------------------------------------------
    def _session(self, st: dict) -> None:
        if self.align is not None:  # the alignment page shows the rig, whatever a session does
            return
        self._scene(st.get("scene") or {}, "the session's")
        phase = str(st.get("phase", ""))
        if phase != self.phase:
            self._background(dark=phase in DARK)
            self.phase = phase
        if phase == "instruction":
            trial = st.get("trial") or {}
            title = f"Next: trial {trial.get('number', '')} of {trial.get('total', '')}" if trial.get("number") else ""
            self.modals.show(("instruction", st.get("instruction", "")), title, [st.get("instruction", "")])
        elif phase in PHASE_TEXT:
            title, text = PHASE_TEXT[phase]
            self.modals.show(phase, title, [text])
        elif phase != "questionnaire":
            self.modals.close()

    def _scene(self, scene: dict, whose: str) -> None:
        """Draw the street at a scene's scale: the session's, or the loop node's when no session speaks."""
        try:
            g = build(Geometry, scene.get("geometry"), "scene.geometry")
            cal = build(Calibration, scene.get("calibration"), "scene.calibration")
            users = road_users_of(scene.get("traffic"), "scene.traffic", g)
        except ConfigError as e:
            self.say(f"view: ignoring {whose} scene ({e})")
            return
        rebuilt = g != self.geometry
        if rebuilt:
            self._build(g)
        if (rebuilt or users != self.traffic.users) and self.align is None:
            self.traffic.remove()
            self.traffic = add_traffic(self.server.scene, g, users)
        if cal != self.calibration:
            self.calibration = cal
            cfg = json.dumps(self._camera_config())
            for client in self.server.get_clients().values():
                run_js(client, f"window.__hil&&window.__hil.configure({cfg})")

    def _questionnaire(self, q: dict) -> None:
        item = q.get("item") if self.phase == "questionnaire" else None
        if not isinstance(item, dict):
            if self.phase == "questionnaire":
                self.modals.close()
            return
        key = ("item", q.get("questionnaire"), q.get("block"), item.get("key"))
        if key == self.modals.shown:
            return
        title = f"{q.get('title', '')} — {q.get('position', '')} of {q.get('count', '')}"
        self.modals.show(key, title, [], item=(q, item))

    def _request(self, answer: dict) -> dict:
        return bus.request(self.s, self.keys.session_answer, answer, timeout=5.0, who="the session")

    def close(self) -> None:
        self.modals.close()  # nothing rebuilt for the pages the stopping server drops
        self.feed.close()


@dataclass(frozen=True)
class Alignment:
    """The alignment page's rig: where the floor marks are (geometry) and how the room maps
    into the scene (calibration), as the study's protocol says."""

    geometry: Geometry = Geometry()
    calibration: Calibration = Calibration()


ALIGN = (255, 212, 59)  # the overlay's yellow


def add_alignment(scene, g: Geometry, wall: Screen | None):
    """What a lab checks its rig against: a 1 m grid on the floor, the crosswalk's outline
    and the kerbs with a tick and its distance every metre (lined up with the marks taped on
    the floor when the calibration is right), and the wall's own frame with its centre cross
    (on the image's edges when the screen file is right). The label for the eye's position."""
    e, k = g.crosswalk_edge, g.kerb
    scene.add_grid("/align/grid", 40.0, 20.0, cell_size=1.0, section_size=5.0, position=(0.0, 0.0, 0.012))
    seg = [((-e, -k), (e, -k)), ((e, -k), (e, k)), ((e, k), (-e, k)), ((-e, k), (-e, -k))]
    for side in (k, -k):
        seg.append(((-20.0, side), (20.0, side)))
        seg += [((x, side - 0.25), (x, side + 0.25)) for x in range(-20, 21)]
    pts = np.array([[(a[0], a[1], 0.02), (b[0], b[1], 0.02)] for a, b in seg])
    scene.add_line_segments("/align/floor", pts, ALIGN, thickness=0.04)
    for x in range(-6, 7, 2):
        scene.add_label(f"/align/tick{x}", f"{x} m", position=(float(x), k + 0.35, 0.02), anchor="center-center")
    label_at = (0.0, g.ped_start, 0.02)
    if wall is not None:
        ll, lr, ul = (np.asarray(v, dtype=float) for v in (wall.lower_left, wall.lower_right, wall.upper_left))
        ex, ey = (lr - ll) / wall.width, (ul - ll) / wall.height
        inset = 0.02 * (ex + ey)  # 2 cm inside the edges: the bottom line clear of the floor it touches
        ll, lr, ul = ll + inset, lr - 0.02 * ex + 0.02 * ey, ul + 0.02 * ex - 0.02 * ey
        ur, centre = lr + (ul - ll), (lr + ul) / 2
        inward = np.cross(ex, ey)
        inward = -0.01 * inward / np.linalg.norm(inward)  # 1 cm off the plane, towards the room
        right, up = ex * wall.width / 20, ey * wall.height / 20
        frame = [(ll, lr), (lr, ur), (ur, ul), (ul, ll), (centre - right, centre + right), (centre - up, centre + up)]
        scene.add_line_segments(
            "/align/wall", np.array([[a + inward, b + inward] for a, b in frame]), ALIGN, thickness=0.03
        )
        label_at = tuple(centre + up * 2 + inward)
    return scene.add_label("/align/eye", "eye: no tracker yet", position=label_at, anchor="center-center")


def run_participant_view(
    rig: str,
    endpoints: bus.Endpoints,
    host: str,
    port: int,
    screen: Screen | None = None,
    say=print,
    stop=None,
    on_ready=None,
    align: Alignment | None = None,
    pedestrian: int = 1,
) -> None:
    """``experiment view participant``: until interrupted (or ``stop`` is set); with
    ``align``, the alignment page instead of a session's; pedestrian ``pedestrian``'s page in
    a trial of several."""
    camera = f"wall screen {screen.pixels}" if screen else "monitor camera"
    camera += f", pedestrian {pedestrian}" if pedestrian != 1 else ""
    serve_view(
        lambda server, s: ParticipantView(server, s, rig, screen, say, align, pedestrian),
        "view-participant" if pedestrian == 1 else f"view-participant-{pedestrian}",  # each page its own token
        rig,
        endpoints,
        host,
        port,
        RATE,
        lambda url: f"participant view: {url}  (rig '{rig}', {camera})",
        say,
        stop,
        on_ready,
    )
