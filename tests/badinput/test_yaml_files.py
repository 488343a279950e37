"""Bad protocol and parameter files: each gets a ConfigError naming the file, line and key
and what is allowed — never a hang, a traceback or a silently different study."""

import string
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiment.core.params import ConfigError
from experiment.study.protocol import load_parameter_file, load_protocol

ROOT = Path(__file__).resolve().parents[2]
PILOT = (ROOT / "protocols" / "pilot.yaml").read_text()
BOMB = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n" for p, c in zip("abcdefgh", "bcdefghi")
)


def write(tmp_path: Path, text: str, name: str = "study.yaml") -> Path:
    f = tmp_path / name
    f.write_text(text)
    return f


def test_an_alias_bomb_is_refused_at_once(tmp_path):
    f = write(tmp_path, "study: x\n" + BOMB)
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=rf"{f}: more than 100000 values once its aliases"):
        load_protocol(f)
    assert time.monotonic() - t0 < 2.0


def test_an_alias_bomb_in_a_parameter_file_too(tmp_path):
    f = write(tmp_path, BOMB, "p.yaml")
    with pytest.raises(ConfigError, match="alias bomb"):
        load_parameter_file(f, "rbdm")


def test_a_file_too_large_is_refused_unread(tmp_path):
    f = write(tmp_path, "# " + "x" * (1 << 20) + "\n")
    with pytest.raises(ConfigError, match=rf"{f}: \d+ bytes; a protocol or parameter file may have at most"):
        load_protocol(f)


def test_ordinary_aliases_still_work(tmp_path):
    text = PILOT.replace("  iampdm: {}", "  iampdm: &same {}").replace("  nia: {}", "  nia: *same")
    assert load_protocol(write(tmp_path, text)).study == "pilot"


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("seed: 7", "seed: 7\nseed: 8", r":5: seed: given twice \(first on line 4\)"),
        ("  quick:\n    title:", "  quick:\n    title: x\n    title:", r"questionnaires\.quick\.title: given twice"),
        ("colors: [red, green, blue]", "colors: 5", r":5: colors: 5 is not allowed; expected a list of the three"),
        ("colors: [red, green, blue]", "colors: [red, [green], blue]", r"colors: .* is not allowed"),
        ("  - {from: 0, to: 0,", "  - {from: false, to: 0,", r"answer_table\[0\]\.from: False is not allowed"),
        ("questionnaire: quick", "questionnaire: [quick]", r"blocks\[0\]\.questionnaire: \['quick'\] is not allowed"),
        ("final_questionnaire: final", "final_questionnaire: {a: 1}", r"final_questionnaire: .* is not allowed"),
        ("seed: 7", "seed: 7\nrig: [a, b]", r":5: rig: \['a', 'b'\] is not allowed; expected a name of 1-32"),
        ("seed: 7", "seed: 7\nrig: lab/two", r"rig: 'lab/two' is not allowed"),
        ("title: Pilot (6 trials)", "title: [a]", r":3: title: \['a'\] is not allowed; expected a non-empty text"),
        (
            'per_color: true, min: 0, max: 15, text: "How',
            'per_color: true, min: false, max: true, text: "How',
            r"items\[0\]\.min: min False, max True are not allowed; expected integers min < max",
        ),
        ("scenarios: [crossing, delayed_remaining]", "scenarios: [crossing, [x]]", r"blocks\[0\]\.scenarios:"),
        ("  iampdm: {}", "  iampdm: {parameters: {}, parameter_file: p.yaml}", r"algorithms\.iampdm: expected \{\}"),
        ("study: pilot", "study: pilot\n5: five", r":3: key '5' is not text"),
        ("study: pilot", "study: pilot\non: yes", r"key 'on' is not text"),
        ("type: scale, per_color", "type: [scale], per_color", r"items\[0\]\.type: \['scale'\] is not allowed"),
    ],
)
def test_wrong_types_and_duplicate_keys_are_errors(tmp_path, old, new, message):
    assert old in PILOT
    f = write(tmp_path, PILOT.replace(old, new, 1))
    with pytest.raises(ConfigError, match=message) as e:
        load_protocol(f)
    assert str(f) in str(e.value)


