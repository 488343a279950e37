import json
import math

import numpy as np
import pandas as pd
import pytest

from experiment.core.metrics import dst, trial_metrics, ttc
from experiment.core.scene import Geometry


def constant_approach(rate: float):
    """Vehicle at 10 m/s from 40 m, pedestrian standing at y = 3 m: hand-computable."""
    t = np.arange(0, 5.0 + 1e-9, 1 / rate)
    x = 40.0 - 10.0 * t
    return t, x, np.full_like(t, 10.0), np.full_like(t, 3.0), np.zeros_like(t)


def test_hand_computed_trajectory():
    t, x, v, y, vp = constant_approach(10.0)
    m = trial_metrics(t, x, v, y, vp)
    assert math.isclose(m["T_end"], 4.6)  # rear clears at x = -6 m: 46 m at 10 m/s
    sel = t <= 4.6 + 1e-12
    d = np.abs(x[sel]) + 3.0
    assert math.isclose(m["TTC_avg"], np.mean(d / 10.0))
    assert math.isclose(m["DST_avg"], np.mean(0.5 * 100.0 / (d + 10.0)))
    assert math.isclose(ttc(-2.0, 0.0, 1.0), 3.0 / 0.05) and math.isclose(dst(4, 2, 1, 1), 0.5 * 5 / 7)


def test_pedestrian_leaving_first_ends_the_scenario():
    t = np.arange(0, 6, 0.1)
    y = 3.0 - 1.0 * t  # leaves the lane at y = -1.75 after 4.75 s
    m = trial_metrics(t, np.full_like(t, 10.0), np.zeros_like(t), y, np.ones_like(t))
    assert math.isclose(m["T_end"], 4.75, abs_tol=1e-9)
    assert math.isclose(m["TTC_avg"], np.mean((10 + np.abs(y[t <= 4.75])) / 0.05))


def test_undefined_when_nobody_leaves():
    t = np.arange(0, 3, 0.1)
    m = trial_metrics(t, np.full_like(t, 10.0), np.zeros_like(t), np.full_like(t, 2.5), np.zeros_like(t))
    assert all(math.isnan(v) for v in m.values())


def test_metrics_agree_across_tick_rates():
    """The same decelerating-and-crossing trajectory at 90 and 180 Hz: within 1 %."""

    def traj(rate):
        t = np.arange(0, 12, 1 / rate)
        v = np.maximum(8.33 - 1.2 * t, 0.0)
        x = 60 - np.where(t < 8.33 / 1.2, 8.33 * t - 0.6 * t**2, 8.33**2 / 2.4)
        y = np.where(t < 6, 2.5, 2.5 - 1.3 * (t - 6))
        return t, x, v, y, np.where(t < 6, 0.0, 1.3)

    a, b = trial_metrics(*traj(90.0)), trial_metrics(*traj(180.0))
    for k in a:
        assert abs(a[k] - b[k]) <= 0.01 * abs(b[k]), (k, a[k], b[k])


def test_geometry_changes_t_end():
    t, x, v, y, vp = constant_approach(10.0)
    m = trial_metrics(t, x, v, y, vp, Geometry(vehicle_length=2.5))
    assert math.isclose(m["T_end"], 4.4)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_cli_metrics(cli_inprocess, tmp_path, fmt):
    t, x, v, y, vp = constant_approach(90.0)
    df = pd.DataFrame({"t": t, "x_veh": x, "v_veh": v, "y_ped": y, "v_ped": vp, "extra": 1})
    path = tmp_path / f"trial.{fmt}"
    df.to_csv(path, index=False) if fmt == "csv" else df.to_parquet(path)
    out = json.loads(cli_inprocess("metrics", str(path), "--json").stdout)
    assert set(out) == {"T_end", "TTC_avg", "DST_avg"}
    assert math.isclose(out["T_end"], 4.6, rel_tol=1e-9)
    assert "T_end" in cli_inprocess("metrics", str(path)).stdout


def test_cli_metrics_nulls_and_errors(cli_inprocess, tmp_path):
    p = tmp_path / "still.csv"
    pd.DataFrame({"t": [0, 0.1], "x_veh": [10, 10], "v_veh": [0, 0], "y_ped": [3, 3], "v_ped": [0, 0]}).to_csv(
        p, index=False
    )
    out = json.loads(cli_inprocess("metrics", str(p), "--json").stdout)
    assert out == {"T_end": None, "TTC_avg": None, "DST_avg": None}
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x_veh,v_veh,y_ped\n0,1,2,3\n")
    r = cli_inprocess("metrics", str(bad), check=False)
    assert r.returncode == 2 and "missing column 'v_ped'" in r.stderr
    bad.write_text("t,x_veh,v_veh,y_ped,v_ped\n0,1,2,3,0\n0.1,x,2,3,0\n")
    r = cli_inprocess("metrics", str(bad), check=False)
    assert r.returncode == 2 and "row 2, column 'x_veh'" in r.stderr


