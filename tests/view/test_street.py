"""The street is laid out at the protocol's real scale."""

import numpy as np

from experiment.core.scene import Geometry
from experiment.view.street import MARKING, street_boxes, street_crowns


def _boxes(g, **kw):
    b = street_boxes(g, **kw)
    lo, hi = b["centres"] - b["sizes"] / 2, b["centres"] + b["sizes"] / 2
    return b, lo, hi


def test_zebra_stripes_fill_the_crosswalk_and_the_stop_line_is_where_cars_rest():
    for g in (Geometry(), Geometry(lane_width=5.0, crosswalk_width=4.0, stop_line_gap=3.0)):
        b, lo, hi = _boxes(g)
        white = np.all(b["colors"] == MARKING, axis=1)
        zebra = white & np.isclose(lo[:, 0], -g.crosswalk_edge) & np.isclose(hi[:, 0], g.crosswalk_edge)
        assert zebra.sum() == round(g.lane_width)
        assert lo[zebra, 1].min() >= -g.kerb - 1e-9 and hi[zebra, 1].max() <= g.kerb + 1e-9
        stop = white & np.isclose(lo[:, 0], g.stop_line)
        assert stop.sum() == 1 and np.isclose(hi[stop, 1], g.kerb) and np.isclose(lo[stop, 1], -g.kerb)


def test_nothing_but_markings_stands_on_the_road_below_the_lamps_and_nothing_hides_the_crossing():
    g = Geometry()
    b, lo, hi = _boxes(g)
    on_road = (lo[:, 1] < g.kerb - 1e-6) & (hi[:, 1] > -g.kerb + 1e-6) & (hi[:, 2] > 0.01) & (lo[:, 2] < 4.5)
    ground = b["sizes"][:, 0] > 500  # the road surface and the land below it
    marking = np.all(b["colors"] == MARKING, axis=1) & (hi[:, 2] <= 0.03)
    assert not np.any(on_road & ~ground & ~marking)
    tall = hi[:, 2] > 1.0
    assert not np.any(tall & (np.abs(b["centres"][:, 0]) < 6) & (np.abs(b["centres"][:, 1]) < g.kerb + 4.5))
    assert np.all(np.abs(street_crowns(g)["centres"][:, 0]) >= 8)


def test_the_monitors_street_has_no_scenery():
    g = Geometry()
    full, plain = street_boxes(g), street_boxes(g, scenery=False)
    assert len(plain["centres"]) < 30 < len(full["centres"])
    assert (plain["centres"][:, 2] + plain["sizes"][:, 2] / 2).max() < 0.2


def test_a_road_of_several_lanes_a_mid_block_crossing_and_a_kerbs_height_are_drawn_as_given():
    from experiment.view.street import KERB, PAVEMENT

    g = Geometry(lanes=3)
    b, lo, hi = _boxes(g, scenery=False)
    white = np.all(b["colors"] == MARKING, axis=1)
    zebra = white & np.isclose(lo[:, 0], -g.crosswalk_edge) & np.isclose(hi[:, 0], g.crosswalk_edge)
    assert zebra.sum() == round(g.kerb - g.far_kerb)  # across every lane
    assert lo[zebra, 1].min() >= g.far_kerb - 1e-9 and hi[zebra, 1].max() <= g.kerb + 1e-9
    dashes = white & np.isclose(b["sizes"][:, 0], 3.0) & np.isclose(b["sizes"][:, 1], 0.12)  # between the lanes
    assert set(np.round(b["centres"][dashes, 1], 6)) == {round(g.kerb - n * g.lane_width, 6) for n in (1, 2)}
    mid = Geometry(crosswalk=False, kerb_height=0.2)
    b, lo, hi = _boxes(mid, scenery=False)
    white = np.all(b["colors"] == MARKING, axis=1)
    assert not np.any(white & (np.abs(b["centres"][:, 0]) < mid.stop_line + 1.0) & (b["sizes"][:, 0] < 100))
    assert np.isclose(hi[np.all(b["colors"] == PAVEMENT, axis=1), 2], 0.2).all()
    assert np.isclose(hi[np.all(b["colors"] == KERB, axis=1), 2], 0.24).all()
