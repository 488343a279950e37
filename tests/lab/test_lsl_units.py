"""The LSL edge's pure parts: a mocap sample's room position, the marker stream's logic, and
the commands' refusals of bad input (no process, no liblsl traffic)."""

import json
import math
import os
from pathlib import Path

import pytest

from experiment.core.params import ConfigError
from experiment.lab.lsl import LslTracker, room_position, tracker_mapping
from experiment.lab.lsl_out import Markers, subscribed
from experiment.study import xdf
from experiment.wire import bus
from experiment.wire.messages import VehicleMessage
from tests.conftest import run_main


def test_a_y_up_millimetre_stream_maps_onto_the_room_and_a_lost_body_is_skipped():
    m = LslTracker(room_x="x", room_y="-z", room_z="y", scale=0.001)
    assert room_position([300.0, 1000.0, -4250.0], m) == pytest.approx((0.3, 4.25, 1.0))
    assert room_position([math.nan, 1.0, 2.0], m) is None
    assert room_position([0.0, 0.0, 0.0], m) is None  # occluded, as mocap systems send it
    shifted = LslTracker(x_channel=3, y_channel=4, z_channel=5)
    assert room_position([9, 9, 9, 1.0, 2.0, 3.0], shifted) == (1.0, 2.0, 3.0)


def test_the_rig_files_mapping_takes_the_flags_on_top_and_names_a_bad_key():
    m = tracker_mapping({"room_y": "-z", "scale": 0.001}, {"scale": None, "room_x": "y"}, "lsl.tracker")
    assert (m.room_x, m.room_y, m.scale) == ("y", "-z", 0.001)
    with pytest.raises(ConfigError, match=r"lsl\.tracker\.rooom_x: unknown key"):
        tracker_mapping({"rooom_x": "x"}, {}, "lsl.tracker")
    with pytest.raises(ConfigError, match=r"lsl\.tracker\.room_x"):
        tracker_mapping({"room_x": "w"}, {}, "lsl.tracker")


def _vehicle(seq, state="running", color="blue", v=8.0, a=0.0, ehmi=1.0, x=40.0):
    t = seq / 90
    return VehicleMessage(seq, 100.0 + t, seq, state, color, t, x, v, a, 4.0, 0.0, 0.0, 1.0, math.nan, ehmi)


def test_markers_stamp_a_trial_on_the_loops_clock_with_its_color_and_the_vehicles_visible_decisions():
    mk = Markers()
    started = {"event": "trial_started", "trial_id": "P1-t001a1", "t": 0.0, "monotonic": 100.0, "fields": []}
    out = mk.event(started, 100.0)
    assert out == []  # waits for the color
    out = mk.vehicle(_vehicle(1), 100.02)
    start = next(f for _, f in out if f["marker"] == "trial_start")
    assert start == {"marker": "trial_start", "trial_id": "P1-t001a1", "color": "blue"}
    assert (100.0, start) in out
    out = mk.vehicle(_vehicle(2, v=7.0, a=-2.0, ehmi=2.0), 100.03)
    assert {f["marker"]: f for _, f in out}["decision"]["vehicle"] == "yielding"
    assert {f["marker"]: f for _, f in out}["ehmi"]["state"] == "yielding"
    out = mk.event({"event": "trial_ended", "trial_id": "P1-t001a1", "t": 4.5, "end": "complete",
                    "deadline_misses": 3, "flags": [], "metrics": {}}, 105.0)  # fmt: skip
    assert out == [(104.5, {"marker": "trial_end", "trial_id": "P1-t001a1", "end": "complete", "flags": [],
                            "metrics": {}, "color": "blue"})]  # fmt: skip  # deadline_misses: blinded out
    q = mk.session({"phase": "questionnaire", "questionnaire": "quick", "block": 1}, 106.0)
    q += mk.session({"phase": "after_trial"}, 107.0)
    assert [f["marker"] for _, f in q] == ["questionnaire_start", "questionnaire_end"]
    assert all("algorithm" not in json.dumps(f) for _, f in out + q)