def test_cli_metrics_geometry_from_protocol(cli_inprocess, tmp_path):
    t, x, v, y, vp = constant_approach(10.0)
    p = tmp_path / "t.csv"
    pd.DataFrame({"t": t, "x_veh": x, "v_veh": v, "y_ped": y, "v_ped": vp}).to_csv(p, index=False)
    proto = tmp_path / "p.yaml"
    proto.write_text("geometry:\n  vehicle_length: 2.5\n")
    out = json.loads(cli_inprocess("metrics", str(p), "--protocol", str(proto), "--json").stdout)
    assert math.isclose(out["T_end"], 4.4)
    proto.write_text("geometry:\n  lane_width: 3.5\n  vehicle_lenght: 2.5\n")
    r = cli_inprocess("metrics", str(p), "--protocol", str(proto), check=False)
    assert r.returncode == 2 and f"{proto}:3: geometry.vehicle_lenght: unknown key" in r.stderr
    assert "allowed keys: lane_width" in r.stderr


def test_the_metrics_of_tick_records_and_of_columns_are_the_same_numbers():
    """One path from ticks to metrics: records (the loop, the session, replay) or columns by
    name (a tick file's data frame) give what trial_metrics gives."""
    from experiment.core.algorithms import make
    from experiment.core.loop import Trial
    from experiment.core.metrics import METRICS, metrics_of_ticks
    from experiment.core.people import make_person, run_trial

    recs = run_trial(Trial(make("rbdm")), make_person("crossing", 2))
    cols = {f: [getattr(r, f) for r in recs] for f in ("t", "x_veh", "v_veh", "y_ped", "v_ped")}
    expected = trial_metrics(*cols.values())
    assert tuple(expected) == METRICS
    assert metrics_of_ticks(recs) == expected == metrics_of_ticks(pd.DataFrame(cols)) == metrics_of_ticks(cols)
    assert all(math.isnan(v) for v in metrics_of_ticks([]).values())


def test_the_dst_readings_of_a_trial_each_read_the_papers_formula_as_they_say():
    from experiment.core.metrics import DST_READINGS, dst_readings

    g = Geometry()
    t = np.arange(0, 14, 1 / 90)
    x = 80 - 8.33 * t  # a car passing at 30 km/h ...
    v = np.full_like(t, 8.33)
    y = np.maximum(4.25 - 0.5 * t, 2.0)  # ... while a pedestrian walks up to the kerb and waits
    vp = np.where(y > 2.0, 0.5, 0.0)
    r = dst_readings(t, x, v, y, vp, g)
    assert list(r) == list(DST_READINGS)
    assert r["spec"] == pytest.approx(trial_metrics(t, x, v, y, vp, g)["DST_avg"])  # SPEC §7: the metric itself
    assert r["no_half"] == pytest.approx(2 * r["spec"])
    te = trial_metrics(t, x, v, y, vp, g)["T_end"]
    sel = t <= te + 1e-12
    d = np.abs(x[sel]) + np.abs(y[sel])
    onset = int(np.argmax(y[sel] <= g.near_limit))  # from the pedestrian entering the near zone
    spec = 0.5 * (vp[sel] ** 2 + v[sel] ** 2) / (d + v[sel])
    assert r["near_zone"] == pytest.approx(spec[onset:].mean()) and r["near_zone"] > r["spec"]
    room = d - v[sel]
    assert r["minus"] == pytest.approx(
        np.minimum(0.5 * (vp[sel] ** 2 + v[sel] ** 2)[room > 0] / room[room > 0], 9.81).mean()
    )
    assert r["vehicle"] == pytest.approx((0.5 * v[sel] ** 2 / (np.abs(x[sel]) + v[sel] + 1e-9)).mean())
    signed = x[sel] + y[sel] + v[sel]  # the pedestrian stays on the kerb: as |x| + |y| while the car approaches
    kept = signed > 0
    assert r["signed"] == pytest.approx(
        np.minimum(0.5 * (vp[sel] ** 2 + v[sel] ** 2)[kept] / signed[kept], 9.81).mean()
    )
    assert r["signed"] > r["spec"]  # ... and beyond the conflict point, x < 0, the sum shrinks
    assert r["kmh"] == pytest.approx((0.5 * 3.6**2 * (vp[sel] ** 2 + v[sel] ** 2) / (d + 3.6 * v[sel])).mean())
    stopped = dst_readings(t, np.full_like(t, 50.0), 0 * v, np.full_like(t, 4.0), 0 * vp, g)  # nobody leaves
    assert all(math.isnan(value) for value in stopped.values())
