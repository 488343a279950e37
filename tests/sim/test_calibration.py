"""calibrate-cohort: a cohort fitted to published results, reproducible, resumable, and a
wrong target named by file, line and key."""

import pytest
import yaml

from experiment.core.cohort import UNIFORM
from experiment.core.metrics import DST_READINGS
from experiment.core.params import ConfigError
from experiment.sim.calibration import Calibration, calibrate, format_calibration
from experiment.sim.cohort import load_cohort
from experiment.sim.target import agreement, load_target, loss
from tests.conftest import ROOT

PILOT = ROOT / "protocols" / "pilot.yaml"  # delayed_remaining: 3 objective trials per participant
TARGET = ROOT / "protocols" / "targets" / "varga2026.yaml"
ALGS = ("nia", "rbdm", "iampdm")


@pytest.fixture
def remaining_target(tmp_path):
    """The paper's target for the pilot's one objective scenario."""
    data = yaml.safe_load(TARGET.read_text())
    del data["objective"]["delayed_crossing"]
    (tmp_path / "target.yaml").write_text(yaml.safe_dump(data))
    return tmp_path / "target.yaml"


def test_the_papers_target_is_its_tables():
    target = load_target(TARGET)
    t = target.objective
    assert target.name == "varga2026" and len(t) == 18 and t["delayed_crossing", "nia", "T_end"] == (28.49, 3.47)
    assert t["delayed_remaining", "iampdm", "TTC_avg"] == (7.59, 0.10)
    assert target.final == {
        "q1": {"nia": 5, "rbdm": 14, "iampdm": 5},
        "q2": {"nia": (7.04, 3.629), "rbdm": (11.04, 3.665), "iampdm": (10.0, 2.69)},
    }
    assert target.people.age.moments() == (47.48, 16.87) and target.people.share_female == 0.5


@pytest.fixture
def remaining_pilot(tmp_path):
    """The pilot with its objective scenario only: its whole sessions (for the answers) are its objective trials."""
    text = PILOT.read_text()
    assert "  - scenarios: [crossing, delayed_remaining]\n" in text
    (tmp_path / "pilot.yaml").write_text(text.replace("[crossing, delayed_remaining]", "[delayed_remaining]"))
    return tmp_path / "pilot.yaml"


def test_the_same_seed_gives_the_same_cohort_and_a_rerun_continues_its_journal(
    tmp_path, remaining_target, remaining_pilot
):
    def run(out, budget=4):
        c = Calibration(remaining_pilot, remaining_target, tmp_path / out, 2, 2, budget, seed=3, workers=1, popsize=4)
        return calibrate(c), load_cohort(tmp_path / out)

    first, a = run("a.yaml")
    second, b = run("b.yaml")
    assert a == b and first["fitted"] == second["fitted"]  # the same seed: the same cohort, the same fit
    assert a.traits["walk_speed"].kind == "normal" and a.name == "fitted to varga2026"
    assert a.demographics is not None and a.demographics.age.moments() == (47.48, 16.87)  # the target's people
    assert a.answers != UNIFORM.answers and set(first["final"]["fitted"]) == {"q1", "q2"}  # the answers fitted too
    readings = first["dst_readings"]  # the DST sensitivity analysis, on the held-out participants
    assert set(readings) == set(DST_READINGS) and all(
        set(r) == {f"delayed_remaining/{a}" for a in ALGS} for r in readings.values()
    )
    assert readings["no_half"]["delayed_remaining/nia"][0] > readings["spec"]["delayed_remaining/nia"][0]
    agree = first["agreement"]["fitted"]  # issue 24's counts, on the held-out participants
    counted = [c for c in first["target"] if c.split("/")[2] in ("T_end", "TTC_avg")]
    near = [abs(first["fitted"][c][0] - first["target"][c][0]) <= first["target"][c][1] for c in counted]
    assert len(counted) == agree["cells"] == 6 and agree["means"] == sum(near) and agree["q2"] == 3
    rbdm = first["rbdm_readings"]  # RBDM's two readings on the fitted cohort's held-out participants
    assert list(rbdm) == ["spec", "paper"] and set(rbdm["spec"]["cells"]) == {
        f"delayed_remaining/{m}" for m in ("T_end", "TTC_avg", "DST_avg")
    }
    assert rbdm["spec"]["cells"]["delayed_remaining/T_end"] == first["fitted"]["delayed_remaining/rbdm/T_end"]
    assert rbdm["paper"]["cells"] != rbdm["spec"]["cells"] and set(rbdm["paper"]["pedestrian_first"]) == {
        "delayed_remaining"
    }
    shown = format_calibration(first).splitlines()  # what the command prints
    assert f"fitted: T_end and TTC_avg means within one target SD in {agree['means']} of 6," in "\n".join(shown)
    assert shown[0].split() == ["cell", "target", "uniform", "fitted"] and "DST_avg of the fitted cohort" in shown[-13]
    assert shown[-12].split() == ["cell", "target", *DST_READINGS] and shown[-11].startswith("delayed_remaining/iampdm")
    assert shown[-8].startswith("RBDM as each reading") and shown[-7].split() == ["cell", "target", "spec", "paper"]
    assert shown[-3].startswith("pedestrian first, delayed_remaining") and shown[-2].startswith(
        "loss on its rows (DST_avg, TTC_avg, T_end)"
    )
    provenance = yaml.safe_load((tmp_path / "a.yaml").read_text())["provenance"]
    assert provenance["training"] == {"seed": 3, "participants": 2} and provenance["evaluations"] == 4
    assert provenance["held_out"]["seed"] == 1003 and provenance["target"] == str(remaining_target)
    journal = tmp_path / "a.yaml.calibration.jsonl"
    recorded = journal.read_text().splitlines()
    again, _ = run("a.yaml", budget=8)  # its generation replayed, not evaluated; a second one after it
    assert again["evaluations"] == 8 and journal.read_text().splitlines()[:2] == recorded
    assert len(journal.read_text().splitlines()) == 3
    with pytest.raises(ConfigError, match="made with seed = 3, not 4"):
        calibrate(
            Calibration(remaining_pilot, remaining_target, tmp_path / "a.yaml", 2, 2, 4, seed=4, workers=1, popsize=4)
        )
    with pytest.raises(ConfigError, match=r"made with metrics = \['DST_avg', 'TTC_avg', 'T_end'\], not \['T_end'\]"):
        calibrate(
            Calibration(remaining_pilot, remaining_target, tmp_path / "a.yaml", 2, 2, 4, 3, 1, 4, metrics=("T_end",))
        )


