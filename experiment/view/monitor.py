"""The experimenter's monitor: the crossing from above (lane, crosswalk, zones, collision
zone, vehicle, pedestrian: in a trial of several every pedestrian, numbered and shaded by
their intention, view/group.py), the camera following the vehicle from its start; where the
session stands, the instruction to read out, the questionnaire's progress and the loop's
timing and input health, all above the fold of a 1280×720 screen; start/repeat/pause
buttons that mirror the terminal; the trials done, and live plots of the running trial.
It shows colors only; the algorithm behind a color appears only when the
session was started with ``--unblind-monitor`` (a key the participant's page never hears).
"""

from __future__ import annotations

import html
import math
from collections import deque

import numpy as np

from ..core.ehmi import Ehmi
from ..core.metrics import ttc
from ..core.params import ConfigError, build
from ..core.scene import Geometry, zone
from ..core.traffic import road_users_of
from ..wire import bus
from ..wire.messages import WireError
from .feed import MONITOR, Feed
from .group import ZONE_NAMES, MonitorGroup, add_marker, status_rows
from .server import serve_view
from .street import Traffic, add_car, add_lights, add_street, add_traffic

RATE = 30.0  # [Hz] the scene; the panel, the plots and the camera at a sixth of it
FOV = math.radians(40.0)  # the camera's vertical field of view
PANEL_SHARE = 0.32  # of the page's width, covered by the panel on the right
DONE_SHOWN = 12  # the latest trials the list shows
HISTORY = 90 * 120  # samples of the running trial kept for the plots (2 min at 90 Hz)
SWATCH = {"red": "#e03131", "green": "#2f9e44", "blue": "#1c7ed6"}


MONITOR_CSS = (
    ".mantine-Notifications-root{display:none!important}"
    "table.hil{width:100%;border-collapse:collapse;font-size:0.85em}"
    "table.hil td{padding:1px 4px;vertical-align:top}table.hil td:first-child{color:#909296;white-space:nowrap}"
    "p.hil-read{margin:2px 4px;padding:4px 6px;border-left:3px solid #ffd43b;font-size:0.95em}"
)
TIME_AXIS = {"x": {"time": False}}


def esc(value) -> str:
    """Any text from the bus, as text: a device named ``<img onerror=…>`` shows its name, runs nothing."""
    return html.escape(str(value), quote=True)


def _table(rows) -> str:
    return '<table class="hil">' + "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in rows) + "</table>"


def bird_eye(g: Geometry, x_veh: float, aspect: float) -> tuple[tuple, tuple]:
    """Camera position and target that show the crossing (zones and labels) and the vehicle
    at ``x_veh`` left of the panel, as close as both allow: from the trial's start at 80 m
    to the vehicle at the crosswalk."""
    x0 = -(g.crosswalk_edge + 12.0)  # the zones' labels
    x1 = max(x_veh + g.vehicle_length + 4.0, g.stop_line + 22.0)
    width = (x1 - x0) / (1.0 - PANEL_SHARE)  # the whole canvas, panel included
    height = width / 2.0 / (math.tan(FOV / 2.0) * max(aspect, 0.5))
    x = x0 + width / 2.0  # the canvas's middle: the crossing and the car land left of the panel
    return (x, -0.3 * height, 0.95 * height), (x, 0.0, 0.0)


