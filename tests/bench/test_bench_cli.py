import json
import os

import pytest

from experiment.sim.cohort import load_cohort


def test_bench_loop_json(cli):
    out = json.loads(cli("bench", "loop", "--algorithm", "rbdm", "--ticks", "2000", "--platoon", "6", "--json").stdout)
    assert set(out) == {
        "algorithm",
        "ticks",
        "load",
        "pedestrians",
        "decision_delay",
        "platoon",
        "without_platoon",
        "tick_ms",
        "cpu_ms",
        "own_ms",
        "stopped",
        "deadline_misses",
        "own_max_ms",
        "own_deadline_misses",
        "machine_pauses",
        "solver_failures",
        "fallbacks",
    }
    assert out["ticks"] == 2000 and set(out["tick_ms"]) == {"median", "p99", "max"}
    assert 0 < out["tick_ms"]["median"] <= out["tick_ms"]["p99"] <= out["tick_ms"]["max"]
    assert 0 < out["own_max_ms"] <= out["tick_ms"]["max"] and out["own_deadline_misses"] == 0
    assert (
        0 < out["cpu_ms"]["median"] <= out["tick_ms"]["median"] + 0.01 and out["load"] == out["decision_delay"] == 0
    )  # clocks: µs apart
    assert out["platoon"] == 6
    ref = out["without_platoon"]  # the same people's trials, on the same street, without the platoon
    assert set(ref) == {"tick_ms", "cpu_ms", "own_ms", "own_deadline_misses", "trials", "interacting_ticks"}
    assert 0 < ref["tick_ms"]["median"] <= ref["tick_ms"]["p99"] and ref["trials"] >= 1
    assert set(out["stopped"]) == {"by_kernel", "by_kernel_ms", "by_host", "by_host_ms"}


def test_the_platoon_bench_times_the_same_trials_with_and_without_the_platoon():
    """Both arms step the same people's inputs through the same states, tick for tick: the
    people are not shown the stream (watching it, they would wait for gaps: other trials)."""
    from experiment.bench.loop import bench_loop

    r = bench_loop("rbdm", 3000, platoon_of=6)
    ref = r["without_platoon"]
    assert r["trials"] == ref["trials"] >= 3 and r["interacting_ticks"] == ref["interacting_ticks"] > 1000


def test_bench_loop_under_load_keeps_its_deadlines_and_reports_its_threads_cpu_time(cli):
    """With one busy process per core at normal priority, the benchmark still runs at real-time
    priority: no deadline of its own is missed, and a tick's CPU time (the loop thread's) is
    never more than its wall time (a process-wide clock would count the spinners' too)."""
    out = json.loads(cli("bench", "loop", "--algorithm", "nia", "--ticks", "3000", "--load", "--json").stdout)
    assert out["load"] == (os.cpu_count() or 1) and out["own_deadline_misses"] == 0
    assert out["cpu_ms"]["max"] <= out["tick_ms"]["max"] + 0.01


def test_bench_loop_iampdm_text(cli):
    out = cli("bench", "loop", "--algorithm", "iampdm", "--ticks", "450").stdout
    assert "median" in out and "p99" in out and "inside an interaction" in out and "without them" not in out


def test_demo_prints_the_table_with_the_papers_forms(cli_inprocess):
    out = cli_inprocess("demo", "--headless", "--runs", "1", "--algorithm", "rbdm", "--scenario", "crossing").stdout
    assert "crossing" in out and "rbdm " in out and "T_end" in out
    assert "rbdm/paper" in out and "(rules: paper)" in out  # the paper's prose, read literally, beside SPEC's
    table = json.loads(
        cli_inprocess(
            "demo", "--headless", "--runs", "1", "--algorithm", "iampdm", "--scenario", "crossing", "--json"
        ).stdout
    )
    assert [(e["algorithm"], e["form"]) for e in table] == [("iampdm", ""), ("iampdm", "paper")]
    only = cli_inprocess(
        "demo", "--headless", "--runs", "1", "--algorithm", "nia", "--scenario", "crossing", "--defaults-only"
    ).stdout
    assert "nia" in only and "/paper" not in only


def test_the_live_demo_refuses_the_tables_options(cli_inprocess):
    r = cli_inprocess("demo", "--runs", "1", check=False)
    assert r.returncode == 2 and "--runs is an option of --headless" in r.stderr and "Traceback" not in r.stderr
    r = cli_inprocess("demo", "--cohort", "protocols/cohorts/uniform.yaml", check=False)
    assert r.returncode == 2 and "--cohort is an option of --headless" in r.stderr


def test_the_demos_table_draws_its_people_from_a_cohort(cli_inprocess, tmp_path):
    """--cohort FILE: the table's people are the cohort's (as the demo's own code draws them), not the uniform ones."""
    from experiment.core.cohort import Spread
    from experiment.sim.demo import simulate_one

    (tmp_path / "slow.yaml").write_text("cohort: slow\ntraits:\n  walk_speed: {normal: [0.6, 0.0]}\n")
    args = ("demo", "--headless", "--runs", "1", "--algorithm", "rbdm", "--scenario", "crossing", "--json")
    uniform, slow = (
        json.loads(cli_inprocess(*args, *extra).stdout)[0]["T_end"]["mean"]
        for extra in ((), ("--cohort", str(tmp_path / "slow.yaml")))
    )
    cohort = load_cohort(tmp_path / "slow.yaml")
    assert cohort.traits["walk_speed"] == Spread("normal", 0.6, 0.0)
    assert slow == simulate_one("rbdm", "crossing", 0, cohort=cohort)["T_end"] != uniform


def test_bench_overrides_and_keeps_half_the_ticks_inside_interactions(cli_inprocess):
    from experiment.bench.loop import bench_loop

    r = bench_loop("nia", 3000)
    assert r["interacting_ticks"] >= r["ticks"] / 2
    bad = cli_inprocess(
        "bench", "loop", "--algorithm", "iampdm", "--ticks", "10", "--param", "solver=osqp", check=False
    )
    assert bad.returncode == 2 and "solver: 'osqp' is not allowed; expected one of fatrop, ipopt" in bad.stderr


@pytest.mark.realtime  # it asserts no deadline missed outside the machine's pauses
def test_bench_bus_json(cli):
    out = json.loads(cli("bench", "bus", "--seconds", "2", "--json").stdout)
    assert set(out) == {
        "latency_ms",
        "samples",
        "lost",
        "publisher_missed",
        "period_jitter_ms",
        "deadline_misses",
        "misses_outside_pauses",
        "machine_pauses",
        "stolen_ms",
    }
    assert out["misses_outside_pauses"] == 0 and out["deadline_misses"] >= 0
    assert out["samples"] == 180 and 0 <= out["lost"] < 180  # what was sent, and what never arrived
    assert 0 < out["latency_ms"]["median"] < 5.0 and out["period_jitter_ms"]["median"] < 1.0


def test_bench_loop_times_groups_of_pedestrians(cli):
    out = json.loads(
        cli("bench", "loop", "--algorithm", "nia", "--pedestrians", "3", "--ticks", "1500", "--json").stdout
    )
    assert out["pedestrians"] == 3 and out["ticks"] == 1500 and out["solver_failures"] == 0
    bad = cli("bench", "loop", "--algorithm", "nia", "--pedestrians", "5", check=False)
    assert bad.returncode == 2 and "--pedestrians: invalid choice: 5" in bad.stderr and "Traceback" not in bad.stderr