def test_an_answer_table_that_is_not_a_list(tmp_path):
    f = write(tmp_path, PILOT.split("answer_table:")[0] + "answer_table: 5\n")
    with pytest.raises(ConfigError, match=r":\d+: answer_table: 5 is not allowed; expected a list of"):
        load_protocol(f)


def test_duplicate_keys_in_a_parameter_file(tmp_path):
    f = write(tmp_path, "rbdm:\n  d_stop: 3\n  d_stop: 4\n", "p.yaml")
    with pytest.raises(ConfigError, match=rf"{f}:3: rbdm\.d_stop: given twice \(first on line 2\)"):
        load_parameter_file(f, "rbdm")


def test_a_parameter_file_without_the_algorithms_section_is_said_plainly(tmp_path):
    write(tmp_path, "rbdm: {}\n", "p.yaml")
    f = write(tmp_path, PILOT.replace("  iampdm: {}", "  iampdm: {parameter_file: p.yaml}"))
    with pytest.raises(ConfigError, match=r"p\.yaml: has parameters for rbdm but none for iampdm; add an 'iampdm:'"):
        load_protocol(f)
    assert load_parameter_file(tmp_path / "p.yaml", "iampdm", required=False).horizon == 30  # demo, tune: defaults


def test_text_that_is_not_utf8_or_several_documents(tmp_path):
    f = tmp_path / "study.yaml"
    f.write_bytes(b"study: \xff\xfe\n")
    with pytest.raises(ConfigError, match=rf"{f}: not UTF-8 text"):
        load_protocol(f)
    with pytest.raises(ConfigError, match=r"not valid YAML: .*single document"):
        load_protocol(write(tmp_path, PILOT + "\n---\nstudy: other\n"))


# -- fuzz: any document, and any change to a valid one, is a study or a ConfigError ----------------

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**6), 10**6), st.floats(allow_nan=True), st.text(max_size=8)
)
KEY = string.ascii_lowercase + "_"
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(string.ascii_lowercase, max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)
BASE = yaml.safe_load(PILOT)


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


PATHS = list(_paths(BASE))[1:]


def _mutate(doc, path, value, delete):
    import copy

    doc = copy.deepcopy(doc)
    parent = doc
    for p in path[:-1]:
        parent = parent[p]
    if delete and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return doc


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(st.sampled_from(PATHS), values, st.booleans()), min_size=1, max_size=3),
    st.booleans(),
    st.text(max_size=40),
)
def test_fuzzed_protocols_give_a_study_or_a_config_error(tmp_path_factory, changes, raw, junk):
    doc = BASE
    for path, value, delete in changes:
        try:
            doc = _mutate(doc, path, value, delete)
        except (KeyError, IndexError, TypeError):  # an earlier change removed the path
            pass
    text = yaml.dump(doc, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), allow_unicode=True) + (
        junk if raw else ""
    )
    f = tmp_path_factory.getbasetemp() / "fuzz.yaml"
    f.write_text(text)
    try:
        load_protocol(f)
    except ConfigError as e:
        assert str(f) in str(e)


def test_a_control_character_names_its_line(tmp_path):
    f = write(tmp_path, "study: pilot\ntitle: a\x00b\n")
    with pytest.raises(ConfigError, match=rf"{f}:2: not YAML text: character #x0000"):
        load_protocol(f)


def test_a_screen_file_with_a_key_twice_or_a_scale_too_wide_is_refused(tmp_path):
    from experiment.view.projection import load_screen

    text = (ROOT / "protocols" / "screen.yaml").read_text()
    bad = tmp_path / "screen.yaml"
    bad.write_text(text.replace("  pixels:", "  pixels: [10, 10]\n  pixels:", 1))
    with pytest.raises(ConfigError, match=r"screen.yaml.*pixels.*twice"):
        load_screen(bad)
    pilot = (ROOT / "protocols" / "pilot.yaml").read_text()
    wide = tmp_path / "wide.yaml"
    wide.write_text(pilot.replace("max: 15", "max: 1000000000000", 1))
    with pytest.raises(ConfigError, match="at most 100 apart"):
        load_protocol(wide)