class MonitorView:
    """One viser server for the experimenter, fed by ``Feed`` (with health and unblinding)."""

    def __init__(self, server, s, rig: str, say=print):
        self.server, self.s, self.keys, self.say = server, s, bus.Keys(rig), say
        self.feed = Feed(s, rig, MONITOR)
        self.geometry = Geometry()
        self.trial_tick = -1
        self.series: dict[str, deque] = {k: deque(maxlen=HISTORY) for k in ("t", "v", "x", "y", "ttc", "i", "istar")}
        self.rates: dict[str, float] = {}
        self._last_health: tuple[float, dict] | None = None
        self._k = 0
        self._read_out: tuple[object, str] = ("", "")  # (trial id, instruction) of the trial about to run or running
        gui = server.gui
        gui.configure_theme(dark_mode=True, show_logo=False, show_share_button=False, control_width="large")
        gui.add_html(f"<style>{MONITOR_CSS}</style>")
        add_lights(server.scene)
        self.traffic = Traffic((), [])
        self.group = MonitorGroup(server.scene)  # the pedestrians of a trial of several
        self._build(self.geometry)
        server.on_client_connect(self._connect)
        with gui.add_folder("Session"):
            self.session_md = gui.add_html("<p>waiting for the session …</p>")
            self.read_md = gui.add_html("")
            buttons = gui.add_button_group("Control", ("Start", "Repeat last", "Pause", "Resume", "Quit"))
            buttons.on_click(lambda ev: self._command(ev.target.value))
            self.command_md = gui.add_html("")
            self.loop_md = gui.add_html("<p>no health from the loop node yet</p>")
            self.follow = gui.add_checkbox("Camera follows the car", True)
        with gui.add_folder("Trials done"):
            self.done_md = gui.add_html("<p>none yet</p>")
        with gui.add_folder("Trial"):
            self.trial_md = gui.add_html("<p>no trial running</p>")
            empty = (np.zeros(1), np.zeros(1))
            self.plot_speed = gui.add_uplot(
                empty,
                ({"label": "t [s]"}, {"label": "v_veh [m/s]", "stroke": "#4dabf7", "width": 2}),
                title="vehicle speed [m/s]",
                aspect=2.4,
                scales=TIME_AXIS,
            )
            self.plot_dist = gui.add_uplot(
                (np.zeros(1), np.zeros(1), np.zeros(1)),
                (
                    {"label": "t [s]"},
                    {"label": "x_veh [m]", "stroke": "#ff922b", "width": 2},
                    {"label": "y_ped [m]", "stroke": "#69db7c", "width": 2},
                ),
                title="distances to the conflict point [m]",
                aspect=2.4,
                scales=TIME_AXIS,
            )
            self.plot_ttc = gui.add_uplot(
                empty,
                ({"label": "t [s]"}, {"label": "TTC [s]", "stroke": "#f06595", "width": 2}),
                title="TTC [s] (SPEC §7, clipped at 30 s)",
                aspect=2.4,
                scales={**TIME_AXIS, "y": {"auto": False, "range": [0, 30]}},
            )
            self.plot_intent = gui.add_uplot(
                empty,
                ({"label": "t [s]"}, {"label": "intention", "stroke": "#ffd43b", "width": 2}),
                title="crossing intention (joystick)",
                aspect=2.4,
                scales={**TIME_AXIS, "y": {"auto": False, "range": [0, 1.05]}},
            )

    # -- scene --------------------------------------------------------------------------------
    def _build(self, g: Geometry) -> None:
        sc = self.server.scene
        add_street(sc, g, scenery=False)
        self.car = add_car(sc, g)
        self.pedestrian = add_marker(sc, "/pedestrian", g.ped_start)
        k, near = g.kerb, g.near_limit
        zones = ((0.0, k, near, (255, 212, 59)), (0.0, near, near + 2.0, (105, 219, 124)), (0.0, -k, k, (77, 171, 247)))
        for i, (_x, y0, y1, color) in enumerate(zones):  # near, safe and crossing zones along the crosswalk
            sc.add_box(
                f"/zones/z{i}",
                dimensions=(2 * g.crosswalk_edge + 6.0, abs(y1 - y0), 0.02),
                position=(0.0, (y0 + y1) / 2, 0.16 if i < 2 else 0.02),
                color=color,
                opacity=0.35,
                cast_shadow=False,
                receive_shadow=False,
            )
        sc.add_box(
            "/zones/collision",
            dimensions=(2 * g.crosswalk_edge, 2 * k, 0.03),
            position=(0.0, 0.0, 0.03),
            color=(250, 82, 82),
            opacity=0.45,
            cast_shadow=False,
            receive_shadow=False,
        )
        for name, x, y, text in (
            ("cz", -g.crosswalk_edge - 4.0, 0.0, "collision zone"),
            ("near", -g.crosswalk_edge - 7.0, (k + near) / 2, "near zone"),
            ("safe", -g.crosswalk_edge - 10.0, near + 1.0, "safe zone"),
        ):
            sc.add_label(f"/zones/label_{name}", text, position=(x, y, 0.3))
        sc.add_label("/zones/label_stop", "stop line", position=(g.stop_line + 0.2, g.kerb + 0.6, 0.3))

    def _connect(self, client) -> None:
        client.camera.up_direction = (0.0, 0.0, 1.0)
        client.camera.fov = FOV
        self._aim(client, self.geometry.veh_start)

    def _aim(self, client, x_veh: float) -> None:
        """The road across the picture, the car coming from the right, all left of the panel."""
        position, target = bird_eye(self.geometry, x_veh, client.camera.aspect or 16 / 9)
        client.camera.position, client.camera.look_at = position, target

    def _follow(self, vm) -> None:
        if not self.follow.value:
            return
        x = vm.x_veh if vm is not None and vm.state in ("running", "minimal_risk") else self.geometry.veh_start
        for client in self.server.get_clients().values():
            self._aim(client, x)

    def _command(self, label: str) -> None:
        cmd = {"Start": "start", "Repeat last": "repeat", "Pause": "pause", "Resume": "resume", "Quit": "quit"}[label]
        try:
            msg: dict = {"command": cmd}
            if cmd == "repeat":  # it names the trial it repeats: the last that ended, as this page lists it
                done = self.feed.progress.get("trials") or []
                msg["trial"] = done[-1].get("number") if done else None
            reply = bus.request(self.s, self.keys.session_command, msg, timeout=3.0, who="the session")
            self.command_md.content = f"sent: {cmd}" if reply.get("ok") else f"refused: {reply.get('error')}"
        except (ConnectionError, WireError):
            self.command_md.content = "no session answers (is `experiment run` running?)"

    # -- one frame ------------------------------------------------------------------------------
    def frame(self, now: float) -> None:
        changed = self.feed.poll(now)
        if "state" in changed:
            self._scene_of(self.feed.state)
        if "scene" in changed and not self.feed.state and self.feed.scene.get("scene"):
            self._scene_of(self.feed.scene)  # no session: the loop node's scene (same shape)
        vm = self.feed.vehicle
        if "vehicle" in changed and vm is not None and vm.state in ("running", "minimal_risk"):
            if vm.tick < self.trial_tick:  # a new trial
                for d in self.series.values():
                    d.clear()
            self.trial_tick = vm.tick
            s = self.series
            s["t"].append(vm.t)
            s["v"].append(vm.v_veh)
            s["x"].append(vm.x_veh)
            s["y"].append(vm.y_ped)
            s["ttc"].append(min(ttc(vm.x_veh, vm.v_veh, vm.y_ped), 30.0))
            s["i"].append(vm.intention)
            self.car.place(vm.x_veh)
            self.car.repaint(vm.color)
            self.car.light(int(vm.ehmi), now)
            self.pedestrian.position = (vm.x_ped, vm.y_ped, 0.9)
            self.traffic.place(vm.t)
        self.car.frame.visible = vm is not None and vm.state in ("running", "minimal_risk")
        self.traffic.show(self.car.frame.visible)
        self.group.draw(self.pedestrian, self.feed.pedestrians if self.car.frame.visible else None)
        if "health" in changed:
            self._health(self.feed.health, now)
        self._k += 1
        if self._k % 6 == 0:
            try:
                self._panel(vm)
            except (TypeError, ValueError, KeyError, AttributeError) as e:  # a message of the wrong shape: counted
                self.feed.rejected[f"panel:{type(e).__name__}"] += 1
            self._follow(vm)
        self.server.flush()

    def _scene_of(self, st: dict) -> None:
        try:
            g = build(Geometry, (st.get("scene") or {}).get("geometry"), "scene.geometry")
            users = road_users_of((st.get("scene") or {}).get("traffic"), "scene.traffic", g)
        except ConfigError:
            return
        if g != self.geometry or users != self.traffic.users:
            self.geometry = g
            self._build(g)
            self.traffic.remove()
            self.traffic = add_traffic(self.server.scene, g, users)

    def _health(self, h: dict, now: float) -> None:
        if self._last_health is not None:
            t0, h0 = self._last_health
            dt = max(now - t0, 1e-3)
            for kind in ("tracker", "joystick"):
                a = (h.get("inputs") or {}).get(kind, {}).get("accepted", 0)
                b = (h0.get("inputs") or {}).get(kind, {}).get("accepted", 0)
                self.rates[kind] = (a - b) / dt
        self._last_health = (now, h)

    def _panel(self, vm) -> None:
        st, h, progress = self.feed.state, self.feed.health, self.feed.progress
        trial = st.get("trial") or {}
        color = trial.get("color", "")
        secret = self.feed.unblinded
        shown = secret.get("algorithm", "").upper() if color and secret.get("color") == color else ""
        m, sec = divmod(int(st.get("elapsed", 0)), 60)
        rows = [
            (
                "participant",
                f"{esc(progress.get('participant', '—'))} · {esc(st.get('study', '—'))} · {m:02d}:{sec:02d}",
            ),
            ("phase", f"<b>{esc(st.get('phase', '—'))}</b>"),
        ]
        if trial:
            dot = f'<span style="color:{SWATCH.get(color, "#aaa")}">●</span>'
            rows += [
                (
                    "trial",
                    f"<b>{esc(trial.get('number', '?'))}</b> · {esc(trial.get('done', 0))} of "
                    f"{esc(trial.get('total', '?'))} done · block {esc(trial.get('block'))} · "
                    f"attempt {esc(trial.get('attempt', ''))}",
                ),
                (
                    "scenario",
                    f"{esc(trial.get('scenario', ''))} · {dot} {esc(color)}"
                    + (f" — <b>{esc(shown)}</b> (unblinded)" if shown else ""),
                ),
            ]
        self.session_md.content = _table(rows)
        if st.get("instruction"):
            self._read_out = ((trial.get("number"), trial.get("attempt")), st["instruction"])
        q = progress.get("questionnaire")
        if st.get("phase") == "questionnaire" and q:
            self.read_md.content = (
                f'<p class="hil-read">{esc(q["title"])}: <b>{esc(q["answered"])} of {esc(q["count"])}</b> answered '
                "on the participant's page</p>"
            )
        elif (
            trial
            and self._read_out[0] == (trial.get("number"), trial.get("attempt"))
            and st.get("phase") != "after_trial"
        ):
            self.read_md.content = f'<p class="hil-read">read out: “{esc(self._read_out[1])}”</p>'
        else:
            self.read_md.content = ""
        self._done(progress.get("trials") or [])
        if vm is not None and vm.state in ("running", "minimal_risk"):
            z = ZONE_NAMES[int(zone(vm.y_ped, self.geometry))]
            te = "—" if math.isnan(vm.t_end) else f"{vm.t_end:.2f} s"
            self.trial_md.content = _table(
                [
                    ("t", f"{vm.t:.1f} s · {vm.state} · T_end {te}"),
                    ("vehicle", f"x_veh {vm.x_veh:.1f} m · v_veh {vm.v_veh:.1f} m/s · a_veh {vm.a_veh:+.1f} m/s²"),
                    *(
                        status_rows(self.feed.pedestrians, self.geometry)
                        if self.feed.pedestrians is not None
                        else [("pedestrian", f"y_ped {vm.y_ped:.2f} m ({z}) · intention {vm.intention:.2f}")]
                    ),
                    (
                        "TTC · eHMI",
                        f"{min(ttc(vm.x_veh, vm.v_veh, vm.y_ped), 999):.1f} s · {Ehmi(int(vm.ehmi)).name.lower()}",
                    ),
                ]
            )
            s = self.series
            t = np.asarray(s["t"], dtype=float)
            self.plot_speed.data = (t, np.asarray(s["v"]))
            self.plot_dist.data = (t, np.asarray(s["x"]), np.asarray(s["y"]))
            self.plot_ttc.data = (t, np.asarray(s["ttc"]))
            self.plot_intent.data = (t, np.asarray(s["i"]))
        elif vm is not None:
            self.trial_md.content = _table([("vehicle", f"{vm.state} — no trial running")])
        if h:
            self.loop_md.content = self._loop_health(h)

    def _loop_health(self, h: dict) -> str:
        """The loop's misses, watchdog and scheduling, and each input's rate, device and rejections."""
        inputs = h.get("inputs") or {}
        rej = h.get("rejected") or {}

        def line(kind: str) -> str:
            d = inputs.get(kind) or {}
            device = d.get("device") or "no device"
            return f"{self.rates.get(kind, 0):.0f}/s from {esc(device)} · rejected {esc(rej.get(kind, 0))}"

        misses = h.get("deadline_misses", 0)
        warn = ' <span style="color:#ff6b6b">⚠</span>' if misses else ""
        return _table(
            [
                (
                    "loop",
                    f"deadline misses <b>{esc(misses)}</b>{warn} · watchdog <b>{esc(h.get('watchdog', '?'))}</b>"
                    f" · {esc(h.get('scheduling', '?'))}",
                ),
                ("tracker", line("tracker")),
                ("joystick", line("joystick")),
            ]
        )

    def _done(self, trials: list[dict]) -> None:
        """The trials done: the latest first, each with its end, T_end and flags."""
        if not trials:
            self.done_md.content = "<p>none yet</p>"
            return
        rows = []
        for t in reversed(trials[-DONE_SHOWN:]):
            te = f"{t['T_end']:.1f} s" if isinstance(t.get("T_end"), (int, float)) else "—"
            dot = f'<span style="color:{SWATCH.get(t.get("color"), "#aaa")}">●</span>'
            flags = ", ".join(esc(f) for f in t.get("flags") or [])
            flags = f' · <span style="color:#ffa94d">{flags}</span>' if flags else ""
            end = esc(t.get("end", "")) + (" (invalid)" if t.get("status") == "invalid" else "")
            row = f"{dot} {esc(t.get('scenario', ''))} · {end} · T_end {te}{flags}"
            rows.append((f"{esc(t.get('number', '?'))}.{esc(t.get('attempt', '?'))}", row))
        more = f"<p>… and {len(trials) - DONE_SHOWN} before</p>" if len(trials) > DONE_SHOWN else ""
        self.done_md.content = _table(rows) + more

    def close(self) -> None:
        self.feed.close()


def run_monitor_view(
    rig: str, endpoints: bus.Endpoints, host: str, port: int, say=print, stop=None, on_ready=None
) -> None:
    """``experiment view monitor``: until interrupted (or ``stop`` is set)."""
    serve_view(
        lambda server, s: MonitorView(server, s, rig, say),
        "view-monitor",
        rig,
        endpoints,
        host,
        port,
        RATE,
        lambda url: f"monitor: {url}  (rig '{rig}')",
        say,
        stop,
        on_ready,
    )
