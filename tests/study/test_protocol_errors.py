"""Every error in a protocol (or its parameter file) starts ``FILE:LINE: full.key.path: ``: for
each section of the paper's study, a wrong key and a wrong value, at the line they are on."""

import re
from pathlib import Path

import pytest

from experiment.core.params import ConfigError
from experiment.study.protocol import load_protocol

ROOT = Path(__file__).resolve().parents[2]
VARGA = (ROOT / "protocols" / "varga2026.yaml").read_text()
PARAMETERS = (ROOT / "protocols" / "parameters.yaml").read_text()
CROSSING = VARGA[VARGA.index("  crossing:\n") : VARGA.index("  remaining:\n")]  # its folded instruction

# (section, file changed, old text, new text, the key path named, the text on the line named)
CASES = [
    ("study", "study", "study: varga2026", "stduy: varga2026", "stduy", "stduy"),
    ("study", "study", "study: varga2026", "study: ''", "study", "study"),
    ("title", "study", "title: Interaction", "titel: Interaction", "titel", "titel"),
    (
        "title",
        "study",
        "title: Interaction-aware decision-making at an unsignalised crossing",
        "title: [a]",
        "title",
        "title",
    ),
    ("seed", "study", "seed: 2026 ", "seeds: 2026 ", "seeds", "seeds"),
    ("seed", "study", "seed: 2026 ", "seed: -1 ", "seed", "seed"),
    ("rig", "study", "rig: lab", "rigs: lab", "rigs", "rigs"),
    ("rig", "study", "rig: lab", "rig: lab/2", "rig", "rig"),
    ("colors", "study", "colors: [red,", "colours: [red,", "colours", "colours"),
    ("colors", "study", "colors: [red,", "colors: [pink,", "colors", "colors"),
    ("algorithms", "study", "  iampdm: {parameter_file:", "  mpc: {parameter_file:", "algorithms.mpc", "mpc"),
    (
        "algorithms",
        "study",
        "iampdm: {parameter_file:",
        "iampdm: {parameters_file:",
        "algorithms.iampdm.parameters_file",
        "parameters_file",
    ),
    (
        "algorithms",
        "study",
        "rbdm: {parameter_file: parameters.yaml}",
        "rbdm: {parameter_file: none.yaml}",
        "algorithms.rbdm.parameter_file",
        "none.yaml",
    ),
    (
        "algorithms",
        "study",
        "nia: {parameter_file: parameters.yaml}",
        "nia: {parameters: {tau: 6}}",
        "algorithms.nia.parameters.tau",
        "tau",
    ),
    (
        "algorithms",
        "study",
        "nia: {parameter_file: parameters.yaml}",
        "nia: {parameters: {tau_nia: 99}}",
        "algorithms.nia.parameters.tau_nia",
        "tau_nia",
    ),
    ("parameter file", "parameters", "  w_safe: 100.0", "  w_saf: 100.0", "iampdm.w_saf", "w_saf"),
    ("parameter file", "parameters", "  tau_rb: 4.0", "  tau_rb: -4.0", "rbdm.tau_rb", "tau_rb"),
    ("parameter file", "parameters", "\nnia:\n", "\nnai:\n", "nai", "nai"),
    ("scenarios", "study", "  remaining:\n", "  2remaining:\n", "scenarios.2remaining", "2remaining"),  # a name
    (
        "scenarios",
        "study",
        "person: {intent: after}",
        "person: {intent: later}",
        "scenarios.remaining.person.intent",
        "intent",
    ),
    (
        "scenarios",
        "study",
        "person: {intent: after}",
        "person: {intent: after, aproach: 50}",
        "scenarios.remaining.person.aproach",
        "aproach",
    ),
    (
        "scenarios",
        "study",
        "change_to: before, change_when: time, approach: [60, 78]}",
        "change_to: before, change_when: time, approach: [78, 60]}",
        "scenarios.delayed_crossing.person.approach",
        "approach",
    ),
    (
        "scenarios",
        "study",
        "person: {intent: after}",
        "person: {intent: after, change_to: before, change_when: distance}",
        "scenarios.remaining.person.change_at",
        "person",
    ),
    (
        "scenarios",
        "study",
        "person: {intent: after}",
        "person: {intent: after}\n    vehicle: {speed: 99}",
        "scenarios.remaining.vehicle.speed",
        "speed",
    ),
    (
        "scenarios",
        "study",
        "person: {intent: after}",
        "person: {intent: after}\n    geometry: {lane_widht: 3}",
        "scenarios.remaining.geometry.lane_widht",
        "lane_widht",
    ),
    (
        "scenarios",
        "study",
        "  remaining:\n    person: {intent: after}\n    instruction:",
        "  remaining:\n    person: {intent: after}\n    instructions:",
        "scenarios.remaining.instructions",
        "instructions",
    ),
    (
        "scenarios",
        "study",
        CROSSING,
        "  crossing: {instruction: ''}\n",
        "scenarios.crossing.instruction",
        "instruction",
    ),
    (
        "factors",
        "study",
        "blocks:  ",
        "factors:\n  light:\n    assign: sometimes\n    levels: {a: {}, b: {}}\nblocks:  ",
        "factors.light.assign",
        "assign",
    ),
    (
        "factors",
        "study",
        "blocks:  ",
        "factors:\n  light:\n    levels: {a: {ehmi: true}, b: {lights: 2}}\nblocks:  ",
        "factors.light.levels.b.lights",
        "levels",
    ),
    ("blocks", "study", "    repetitions: 3  # per", "    repeats: 3  # per", "blocks[0].repeats", "repeats"),
    ("blocks", "study", "    repetitions: 3\n", "    repetitions: 30\n", "blocks[1].repetitions", "repetitions: 30"),
    (
        "blocks",
        "study",
        "scenarios: [delayed_crossing,",
        "scenarios: [late_crossing,",
        "blocks[1].scenarios",
        "late_crossing",
    ),
    (
        "blocks",
        "study",
        "    questionnaire: intermediate\n",
        "    questionnaire: midway\n",
        "blocks[0].questionnaire",
        "midway",
    ),
    (  # a required key left out: named at the line of the block that lacks it
        "blocks",
        "study",
        "  - scenarios: [crossing, remaining]\n    repetitions: 3  # per",
        "  - repetitions: 3  # per",
        "blocks[0].scenarios",
        "repetitions",
    ),
    (
        "final_questionnaire",
        "study",
        "final_questionnaire: final",
        "final_questionaire: final",
        "final_questionaire",
        "final_questionaire",
    ),
    (
        "final_questionnaire",
        "study",
        "final_questionnaire: final",
        "final_questionnaire: last",
        "final_questionnaire",
        "last",
    ),
    (
        "questionnaires",
        "study",
        "    title: Intermediate",
        "    titel: Intermediate",
        "questionnaires.intermediate.titel",
        "titel",
    ),
    (
        "questionnaires",
        "study",
        "    title: Final questions\n    items:",
        "    title: Final questions\n    item:",
        "questionnaires.final.item",
        "item:",
    ),
    (
        "questionnaires",
        "study",
        "{id: q1, type: choice,",
        "{id: q1, kind: choice,",
        "questionnaires.final.items[0].kind",
        "kind",
    ),
    (
        "questionnaires",
        "study",
        "{id: q1, type: choice,",
        "{id: q1, type: slider,",
        "questionnaires.final.items[0].type",
        "slider",
    ),
    (
        "questionnaires",
        "study",
        "{id: safe, type: scale, per_color: true, min: 0,",
        "{id: safe, type: scale, per_color: true, min: 20,",
        "questionnaires.intermediate.items[1].min",
        "min: 20",
    ),
    (
        "questionnaires",
        "study",
        "{id: q2, type: scale,",
        "{id: q1, type: scale,",
        "questionnaires.final.items[1].id",
        "id: q1, type: scale",
    ),
    (
        "answer_table",
        "study",
        "{from: 1, to: 3, label: very little}",
        "{from: 1, to: 3, lable: very little}",
        "answer_table[1].lable",
        "lable",
    ),
    (
        "answer_table",
        "study",
        "{from: 4, to: 6, label: little}",
        "{from: 4, to: six, label: little}",
        "answer_table[2].to",
        "six",
    ),
    (
        "answer_table",
        "study",
        "{from: 7, to: 9, label: medium}",
        "{from: 9, to: 7, label: medium}",
        "answer_table[3].to",
        "to: 7",
    ),
    (
        "answer_table",
        "study",
        "{from: 10, to: 12, label: strong}",
        "{from: 10, to: 12}",
        "answer_table[4].label",
        "{from: 10, to: 12}",
    ),
    ("ehmi", "study", "geometry: {}", "ehmi: maybe\ngeometry: {}", "ehmi", "ehmi"),
    ("geometry", "study", "geometry: {}", "geometry: {lane: 3.5}", "geometry.lane", "lane"),
    ("geometry", "study", "geometry: {}", "geometry: {lane_width: wide}", "geometry.lane_width", "lane_width"),
    ("calibration", "study", "calibration: {yaw: 0.0,", "calibration: {yaww: 0.0,", "calibration.yaww", "yaww"),
    ("calibration", "study", "calibration: {yaw: 0.0,", "calibration: {yaw: 9.0,", "calibration.yaw", "yaw"),
    ("timing", "study", "timing: {rate: 90,", "timing: {rate: 90, jitter: 1,", "timing.jitter", "jitter"),
    ("timing", "study", "on_recovery: resume}", "on_recovery: panic}", "timing.on_recovery", "on_recovery"),
    ("timing", "study", "timing: {rate: 90,", "timing: {rate: 5,", "timing.rate", "rate"),
]
SECTIONS = {c[0] for c in CASES}


def test_the_cases_cover_every_top_level_key_and_the_parameter_file():
    from experiment.core.params import declared
    from experiment.study.protocol import Protocol

    assert {f.name for f in declared(Protocol)} | {"parameter file"} == SECTIONS


@pytest.mark.parametrize("section, which, old, new, path, token", CASES, ids=[f"{c[0]}:{c[4]}" for c in CASES])
def test_an_error_starts_with_file_line_and_full_key_path(tmp_path, section, which, old, new, path, token):
    texts = {"study": VARGA, "parameters": PARAMETERS}
    assert texts[which].count(old) >= 1, old
    at = texts[which].index(old)
    texts[which] = texts[which][:at] + new + texts[which][at + len(old) :]
    files = {"study": tmp_path / "study.yaml", "parameters": tmp_path / "parameters.yaml"}
    for k, f in files.items():
        f.write_text(texts[k])
    line = texts[which][: at + new.index(token)].count("\n") + 1  # where the wrong key or value is
    with pytest.raises(ConfigError) as e:
        load_protocol(files["study"])
    assert re.match(rf"{re.escape(str(files[which]))}:{line}: {re.escape(path)}: ", str(e.value)), str(e.value)
