"""The data dictionary: every column of every export is in docs/DATA.md with its type, unit
and meaning, the same as experiment/study/dictionary.py and the Parquet schema's metadata."""

import re
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from experiment.cli import main
from experiment.study.dictionary import TABLES

ROOT = Path(__file__).resolve().parents[2]
# tables only some studies have: tests/study/test_traffic_protocol.py, tests/study/test_group_protocol.py
ONLY_SOME = ("traffic", "crossings", "companions", "pedestrian_metrics")
ROW = re.compile(r"^\| `([A-Za-z_]+)` \| (\w+) \| ([^|]+) \| ([^|]+) \| (✓|–) \|$")


def documented() -> dict[str, dict[str, tuple]]:
    """DATA.md's column tables: table -> column -> (type, unit, meaning, blinded too)."""
    out: dict[str, dict[str, tuple]] = {}
    table = None
    for line in (ROOT / "docs" / "DATA.md").read_text().splitlines():
        if m := re.match(r"^## `(\w+)`", line):
            table = m.group(1)
            out[table] = {}
        elif line.startswith("## "):
            table = None
        elif table and (m := ROW.match(line)):
            name, typ, unit, meaning, blinded = m.groups()
            out[table][name] = (typ, unit.strip(), meaning.strip(), blinded == "✓")
    return out


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """A pilot session run headless, exported blinded and unblinded, as CSV and Parquet."""
    d = tmp_path_factory.mktemp("dictionary")
    data = str(d / "data")
    assert main(["participant", "new", "--protocol", str(ROOT / "protocols" / "pilot.yaml"), "--data", data]) == 0
    assert main(["run", "P01", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", data]) == 0
    assert main(["exclude", "P01", "--reason", "a test", "--data", data]) == 0  # a session event with no trial
    out = {}
    for unblind in (False, True):
        for fmt in ("csv", "parquet"):
            target = d / f"{fmt}-{unblind}"
            assert (
                main(["export", "P01", "--format", fmt, "--out", str(target), "--data", data] + ["--unblind"] * unblind)
                == 0
            )
            out[fmt, unblind] = target
    return out


def test_every_exported_column_is_documented_with_its_unit(exports):
    docs = documented()
    assert set(docs) == set(TABLES)
    assert set(TABLES) == {
        "trials",
        "ticks",
        "answers",
        "events",
        "traffic",
        "crossings",
        "companions",
        "pedestrian_metrics",
    }
    for table, cols in TABLES.items():
        assert list(docs[table]) == [c.name for c in cols], table  # the same columns, in the export's order
        for c in cols:
            assert docs[table][c.name] == (c.type, c.unit, c.meaning, not c.unblinded_only), (table, c.name)
        for unblind in (False, True):
            if table in ONLY_SOME:  # the pilot has no other road users nor companions: their own tests
                assert not (exports["csv", unblind] / f"{table}.csv").exists()
                continue
            header = list(pd.read_csv(exports["csv", unblind] / f"{table}.csv", nrows=0).columns)
            assert header == [n for n, d in docs[table].items() if unblind or d[3]], (table, unblind)
            assert len(pd.read_csv(exports["csv", unblind] / f"{table}.csv")) > 0, table


def test_parquet_fields_carry_the_dictionarys_units_and_descriptions(exports):
    docs = documented()
    for table in set(TABLES) - set(ONLY_SOME):  # those: their own tests
        schema = pq.read_schema(exports["parquet", True] / f"{table}.parquet")
        assert schema.names == list(docs[table])
        for f in schema:
            typ, unit, meaning, _ = docs[table][f.name]
            assert f.metadata == {b"unit": unit.encode(), b"description": meaning.encode(), b"type": typ.encode()}
            kind = {"number": "double", "text": "string", "integer": "int64", "boolean": "bool"}[typ]
            assert str(f.type).replace("large_", "") == kind, (table, f.name, f.type)


def test_answers_are_typed_and_times_have_iso_twins(exports):
    a = pd.read_parquet(exports["parquet", False] / "answers.parquet")
    scale = a["item"].isin(["safe", "q2"])
    assert a.loc[scale, "value_number"].between(0, 15).all() and a.loc[scale, "value_text"].isna().all()
    assert a.loc[a["item"] == "q1", "value_text"].isin(["red", "green", "blue"]).all()
    assert a.loc[~scale, "value_number"].isna().all()
    for table, col in (("answers", "answered_at"), ("trials", "started_at"), ("events", "wall")):
        df = pd.read_csv(exports["csv", False] / f"{table}.csv")
        df = df[df[col].notna()]
        iso = pd.to_datetime(df[f"{col}_utc"], format="ISO8601", utc=True)
        assert df[f"{col}_utc"].str.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z").all()
        assert ((iso - pd.to_datetime(df[col], unit="s", utc=True)).abs() < pd.Timedelta(milliseconds=1)).all()
