"""docs/PROTOCOL.md is what the definitions that validate a protocol generate, names every key
they declare, and its minimal protocol loads."""

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest

from experiment.core.params import declared, param
from experiment.study import reference
from experiment.study.protocol import Protocol, load_protocol

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "PROTOCOL.md"


def test_the_committed_reference_is_the_codes():
    assert DOC.read_text() == reference.render(), f"run: {reference.COMMAND}"


def _paths(cls: type, path: str = "") -> list[str]:
    """Every key path the protocol's dataclasses declare, read from their metadata here
    (not by the generator), so a key the generator skips is missed."""
    out = []
    for f in declared(cls):
        key = f"{path}.{f.name}" if path else f.name
        out.append(key)
        sec, each = f.metadata.get("section"), f.metadata.get("each", "")
        inner = key + each if each == "[i]" else (f"{key}.{each}" if each else key)
        if dataclasses.is_dataclass(sec):
            out += _paths(sec, inner)
        elif sec is not None:
            for name, v in sec.items():
                if isinstance(v, tuple):  # key -> (type, doc)
                    out.append(f"{inner}.{name}")
                else:  # name -> dataclass, named by the mapping around it
                    out += _paths(v, re.sub(r"<\w+>(?!.*<\w+>)", name, inner))
    return out


def test_every_declared_key_of_every_section_is_in_the_reference_once():
    text = DOC.read_text()
    rows = re.findall(r"^\| `([^`]+)` \|", text, flags=re.M)
    paths = _paths(Protocol)
    assert len(paths) > 90  # the walk reached the algorithms' parameters and the items
    for must in ("blocks[i].repetitions", "questionnaires.<id>.items[i].per_color", "answer_table[i].label"):
        assert must in paths
    assert sorted(rows) == sorted(paths)


def test_every_key_says_what_it_means_and_gives_an_example():
    rows = [r for s in reference.sections() for r in s.rows]
    assert all(r.doc and r.example and r.type and r.default for r in rows)
    ranged = {r.path: r for r in rows}
    assert ranged["timing.rate"][1:5] == ("number", "90.0", "Hz", "[10.0, 1000.0]")
    assert ranged["blocks[i].repetitions"].allowed == "an integer in [1, 20]"  # from the rule that checks it
    assert ranged["algorithms.rbdm.parameters.rules"].allowed == "one of spec, paper"
    assert ranged["seed"].example == "2026"  # from protocols/varga2026.yaml


def test_a_key_without_a_description_fails_the_generator():
    @dataclasses.dataclass(frozen=True)
    class Undocumented:
        rate: float = param(90.0, lo=1.0, hi=100.0, unit="Hz", doc="ticks per second")
        gain: float = param(1.0, lo=0.0, hi=2.0)

    with pytest.raises(ValueError, match=r"Undocumented\.gain \(x\.gain\): no doc="):
        reference.sections(Undocumented, "x", "", [{}])


def test_the_minimal_protocol_in_the_reference_loads(tmp_path):
    assert f"```yaml\n{reference.MINIMAL}```" in DOC.read_text()
    f = tmp_path / "my_study.yaml"
    f.write_text(reference.MINIMAL)
    p = load_protocol(f)
    assert p.n_trials == 3 and p.title == "my_study" and p.timing.rate == 90.0


def test_check_names_a_stale_file_and_passes_a_current_one(tmp_path):
    f = tmp_path / "PROTOCOL.md"
    f.write_text(reference.render().replace("| `seed` |", "| `sead` |"))

    def check():
        cmd = [sys.executable, "-m", "experiment.study.reference", "--check", str(f)]
        return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)

    stale = check()
    assert stale.returncode == 1 and f"{f} is stale" in stale.stderr
    assert reference.main([str(f)]) == 0 and f.read_text() == reference.render()
    assert check().returncode == 0
