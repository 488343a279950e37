"""The tuning loop (SPEC §9): J_glob, θ's search box, the optimisers, the journal, the output file."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import yaml

from experiment.core.algorithms import PARAMS, parameters
from experiment.core.params import ConfigError
from experiment.sim.jglob import evaluate, j_glob
from experiment.sim.search import SPACE, ParticleSwarm, space
from experiment.sim.tuning import Tuning, tune
from experiment.study.protocol import load_parameter_file, load_protocol
from tests.conftest import ROOT

RATE = 10.0  # [Hz] a coarse grid keeps the hand computation short


def test_j_glob_integrates_each_term_over_t0_to_t_end():
    t = np.arange(0, 3.0, 1 / RATE)  # 30 ticks; T_end = 2.0 s, so 21 of them count
    x, v, a, y = 10 - t, np.full_like(t, 1.0), np.full_like(t, -2.0), np.full_like(t, 3.0)
    time_ = j_glob(t, x, v, a, y, 2.0, (1, 0, 0, 0), RATE)
    assert time_["J"] == pytest.approx(sum(t[:21]) / RATE)  # ∫ t dt ≈ T²/2 = 2
    assert j_glob(t, x, v, a, y, 2.0, (0, 1, 0, 0), RATE)["J"] == pytest.approx(4.0 * 21 / RATE)
    d_min = math.hypot(8.0, 3.0)  # closest at T_end: x = 8 m, y = 3 m
    assert j_glob(t, x, v, a, y, 2.0, (0, 0, 1, 0), RATE)["J"] == pytest.approx(-d_min * 2.0)
    ttc = x[:21] / 1.0 - 3.0 / 1.4  # eq. (2)
    assert j_glob(t, x, v, a, y, 2.0, (0, 0, 0, 1), RATE)["J"] == pytest.approx(np.sum(1 / ttc) / RATE)
    # without T_end (a deadlock) the whole trial counts
    assert j_glob(t, x, v, a, y, math.nan, (0, 1, 0, 0), RATE)["J"] == pytest.approx(4.0 * 30 / RATE)


def test_a_trial_reports_j_glob_the_metrics_and_safety():
    r = evaluate("rbdm", dataclasses.asdict(parameters("rbdm")), "crossing", 3, (1, 1, 1, 10))
    assert set(r) >= {"J", "time", "accel", "distance", "ttc", "T_end", "TTC_avg", "DST_avg", "conflict_ticks"}
    assert (
        r["conflict_ticks"] == 0
        and not r["unresolved"]
        and r["J"] == pytest.approx(r["time"] + r["accel"] - r["distance"] + 10 * r["ttc"])
    )


def test_every_search_box_lies_inside_the_parameter_definitions():
    for algorithm, box in SPACE.items():
        fields = {f.name: f.metadata for f in dataclasses.fields(PARAMS[algorithm])}
        for key, (lo, hi, _) in box.items():
            m = fields[key]
            assert (m["lo"] is None or m["lo"] <= lo) and lo < hi and (m["hi"] is None or hi <= m["hi"]), key
        sp = space(algorithm)
        start = sp.decode(sp.encode(dataclasses.asdict(parameters(algorithm))))
        assert start == {k: v for k, v in dataclasses.asdict(parameters(algorithm)).items() if k in box}


def test_a_range_outside_the_definition_is_refused_with_what_is_allowed():
    with pytest.raises(ConfigError, match=r"i_th: \[0.2, 1.5\] is not allowed; expected LO < HI inside \[0.0, 1.0\]"):
        space("rbdm", {"i_th": "0.2:1.5"})
    with pytest.raises(ConfigError, match="not tuned for rbdm"):
        space("rbdm", {"w_safe": "1:2"})
    assert space("rbdm", {"i_th": "0.3:0.7"}).decode(np.zeros(6))["i_th"] == 0.3


def test_particle_swarm_minimises_a_bowl():
    pso = ParticleSwarm(np.full(3, 0.9), 12, seed=1)
    for _ in range(40):
        xs = [pso.ask() for _ in range(pso.population_size)]
        pso.tell([(x, float(np.sum((x - 0.3) ** 2))) for x in xs])
    assert np.allclose(pso.mean, 0.3, atol=0.02)


SMALL = {"scenarios": ("crossing", "delayed_crossing"), "budget": 18, "people": 1, "held_out": 2, "workers": 2}


def test_tuning_writes_a_file_protocols_demo_and_bench_accept(tmp_path, cli):
    out = tmp_path / "rbdm.yaml"
    args = ["tune", "--algorithm", "rbdm", "--k", "1,1,1,10", "--scenarios", "crossing,delayed_crossing"]
    args += ["--budget", "18", "--people", "1", "--held-out", "2", "--out", str(out), "--json"]
    r = json.loads(cli(*args).stdout)
    assert r["evaluations"] == 18 and r["after"]["all"]["conflicts"] == 0
    tuned = load_parameter_file(out, "rbdm")
    assert {k: getattr(tuned, k) for k in r["theta"]} == r["theta"]
    assert load_parameter_file(out, "iampdm") == parameters("iampdm")  # the others keep their start
    protocol = tmp_path / "study.yaml"
    text = (ROOT / "protocols" / "pilot.yaml").read_text().replace("rbdm: {}", f"rbdm: {{parameter_file: {out}}}")
    protocol.write_text(text)
    assert load_protocol(protocol).algorithms["rbdm"] == tuned
    assert (
        "rbdm"
        in cli(
            "demo", "--headless", "--runs", "1", "--algorithm", "rbdm", "--scenario", "crossing", "--params", out
        ).stdout
    )
    assert "median" in cli("bench", "loop", "--algorithm", "rbdm", "--ticks", "500", "--params", out).stdout
    header = out.read_text().splitlines()[:3]
    assert header[0].startswith("# rbdm tuned by `experiment tune`") and "held-out" in header[2]


def test_an_interrupted_tuning_resumes_from_its_journal_to_the_same_result(tmp_path):
    whole = tune(Tuning("rbdm", (1, 1, 1, 10), tmp_path / "a.yaml", **SMALL))
    journal = tmp_path / "a.yaml.tuning.jsonl"
    lines = journal.read_text().splitlines()
    assert len(lines) == 1 + whole["generations"]
    (tmp_path / "b.yaml.tuning.jsonl").write_text("\n".join(lines[:2]) + "\n")  # stopped after one generation
    resumed = tune(Tuning("rbdm", (1, 1, 1, 10), tmp_path / "b.yaml", **SMALL))
    assert resumed["theta"] == whole["theta"] and resumed["after"] == whole["after"]
    assert (tmp_path / "b.yaml.tuning.jsonl").read_text().splitlines()[1:] == lines[1:]
    with pytest.raises(ConfigError, match=r"checkpoint was made with k = \[1, 1, 1, 10\]"):
        tune(Tuning("rbdm", (1, 1, 1, 5), tmp_path / "a.yaml", **SMALL))


def test_bad_k_and_scenarios_are_clear_errors(tmp_path, cli_inprocess):
    base = ["tune", "--algorithm", "nia", "--out", str(tmp_path / "x.yaml")]
    r = cli_inprocess(*base, "--k", "1,2,3", check=False)
    assert r.returncode == 2 and "expected four numbers" in r.stderr and "Traceback" not in r.stderr
    r = cli_inprocess(*base, "--k", "1,1,1,1", "--scenarios", "crossing,jaywalking", check=False)
    assert r.returncode == 2 and "allowed: crossing, remaining" in r.stderr
    r = cli_inprocess(*base, "--k", "1,1,1,1", "--range", "t_nia=9", check=False)
    assert r.returncode == 2 and "expected LO:HI" in r.stderr
    assert not (tmp_path / "x.yaml").exists()


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["rbdm", "iampdm"])
def test_tuning_from_the_defaults_lowers_j_glob_on_held_out_pedestrians_safely(algorithm, tmp_path):
    r = tune(Tuning(algorithm, (1, 1, 1, 10), tmp_path / "t.yaml", budget=60, people=1, held_out=10, seed=0))
    print(f"\n{algorithm}: J_glob {r['before']['all']['J']:.1f} -> {r['after']['all']['J']:.1f}, {r['seconds']:.0f} s")
    assert r["after"]["all"]["J"] < r["before"]["all"]["J"]
    assert r["after"]["all"]["conflicts"] == 0 and r["chosen"] != "start"
    tuned = yaml.safe_load((tmp_path / "t.yaml").read_text())[algorithm]
    for seed in range(40):  # and the tuned set never shares the collision zone in closed loop
        for scenario in ("crossing", "remaining", "delayed_crossing", "delayed_remaining"):
            assert evaluate(algorithm, tuned, scenario, 10_000 + seed, (1, 1, 1, 10))["conflict_ticks"] == 0
