"""protocols/two_pedestrians.yaml (issue 25): a session of two pedestrians run headless with a
simulated companion, its companions' rows stored, the group's metrics on every trial, each
pedestrian's in the export, and every trial replayed bit-exactly from the store."""

import math

import pandas as pd
import pyarrow.parquet as pq
import pytest

from experiment.cli import main
from experiment.study.store import open_participant
from tests.conftest import ROOT, tiny_protocol
from tests.study.test_dictionary import documented

PROTOCOL = ROOT / "protocols" / "two_pedestrians.yaml"


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    d = tmp_path_factory.mktemp("group")
    data = str(d / "data")
    assert main(["participant", "new", "--protocol", str(PROTOCOL), "--data", data]) == 0
    assert main(["run", "P01", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", data]) == 0
    for fmt in ("csv", "parquet"):
        assert main(["export", "P01", "--format", fmt, "--out", str(d / fmt), "--data", data]) == 0
    return d, data


def test_a_two_pedestrian_session_stores_the_companion_and_the_groups_metrics(session):
    d, _ = session
    with open_participant(d / "data", "P01", readonly=True) as store:
        trials = [t for t in store.trials() if t["status"] == "complete"]
        assert len(trials) == 12 and {t["scenario"] for t in trials} == {"crossing-crosses", "crossing-waits"}
        for t in trials:
            assert len(store.companion_ticks(t["trial_id"])) == t["ticks"] == len(store.ticks(t["trial_id"]))
    each = pd.read_csv(d / "csv" / "pedestrian_metrics.csv")
    rows = pd.read_csv(d / "csv" / "trials.csv").set_index("trial_id")
    assert set(each["pedestrian"]) == {1, 2} and len(each) == 2 * 12
    for trial, m in each.groupby("trial"):
        assert rows.loc[trial, "T_end"] == pytest.approx(m["T_end"].max())  # the last interaction's
        assert rows.loc[trial, "TTC_avg"] == pytest.approx(m["TTC_avg"].min())  # the closest
        assert rows.loc[trial, "DST_avg"] == pytest.approx(m["DST_avg"].max())  # the hardest
    # the companion who crosses does so before the car has passed; the one who waits, after it
    companions = pd.read_csv(d / "csv" / "companions.csv")
    ticks = pd.read_csv(d / "csv" / "ticks.csv")
    before_the_car = {"crossing-crosses": 0, "crossing-waits": 0}
    for trial, c in companions.groupby("trial"):
        t = ticks[ticks.trial == trial]
        passed = t.t[t.x_veh < -6.0].min() if (t.x_veh < -6.0).any() else math.inf  # the rear has left the crosswalk
        theirs = t.t.values[(c.y_ped < -1.75).values].min() if (c.y_ped < -1.75).any() else math.inf
        before_the_car[rows.loc[trial, "scenario"]] += theirs < passed
        assert (c.intention > 0.5).any() == rows.loc[trial, "scenario"].endswith(
            "crosses"
        )  # only the crossing one presses
    assert before_the_car == {"crossing-crosses": 6, "crossing-waits": 0}


def test_the_group_tables_are_documented_and_every_trial_replays_identically(session, capsys):
    d, data = session
    docs = documented()
    for table in ("companions", "pedestrian_metrics"):
        assert list(pd.read_csv(d / "csv" / f"{table}.csv", nrows=0).columns) == list(docs[table])
        schema = pq.read_schema(d / "parquet" / f"{table}.parquet")
        assert schema.names == list(docs[table])
        assert all(f.metadata[b"unit"] == docs[table][f.name][1].encode() for f in schema)
    assert main(["replay", "P01", "--all", "--data", data]) == 0
    assert "12 of 12 trials identical" in capsys.readouterr().out


def test_a_live_session_of_two_pedestrians_over_zenoh_is_stored_exported_and_replayed(tmp_path, cli):
    """Issue 25's acceptance: the loop node and two simulated participants in processes of their own
    (the session starts them: p1, and its companion p2 from the opposite kerb), in real time over
    Zenoh; every trial stored with its companion's rows, exported, and replayed bit-exactly."""
    text = (
        tiny_protocol(tmp_path)
        .read_text()
        .replace(
            "    instruction: You want to cross in front of the vehicle.",
            "    companions: [{kerb: opposite, offset: 1.0, person: {intent: before}}]\n"
            "    instruction: You want to cross in front of the vehicle.",
            1,
        )
    )
    (tmp_path / "group.yaml").write_text(text)
    data = str(tmp_path / "data")
    cli("participant", "new", "--protocol", str(tmp_path / "group.yaml"), "--data", data)
    run = cli("run", "P01", "--inputs", "sim", "--no-view", "--data", data, timeout=240)
    assert "session complete: 3 of 3 trials" in run.stdout, run.stdout + run.stderr
    assert "simulated companion 1 ready" in run.stdout + run.stderr
    with open_participant(tmp_path / "data", "P01", readonly=True) as store:
        trials = store.trials()
        assert [t["status"] for t in trials] == ["complete"] * 3
        for t in trials:
            ticks, rows = store.ticks(t["trial_id"]), store.companion_ticks(t["trial_id"])
            assert len(rows) == len(ticks) == t["ticks"] and t["T_end"] > 4.0  # none started with someone across
            assert rows[0].y_ped > 1.75 and min(r.y_ped for r in rows) < -1.75  # the companion crossed
    cli("export", "P01", "--out", str(tmp_path / "csv"), "--data", data)
    assert len(pd.read_csv(tmp_path / "csv" / "pedestrian_metrics.csv")) == 6
    replayed = cli("replay", "P01", "--all", "--data", data)
    assert "3 of 3 trials identical" in replayed.stdout


def test_analyze_reports_each_pedestrians_metrics_beside_the_groups(session):
    d, data = session
    assert main(["analyze", data, "--out", str(d / "report")]) == 0
    each = pd.read_csv(d / "report" / "pedestrians.csv")
    assert len(each) == 2 * 3 * 2 and set(each["pedestrian"]) == {1, 2}  # conditions × algorithms × pedestrians
    assert (each["trials"] == 2).all()
    assert "Several pedestrians: each one" in (d / "report" / "report.html").read_text()


@pytest.mark.parametrize(
    "companions, message",
    [
        (
            "[{kerb: left}]",
            "scenarios.crossing.companions[0].kerb: 'left' is not allowed; expected one of near, opposite",
        ),
        ("[{seat: 2}]", "scenarios.crossing.companions[0].seat: unknown key 'seat'; allowed keys: kerb, offset"),
        ("[{}, {}, {}, {}]", "scenarios.crossing.companions: expected a list of at most 3 companions"),
        ("[{tracker: a/b}]", "scenarios.crossing.companions[0].tracker"),
        ("[{person: {intent: fly}}]", "scenarios.crossing.companions[0].person.intent"),
        ("{kerb: near}", "scenarios.crossing.companions: expected a list"),
    ],
)
def test_a_bad_companion_names_the_file_line_key_and_what_is_allowed(tmp_path, companions, message):
    from experiment.core.params import ConfigError
    from experiment.study.protocol import load_protocol

    text = PROTOCOL.read_text().replace("    companions: [{kerb: near, offset: 1.0}]", f"    companions: {companions}")
    (tmp_path / "p.yaml").write_text(text)
    with pytest.raises(ConfigError) as e:
        load_protocol(tmp_path / "p.yaml")
    assert str(e.value).startswith(f"{tmp_path / 'p.yaml'}:") and message in str(e.value), str(e.value)


def test_the_opposite_kerb_needs_a_road_of_one_lane(tmp_path):
    from experiment.core.params import ConfigError
    from experiment.study.protocol import load_protocol

    text = PROTOCOL.read_text().replace(
        "    companions: [{kerb: near, offset: 1.0}]", "    companions: [{kerb: opposite}]"
    )
    (tmp_path / "p.yaml").write_text(text.replace("geometry: {}", "geometry: {lanes: 2}"))
    with pytest.raises(ConfigError, match="a companion from the opposite kerb needs a road of one lane"):
        load_protocol(tmp_path / "p.yaml")


def test_follow_is_a_companions_intent_not_the_participants(tmp_path):
    from experiment.core.params import ConfigError
    from experiment.study.protocol import load_protocol

    (tmp_path / "p.yaml").write_text(
        PROTOCOL.read_text().replace("    person: {intent: before}\n", "    person: {intent: follow}\n", 1)
    )
    with pytest.raises(ConfigError, match=r"scenarios\.crossing\.person\.intent: follow is a companion's"):
        load_protocol(tmp_path / "p.yaml")