def test_the_commands_flags_allow_what_the_bridge_takes():
    from experiment.lab import commands, lsl

    assert commands.LSL_SCOPES == lsl.SCOPES and commands.LSL_AXES == lsl.AXES


def test_the_outlet_hears_no_key_that_names_an_algorithm():
    keys = bus.Keys("lab")
    heard = set(subscribed(keys).values())
    assert heard.isdisjoint({keys.trial_control, keys.trial_ticks, keys.session_unblinded, keys.session_progress})


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (("import-xdf", "/nonexistent.xdf", "--participant", "P01"), "no such XDF file"),
        (("bridge", "lsl", "--tracker", "a", "--channels", "0,1"), "expected three channel numbers"),
        (("bridge", "lsl", "--tracker", "a", "--lsl-scope", "wan"), "invalid choice: 'wan'"),
        (("lsl-out", "--rate", "0"), "--rate"),
    ],
)
def test_bad_input_is_refused_naming_what_is_allowed(args, says):
    p = run_main(*args, check=False)
    assert p.returncode != 0 and says in p.stderr, p
    assert "Traceback" not in p.stderr


def test_a_file_that_is_not_xdf_is_refused(tmp_path):
    from experiment.study.protocol import load_protocol
    from experiment.study.registry import create_participant
    from tests.conftest import ROOT

    create_participant(tmp_path, load_protocol(ROOT / "protocols" / "pilot.yaml"), "X1")
    bad = tmp_path / "bad.xdf"
    bad.write_bytes(b"not xdf at all")
    p = run_main("import-xdf", bad, "--participant", "X1", "--data", tmp_path, check=False)
    assert p.returncode == 2 and "not a readable XDF file" in p.stderr, p


def test_a_bad_rig_file_and_a_stream_not_found_are_errors_naming_what_is_wrong(tmp_path):
    rig_file = tmp_path / "rig.yaml"
    rig_file.write_text("lsl:\n  tracker: {room_y: up}\n")
    p = run_main("bridge", "lsl", "--tracker", "a", "--rig-file", rig_file, check=False)
    assert p.returncode == 2 and "lsl.tracker.room_y: 'up' is not allowed" in p.stderr, p
    p = run_main("bridge", "lsl", "--tracker", "no-such-stream-here", "--wait", "1", check=False)
    assert p.returncode == 2 and "no LSL stream matches name='no-such-stream-here'" in p.stderr, p
    assert "Traceback" not in p.stderr


def test_another_streams_sample_belongs_to_a_trial_only_inside_it_the_rigs_marker_within_half_a_millisecond():
    windows = {"T1": (10.0, 15.0)}
    stream = {"info": {"name": ["mocap"], "channel_format": ["float32"]},
              "time_stamps": [9.9996, 10.0, 15.0, 15.0004], "time_series": [[1.0], [2.0], [3.0], [4.0]]}  # fmt: skip
    rows = xdf._stream_table("P1", stream, windows)
    assert list(rows["ch0"]) == [2.0, 3.0] and rows["t"].between(0, 5.0).all()  # CI once kept one at -0.4 ms
    marks = xdf._markers_table("P1", [{"lsl_time": 9.9996, "marker": "trial_start"}], windows)
    assert marks["trial"][0] == "T1" and abs(marks["t"][0] + 4e-4) < 1e-9


def test_a_cache_that_cannot_be_written_puts_the_machine_scope_config_in_the_temporary_directory(tmp_path, monkeypatch):
    """A read-only home: discovery still stays on the machine, never a failed bridge."""
    import tempfile

    from experiment.lab.lsl import MACHINE_CONFIG, use_lsl_config

    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv("HIL_CACHE", str(tmp_path / "a-file" / "cache"))  # no directory can be made under a file
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.delenv("LSLAPICFG", raising=False)
    path = Path(use_lsl_config("machine"))
    assert path.read_text() == MACHINE_CONFIG and path.parent.parent == tmp_path / "tmp"
    assert os.environ["LSLAPICFG"] == str(path)
    assert use_lsl_config("lan", say=lambda m: None) is None and "LSLAPICFG" not in os.environ  # and lan drops it
