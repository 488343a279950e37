"""MCAP export: each trial's streams read back with the mcap package, every tick on every
stream and equal to the store; a blinded MCAP export names no algorithm."""

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from experiment.core.blinding import CODES, DECISION_FIELDS
from experiment.study.export_mcap import EVENTS, STREAMS
from experiment.study.store import open_participant

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from tests.conftest import run_main

    data = tmp_path_factory.mktemp("mcap")
    run_main(
        "participant", "new", "--protocol", str(ROOT / "protocols" / "pilot.yaml"), "--id", "M1", "--data", str(data)
    )
    run_main("run", "M1", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(data))
    for blind in ("blinded", "unblinded"):
        extra = ["--unblind"] if blind == "unblinded" else []
        run_main("export", "M1", "--format", "mcap", "--out", str(data / blind), "--data", str(data), *extra)
    return data


def _read(path: Path) -> tuple[dict, dict, dict]:
    """Messages by topic (decoded JSON), schemas by name, and the file's metadata."""
    topics: dict[str, list] = {}
    schemas = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            schemas[schema.name] = json.loads(schema.data)
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        header = reader.get_header()
        meta["header"] = {"library": header.library, "profile": header.profile}
    return topics, schemas, meta


def test_each_trial_reads_back_with_every_tick_on_every_stream(session):
    with open_participant(session, "M1", readonly=True) as st:
        trials = {t["trial_id"]: st.ticks(t["trial_id"]) for t in st.trials() if t["ticks"]}
        key = st.color_key()
    files = sorted((session / "unblinded").glob("*.mcap"))
    assert [f.stem for f in files] == sorted(trials) and len(files) == 6
    for f in files:
        stored = trials[f.stem]
        topics, schemas, meta = _read(f)
        assert set(topics) == {*STREAMS, EVENTS}
        for topic, (name, columns) in STREAMS.items():
            assert [m["tick"] for m in topics[topic]] == list(range(len(stored)))  # every tick, in order
            assert set(schemas[name]["properties"]) == {"tick", "t", *columns}
        for rec, veh, ped, dec in zip(stored, topics["/vehicle"], topics["/pedestrian"], topics["/decision"]):
            assert (veh["x_veh"], veh["v_veh"], veh["a_cmd"]) == (rec.x_veh, rec.v_veh, rec.a_cmd)  # bit for bit
            assert (ped["y_ped"], ped["intention"], ped["zone"]) == (rec.y_ped, rec.intention, rec.zone)
            assert (dec["status"], dec["fallback"]) == (rec.status, rec.fallback)
        assert [(e["event"], e["end"]) for e in topics[EVENTS]] == [("trial_stored", "complete")]
        assert meta["trial"]["trial_id"] == f.stem and meta["trial"]["algorithm"] == key[meta["trial"]["color"]]


def test_a_blinded_mcap_export_reveals_no_algorithm(session):
    files = sorted((session / "blinded").glob("*.mcap"))
    assert len(files) == 6
    statuses = set()
    for f in files:
        topics, schemas, meta = _read(f)
        assert len(topics["/vehicle"]) == int(meta["trial"]["ticks"]) == len(topics["/decision"])
        fields = {p for s in schemas.values() for p in s.get("properties", {})}
        fields |= {k for msgs in topics.values() for m in msgs for k in m}
        assert not fields & set(DECISION_FIELDS) and "algorithm" not in meta["trial"]
        assert "deadline_misses" not in fields
        statuses |= {m["status"] for m in topics["/decision"]}
        # what the file holds, decoded (its compressed bytes may spell anything by chance)
        decoded = json.dumps([topics, schemas, meta])
        assert not any(w in decoded for w in ("iampdm", "rbdm", "nia", "mpc", "rule_", "solve_ms")), f
    assert statuses <= set(CODES) and {"steady", "brake"} <= statuses
