"""Other road users in a protocol: platoons in a scenario, in its scene and start request, a
simulated trial beside them, and errors that name the file, line and key."""

import pytest

from experiment.core.params import ConfigError
from experiment.core.traffic import RoadUser
from experiment.study.protocol import load_protocol
from experiment.study.trials import protocol_scene, simulate_trial, trial_request

STREAM = """study: stream
seed: 3
algorithms: {iampdm: {}, rbdm: {}, nia: {}}
geometry: {lanes: 2}
scenarios:
  crossing:
    person: {intent: before}
    instruction: Cross in front of the vehicle if you feel safe.
    traffic:
      - {lane: 1, direction: opposite, distance: 20.0, speed: 10.0, gaps: [2.0, 3.0], yielding: 2}
blocks:
  - scenarios: [crossing]
    repetitions: 1
"""


def _protocol(tmp_path, text=STREAM):
    (tmp_path / "stream.yaml").write_text(text)
    return load_protocol(tmp_path / "stream.yaml")


def test_a_platoon_in_a_scenario_reaches_the_scene_and_the_start_request(tmp_path):
    p = _protocol(tmp_path)
    users = p.scenarios["crossing"].traffic
    assert [u.distance for u in users] == [20.0, 20.0 + 4.5 + 20.0, 44.5 + 4.5 + 30.0]
    assert [u.yields for u in users] == [False, False, True] and {u.direction for u in users} == {"opposite"}
    scene = protocol_scene(p, "crossing")
    key = {"red": "iampdm", "green": "rbdm", "blue": "nia"}
    req = trial_request(p, key, {"trial_id": "S1-t001a1", "scenario": "crossing", "color": "green"})
    assert req["traffic"] == scene["traffic"] and [RoadUser(**u) for u in req["traffic"]] == list(users)
    assert "traffic" not in protocol_scene(p)  # between trials: the protocol's street, no one on it


def test_a_simulated_person_crosses_every_lane_and_waits_for_a_car_that_would_be_in_their_way(tmp_path):
    key = {"red": "iampdm", "green": "rbdm", "blue": "nia"}
    row = {"trial_id": "S1-t001a1", "scenario": "crossing", "color": "green", "idx": 1, "attempt": 1}
    g = _protocol(tmp_path).geometry
    far = STREAM.replace("distance: 20.0", "distance: 400.0")  # still far away when the person crosses
    ticks, result = simulate_trial(_protocol(tmp_path, far), key, row, seed=3, index=1)
    assert min(r.y_ped for r in ticks) < g.far_kerb and "traffic_conflict" not in result.flags
    steps_on = next(r.t for r in ticks if r.y_ped < g.kerb)
    on_lane_1 = next(r.t for r in ticks if abs(r.y_ped + g.lane_width) <= g.lane_width / 2)
    in_the_way = f"distance: {10.0 * on_lane_1 + 1.0:.2f}, speed: 10.0, length: 20.0"  # there as they would step on
    ticks, result = simulate_trial(_protocol(tmp_path, STREAM.replace("distance: 20.0, speed: 10.0", in_the_way)),
                                   key, row, seed=3, index=1)  # fmt: skip
    assert "traffic_conflict" not in result.flags and min(r.y_ped for r in ticks) < g.far_kerb
    assert next(r.t for r in ticks if r.y_ped < g.kerb) > steps_on + 1.0  # they let it pass first


AT = r"stream.yaml:10: scenarios.crossing.traffic\[0\]"  # the platoon's line


@pytest.mark.parametrize(
    "old,new,says",
    [
        ("gaps: [2.0, 3.0]", "gaps: [2.0, -3.0]", AT + r".gaps: \[2.0, -3.0\] is not allowed"),
        ("yielding: 2", "yielding: 3", AT + r".yielding: 3 is not allowed; the platoon's vehicles are 0 to 2"),
        (
            "lane: 1,",
            "lane: 2,",
            r"stream.yaml:9: scenarios.crossing.traffic: a road user on lane 2; the street has lanes 0 to 1",
        ),
        ("lane: 1,", "lane: 1, colour: red,", AT + r".colour: unknown key 'colour'"),
        (
            "direction: opposite",
            "direction: left",
            AT + r".direction: 'left' is not allowed; expected one of same, opposite",
        ),
    ],
)
def test_a_wrong_road_user_is_named_by_file_line_and_key(tmp_path, old, new, says):
    with pytest.raises(ConfigError, match=says):
        _protocol(tmp_path, STREAM.replace(old, new))


def test_a_headless_session_beside_a_platoon_exports_each_road_users_metrics_as_data_md_says(tmp_path):
    import pandas as pd
    import pyarrow.parquet as pq

    from experiment.cli import main
    from experiment.study.dictionary import TABLES
    from tests.study.test_dictionary import documented

    (tmp_path / "stream.yaml").write_text(STREAM)
    data = str(tmp_path / "data")
    assert main(["participant", "new", "--protocol", str(tmp_path / "stream.yaml"), "--data", data]) == 0
    assert main(["run", "P01", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", data]) == 0
    pid = "P01"
    assert main(["export", pid, "--format", "parquet", "--out", str(tmp_path / "pq"), "--data", data]) == 0
    assert main(["export", pid, "--out", str(tmp_path / "csv"), "--data", data]) == 0
    road = pd.read_csv(tmp_path / "csv" / "traffic.csv")
    trials = pd.read_csv(tmp_path / "csv" / "trials.csv")
    doc = documented()["traffic"]
    assert list(road.columns) == list(doc) == [c.name for c in TABLES["traffic"]]
    assert len(road) == 3 * len(trials) and list(road.road_user[:3]) == [0, 1, 2]
    assert road.TTC_min.notna().all() and (road.distance_min >= 0).all()
    flagged = trials.set_index("trial_id")["flags"].astype(str).str.contains("traffic_conflict")
    assert (road.groupby("trial").conflict.any() == flagged[road.trial.unique()]).all()  # the trial's flag, per car
    for table in ("traffic", "crossings"):
        doc = documented()[table]
        schema = pq.read_schema(tmp_path / "pq" / f"{table}.parquet")
        assert schema.names == list(doc) and [f.metadata[b"unit"].decode() for f in schema] == [
            d[1] for d in doc.values()
        ]
    crossings = pd.read_csv(tmp_path / "csv" / "crossings.csv")
    assert list(crossings.trial) == list(trials.trial_id) and crossings.crossing_start.notna().all()
    assert (crossings.accepted_gap.dropna() > 2.0).all() and crossings.accepted_gap.notna().any()
    assert (crossings.button_held > 0).all()  # the person presses, then goes
