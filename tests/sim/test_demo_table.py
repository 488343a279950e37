"""The headless demo's table: the paper's four scenarios, or any protocol's by their scripts."""

import json

from tests.conftest import ROOT, run_main


def test_the_headless_demo_runs_a_protocols_own_conditions_by_their_scripts():
    args = ["demo", "--headless", "--runs", "1", "--algorithm", "rbdm", "--defaults-only", "--json"]
    rows = json.loads(run_main(*args, "--protocol", ROOT / "protocols" / "speed_distance.yaml").stdout)
    names = [r["scenario"] for r in rows]
    assert names == ["crossing-slow-far", "crossing-slow-near", "crossing-fast-far", "crossing-fast-near"]
    assert all(r["n"] == 1 and r["conflict_ticks"] == 0 for r in rows)
    fast, slow = (min(r["T_end"]["mean"] for r in rows if kind in r["scenario"]) for kind in ("fast", "slow"))
    assert fast < slow  # a car at 50 km/h is gone sooner: each condition's own speed was simulated
    paper = json.loads(run_main(*args).stdout)
    assert [r["scenario"] for r in paper] == ["crossing", "remaining", "delayed_crossing", "delayed_remaining"]


def test_a_scenario_the_demo_does_not_know_is_refused_with_what_is_allowed():
    out = run_main("demo", "--headless", "--runs", "1", "--scenario", "jaywalk", check=False)
    assert out.returncode == 2 and "--scenario jaywalk: allowed: crossing, remaining" in out.stderr
    out = run_main(
        "demo",
        "--headless",
        "--scenario",
        "crossing",
        "--protocol",
        ROOT / "protocols" / "speed_distance.yaml",
        check=False,
    )
    assert out.returncode == 2 and "allowed: crossing-slow-far, crossing-slow-near" in out.stderr
