"""Golden recordings: short recorded trials replayed on every test run, so that a change of an
algorithm or of the loop shows up as the first tick and field that differ.

Made only by `.venv/bin/python tests/data/make_golden.py` (regenerate them when a change is intended)."""

from pathlib import Path
from typing import get_args

import pytest

from experiment.core.algorithms.base import BUILT_BASES, AlgorithmStatus, LoopStatus, built_status
from experiment.replay.recordings import golden_failure, load_golden
from experiment.replay.replay import replay

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden"
FILES = sorted(GOLDEN.glob("*.json.gz"))


def check(path: Path, **parameters) -> None:
    rec, description = load_golden(path)
    if parameters:
        rec = rec._replace(request={**rec.request, "parameters": {**rec.request["parameters"], **parameters}})
    result = replay(rec)
    if not result.identical:
        raise AssertionError(golden_failure(path, result, description))


def test_the_golden_recordings_are_there_and_cover_what_they_claim():
    names = {p.name.removesuffix(".json.gz") for p in FILES}
    assert {"iampdm_crossing", "iampdm_fallback", "rbdm_delayed_crossing", "nia_crossing", "rbdm_watchdog"} <= names
    statuses = {n: {r.status for r in load_golden(GOLDEN / f"{n}.json.gz")[0].ticks} for n in names}
    assert any(s.startswith("fallback_plan") for s in statuses["iampdm_fallback"])
    assert {"mpc_go", "mpc_yield"} <= statuses["iampdm_crossing"] and "rule_yield" in statuses["rbdm_delayed_crossing"]
    assert "watchdog:tracker" in statuses["rbdm_watchdog"] and "nia_stop" in statuses["nia_crossing"]
    words = {*get_args(LoopStatus), *get_args(AlgorithmStatus)}
    for s in set().union(*statuses.values()):  # each a word of the Status type, or one built_status builds
        base = next((b for b in BUILT_BASES if s.startswith(b)), None)
        assert s in words or (base is not None and built_status(base, s.removeprefix(base)) == s), s


@pytest.mark.parametrize("path", FILES, ids=[p.name.removesuffix(".json.gz") for p in FILES])
def test_a_golden_recording_replays_identically(path):
    check(path)


def test_a_changed_parameter_fails_naming_the_first_differing_tick_and_field():
    with pytest.raises(AssertionError) as e:
        check(GOLDEN / "iampdm_crossing.json.gz", w_safe=101.0)
    msg = str(e.value)
    assert "iampdm_crossing.json.gz" in msg and "first differing tick " in msg and ", field " in msg
    assert "tests/data/make_golden.py" in msg
    with pytest.raises(AssertionError, match=r"first differing tick \d+ \(t = [\d.]+ s\), field \w+"):
        check(GOLDEN / "rbdm_delayed_crossing.json.gz", i_th=0.9)


def test_a_file_that_is_not_a_golden_recording_is_refused_by_name(tmp_path):
    bad = tmp_path / "x.json.gz"
    bad.write_bytes(b"not gzip")
    with pytest.raises(ValueError, match=r"x.json.gz: not a golden recording .*make_golden.py"):
        load_golden(bad)