def test_the_metrics_fitted_are_the_ones_the_loss_counts_and_every_one_is_reported(
    tmp_path, remaining_target, remaining_pilot
):
    c = Calibration(remaining_pilot, remaining_target, tmp_path / "t.yaml", 2, 2, 4, 3, 1, 4, metrics=("T_end",))
    r = calibrate(c)
    assert r["metrics"] == ["T_end"] and len(r["fitted"]) == 9  # every cell reported, T_end's 3 fitted
    cell = {k: (*v, 9) for k, v in load_target(remaining_target).objective.items() if k[2] == "T_end"}
    fit = {k: tuple(r["fitted"]["/".join(k)]) for k in cell}
    assert r["loss"]["fitted"] == pytest.approx(loss(fit, {k: v[:2] for k, v in cell.items()}))
    rbdm, key = r["rbdm_readings"]["spec"], ("delayed_remaining", "rbdm", "T_end")  # its loss: the fitted rows
    assert rbdm["loss"] == pytest.approx(loss({key: rbdm["cells"]["delayed_remaining/T_end"]}, {key: cell[key][:2]}))
    provenance = yaml.safe_load((tmp_path / "t.yaml").read_text())["provenance"]
    assert provenance["metrics"] == ["T_end"]
    with pytest.raises(ConfigError, match=r"--metrics: speed is not in .*; it has \['DST_avg', 'TTC_avg', 'T_end'\]"):
        calibrate(Calibration(remaining_pilot, remaining_target, tmp_path / "u.yaml", 2, 2, 4, metrics=("speed",)))


@pytest.mark.parametrize(
    "edit,says",
    [
        (lambda d: d["objective"]["delayed_remaining"]["nia"].update(T_mean=[1, 2]), "nia.T_mean: unknown key"),
        (lambda d: d["objective"]["delayed_remaining"]["nia"].update(T_end=[1, 0]), "expected [mean, sd] with sd > 0"),
        (lambda d: d["objective"].update(jaywalk={}), "objective.jaywalk: unknown key"),
        (lambda d: d["final"]["q1"].update(nia=-1), "final.q1.nia: -1 is not allowed; expected a count"),
        (lambda d: d["final"]["q2"].update(car=[1, 2]), "final.q2.car: unknown key 'car'"),
        (lambda d: d["demographics"].update(age=[40]), "demographics.age: [40] is not allowed"),
    ],
)
def test_a_wrong_target_names_file_line_and_key(tmp_path, edit, says):
    data = yaml.safe_load(TARGET.read_text())
    edit(data)
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as e:
        load_target(tmp_path / "t.yaml")
    assert str(e.value).startswith(f"{tmp_path / 't.yaml'}:") and says in str(e.value), str(e.value)


def test_a_target_scenario_the_protocol_lacks_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="delayed_crossing is not in"):
        calibrate(Calibration(PILOT, TARGET, tmp_path / "c.yaml", 2, 2, 2, workers=1))


def test_the_120_m_reading_is_the_papers_protocol_but_for_the_vehicles_start():
    """protocols/varga2026_120m.yaml (the study as its data read it) cannot drift from the study."""
    study, reading = (
        yaml.safe_load((ROOT / "protocols" / f).read_text()) for f in ("varga2026.yaml", "varga2026_120m.yaml")
    )
    assert reading.pop("geometry") == {"veh_start": 120.0} and study.pop("geometry") == {}
    assert reading.pop("study") == "varga2026-120m" and study.pop("study") == "varga2026"
    assert reading == study


def test_the_agreement_counts_means_within_one_sd_sds_within_a_factor_of_2_and_q2_within_15_points():
    target = {("s", "nia", "T_end"): (20.0, 4.0), ("s", "nia", "TTC_avg"): (8.0, 1.0), ("s", "nia", "DST_avg"): (2, 1)}
    fit = {
        ("s", "nia", "T_end"): (24.0, 8.0, 9),
        ("s", "nia", "TTC_avg"): (9.5, 0.4, 9),
        ("s", "nia", "DST_avg"): (2, 1, 9),
    }
    final = {"q2": {"nia": (7.0, 3.0), "rbdm": (11.0, 3.0)}}
    said = {"q2": {"nia": (8.5, 2.0, 24), "rbdm": (9.4, 2.0, 24)}}
    assert agreement(fit, target, said, final) == {"cells": 2, "means": 1, "sds": 1, "q2": 2, "q2_means": 1}
    assert agreement(fit, target) == {"cells": 2, "means": 1, "sds": 1}  # DST_avg is not counted
