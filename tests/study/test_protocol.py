from pathlib import Path

import pytest

from experiment.core.params import ConfigError
from experiment.study.protocol import load_protocol

ROOT = Path(__file__).resolve().parents[2]
VARGA = (ROOT / "protocols" / "varga2026.yaml").read_text()


def test_the_papers_study():
    p = load_protocol(ROOT / "protocols" / "varga2026.yaml")
    assert p.n_trials == 36 and [b.scenarios for b in p.blocks] == [
        ("crossing", "remaining"),
        ("delayed_crossing", "delayed_remaining"),
    ]
    assert "Keep the button pressed" in p.scenarios["delayed_remaining"].instruction
    final = p.questionnaires["final"]
    assert [i.id for i in final.items] == ["q1", "q2", "general"] and final.items[0].options == ("red", "green", "blue")
    assert final.items[1].texts(p.colors)[1] == (
        "green",
        "Can you imagine a green vehicle with this decision-making operating in real traffic?",
    )
    assert p.answer_table[1] == (1, 3, "very little") and len(p.sha256) == 64
    assert load_protocol(ROOT / "protocols" / "pilot.yaml").n_trials == 6


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            "repetitions: 3  # per",
            "repetitions: many  # per",
            r":\d+: blocks\[0\]\.repetitions: 'many' is not allowed; "
            r"expected an integer in \[1, 20\]",
        ),
        (
            "  rbdm: {parameter_file: parameters.yaml}",
            "  rbdm: {parameter_file: parameters.yaml}\n  mpc: {}",
            r":\d+: algorithms\.mpc: unknown algorithm; allowed: iampdm, rbdm, nia",
        ),
        (
            "type: choice",
            "type: slider",
            r":\d+: questionnaires\.final\.items\[0\]\.type: 'slider' is not allowed; "
            r"allowed: scale, choice, text",
        ),
        (
            "timing: {rate: 90,",
            "timing: {rate: 90, jitter: 1,",
            r":\d+: timing\.jitter: unknown key 'jitter'; allowed keys:",
        ),
        (
            "on_recovery: resume}",
            "on_recovery: panic}",
            r"timing\.on_recovery: 'panic' is not allowed; "
            r"expected one of resume, hold, abort",
        ),
        (
            "scenarios: [crossing, remaining]",
            "scenarios: [crossing, jaywalking]",
            r"blocks\[0\]\.scenarios: .* expected distinct names of: crossing, remaining",
        ),
        ("seed: 2026", "seed: -3", r":\d+: seed: -3 is not allowed"),
        (
            "How safe did you feel with the {color} vehicle?",
            "How safe did you feel?",
            r"items\[1\]\.text: a per_color item must say \{color\}",
        ),
        ("geometry: {}", "geometry: {lane_width: wide}", r":\d+: geometry\.lane_width: 'wide' is not allowed"),
    ],
)
def test_malformed_protocols_name_file_line_key_and_allowed_values(tmp_path, old, new, message):
    assert old in VARGA
    f = tmp_path / "study.yaml"
    f.write_text(VARGA.replace(old, new, 1))
    (tmp_path / "parameters.yaml").write_text((ROOT / "protocols" / "parameters.yaml").read_text())
    with pytest.raises(ConfigError, match=message) as e:
        load_protocol(f)
    assert str(f) in str(e.value)


def test_an_unknown_key_in_a_block_is_named_with_its_line_and_the_keys_allowed(tmp_path):
    f = tmp_path / "study.yaml"
    f.write_text(VARGA.replace("    repetitions: 3  # per", "    repeats: 3  # per", 1))  # a typo
    (tmp_path / "parameters.yaml").write_text((ROOT / "protocols" / "parameters.yaml").read_text())
    line = VARGA[: VARGA.index("    repetitions: 3  # per")].count("\n") + 1
    with pytest.raises(ConfigError) as e:
        load_protocol(f)
    assert str(e.value) == (
        f"{f}:{line}: blocks[0].repeats: unknown key 'repeats'; allowed keys: scenarios, repetitions, questionnaire"
    )
    first = VARGA[VARGA.index("  - scenarios: [crossing") : VARGA.index("  - scenarios: [delayed")]
    f.write_text(VARGA.replace(first, "  - crossing\n", 1))
    with pytest.raises(
        ConfigError, match=rf":{line - 1}: blocks\[0\]: allowed keys: scenarios, repetitions, questionnaire$"
    ):
        load_protocol(f)  # a block that is no mapping at all


def test_yaml_syntax_errors_give_the_line(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("study: x\nblocks: [\n")
    with pytest.raises(ConfigError, match=rf"{f}:\d+: not valid YAML"):
        load_protocol(f)


def test_a_changed_parameter_file_changes_the_hash(tmp_path):
    (tmp_path / "parameters.yaml").write_text((ROOT / "protocols" / "parameters.yaml").read_text())
    (tmp_path / "s.yaml").write_text(VARGA)
    a = load_protocol(tmp_path / "s.yaml").sha256
    (tmp_path / "parameters.yaml").write_text("iampdm: {w_safe: 300}\nrbdm: {}\nnia: {}\n")
    assert load_protocol(tmp_path / "s.yaml").sha256 != a
