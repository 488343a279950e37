"""Several pedestrians in one interaction (issue 25) as the views draw them, from the loop's
``pedestrians`` message (wire.messages.PedestriansMessage, in the loop's order: pedestrian 1
is the trial's first, the one of the vehicle message). A trial of one pedestrian sends none
and is drawn exactly as before.

The monitor shows every pedestrian as it always showed the first, a cylinder, numbered and
shaded from white (intention 0) to orange (intention 1), with a status line each. A
participant's page shows every pedestrian but its own as a person (street.add_person).

A pedestrian from the opposite kerb stands at negative scene y until they cross. Their own
page shows the street as from their kerb, as the loop sees them (core/group.py mirrors them
across the lane's centre, a road of one lane): their tracked eye lands on the positive side
as anyone's does, and the others are drawn mirrored.
"""

from __future__ import annotations

from ..core.scene import Geometry, zone
from ..wire.messages import PedestriansMessage, Walker
from .street import CLOTHES, Person, add_person

CALM, KEEN = (250, 250, 250), (253, 126, 20)  # a pedestrian's shade at intention 0 and at 1
ZONE_NAMES = ("safe zone", "near zone", "crossing zone", "passed")
MARKER_Z = 0.9  # [m] a cylinder's centre: it stands on the ground
LABEL_Z = 2.3  # [m] a number's height above the ground, clear of the cylinder


def shade(intention: float) -> tuple[int, int, int]:
    """The monitor's color of a pedestrian of this intention, white to orange."""
    i = min(max(intention, 0.0), 1.0)
    r, g, b = (round(a + i * (z - a)) for a, z in zip(CALM, KEEN, strict=True))
    return r, g, b


def own_y(w: Walker) -> float:
    """A pedestrian's y_ped: their distance to the conflict point as from their own kerb."""
    return -w.y if w.kerb == "opposite" else w.y


def label_of(number: int, w: Walker) -> str:
    return f"{number} · {w.intention:.2f}"


def status_rows(pm: PedestriansMessage, g: Geometry) -> list[tuple[str, str]]:
    """The monitor's line for each pedestrian: number, kerb, scene y (its zone) and intention."""
    return [
        (
            f"pedestrian {n}",
            f"{w.kerb} kerb · y {w.y:+.2f} m ({ZONE_NAMES[int(zone(own_y(w), g))]}) · intention {w.intention:.2f}",
        )
        for n, w in enumerate(pm.pedestrians, 1)
    ]


def add_marker(scene, name: str, y: float):
    """A pedestrian from above: a cylinder of a person's size, white."""
    return scene.add_cylinder(
        name, radius=0.28, height=1.75, color=CALM, position=(0.0, y, MARKER_Z), cast_shadow=False
    )


class MonitorGroup:
    """The monitor's pedestrians of a trial of several: the first one's cylinder (the
    monitor's own, placed from the vehicle message) and the others' beside it, each
    numbered and shaded by intention. Nodes are made as first needed and then kept, hidden
    between trials of several."""

    def __init__(self, scene):
        self.scene = scene
        self.markers: list = []  # the cylinders of pedestrians 2, 3, 4
        self.labels: list = []  # the numbers of pedestrians 1, 2, 3, 4
        self._shown: dict[int, tuple] = {}  # node index → (visible, color or text) last sent

    def draw(self, first, pm: PedestriansMessage | None) -> None:
        """Place every pedestrian of ``pm``; None: the first alone, white, and no number."""
        walkers = pm.pedestrians if pm is not None else ()
        while len(self.labels) < len(walkers):
            n = len(self.labels) + 1
            if n > 1:
                self.markers.append(add_marker(self.scene, f"/group/pedestrian{n}", 0.0))
            self.labels.append(self.scene.add_label(f"/group/label{n}", "", anchor="bottom-center", visible=False))
        self._set(0, first, True, shade(walkers[0].intention) if walkers else CALM)
        for i, label in enumerate(self.labels):
            w = walkers[i] if i < len(walkers) else None
            if i > 0:
                marker = self.markers[i - 1]
                if w is not None:
                    marker.position = (w.x, w.y, MARKER_Z)
                self._set(i, marker, w is not None, shade(w.intention) if w is not None else CALM)
            if w is not None:
                label.position = (w.x, w.y, LABEL_Z)
            self._set(10 + i, label, w is not None, label_of(i + 1, w) if w is not None else "")

    def _set(self, key: int, node, visible: bool, look) -> None:
        """Send a node's visibility and color (or text) only when they change."""
        if self._shown.get(key) == (id(node), visible, look):
            return
        self._shown[key] = (id(node), visible, look)
        node.visible = visible
        if isinstance(look, str):
            node.text = look
        else:
            node.color = look


class PageGroup:
    """A participant's page's other pedestrians: pedestrian ``own``'s page draws everyone
    else of the trial, each in their own clothes, where they stand or walk."""

    def __init__(self, scene, own: int = 1):
        self.scene, self.own = scene, own
        self.people: dict[int, Person] = {}  # by pedestrian number

    def draw(self, pm: PedestriansMessage | None, g: Geometry, mirrored: bool = False) -> None:
        """Place the others of ``pm`` (None: none shown); ``mirrored``: the page's pedestrian
        is on the opposite kerb, and sees the street as from it."""
        walkers = dict(enumerate(pm.pedestrians, 1)) if pm is not None else {}
        walkers.pop(self.own, None)
        for n in walkers.keys() - self.people.keys():
            self.people[n] = add_person(self.scene, f"/group/person{n}", CLOTHES[(n - 1) % len(CLOTHES)])
        for n, person in self.people.items():
            w = walkers.get(n)
            if w is not None:
                y = -w.y if mirrored else w.y
                person.place(w.x, y, 0.0 if g.far_kerb <= y <= g.kerb else g.kerb_height)
            person.show(w is not None)
