"""`experiment demo`, the main job, with a headless Chromium on both pages: the whole pilot
session runs, the loop misses no deadline, and nothing the participant's page receives
names an algorithm, a decision status or a parameter."""

import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from experiment.core.algorithms import PARAMS
from experiment.wire import bus
from tests.conftest import own_misses, short_pilot

from .conftest import capture, decode_frame, shot, strings, wait_for

ROOT = Path(__file__).resolve().parents[2]
ALGORITHMS = ("iampdm", "rbdm", "nia")
STATUS = re.compile(r"^(mpc|fallback|rule|nia|velocity_control|conflict|watchdog)", re.I)


def forbidden_words() -> set[str]:
    """What would tell a participant which algorithm drives: names, parameters, statuses. (The
    parameters' short generic names — c, dt, tol, solver — are left out: they are words of
    any page; the algorithms' own ones, like w_safe or tau_rb, are not.)"""
    words = set(ALGORITHMS) | {a.upper() for a in ALGORITHMS}
    for params in PARAMS.values():
        words |= {f for f in params.__dataclass_fields__ if "_" in f}
    return words


@pytest.mark.parametrize(
    "scenarios,trials,strict",
    [
        # one scenario: three 45 m trials and both questionnaires, in the default run beside other tests
        # (it holds no deadline, so it needs no quiet machine); blind, and every miss reported
        ("[crossing]", 3, False),
        # the whole pilot session, and issue #9's "rendering never costs the loop a deadline" (of its own:
        # 9 of 9 runs since the nodes keep idle CPUs polling; about one in seven missed one before)
        pytest.param("[crossing, delayed_remaining]", 6, True, marks=[pytest.mark.slow, pytest.mark.realtime]),
    ],
)
def test_the_demo_in_a_browser_is_blind_and_counts_the_loops_misses(
    browser, tmp_path, request, scenarios, trials, strict
):
    witness = request.getfixturevalue("witness") if strict else None  # strict: the machine to itself
    pport, mport = bus.free_port(), bus.free_port()
    pilot = (ROOT / "protocols" / "pilot.yaml").read_text() if strict else short_pilot()  # 45 m trials: 9 s, not 14 s
    (tmp_path / "demo.yaml").write_text(
        pilot.replace("scenarios: [crossing, delayed_remaining]", f"scenarios: {scenarios}")
    )
    demo = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "experiment",
            "demo",
            "--json",
            "--protocol",
            str(tmp_path / "demo.yaml"),
            "--data",
            str(tmp_path / "data"),
            "--participant-port",
            str(pport),
            "--monitor-port",
            str(mport),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    said: list[str] = []  # the demo's words, as they come: the pages' addresses carry their tokens
    reader = threading.Thread(target=lambda: said.extend(iter(demo.stderr.readline, "")), daemon=True)
    reader.start()
    try:
        participant = browser.new_page()
        frames = capture(participant)
        monitor = browser.new_page()
        monitor.set_viewport_size({"width": 1280, "height": 720})
        urls = wait_for(lambda: _addresses(said), timeout=120, what="both pages' addresses")
        assert urls["participant's view"].startswith(f"http://127.0.0.1:{pport}/")
        participant.goto(urls["participant's view"])
        monitor.goto(urls["experimenter's monitor"])
        participant.get_by_text("Next: trial").first.wait_for(timeout=60000)
        shot(participant, "demo-instruction")
        monitor.get_by_text(re.compile(r"\d s · running")).first.wait_for(timeout=60000)
        time.sleep(6)
        shot(participant, "demo-participant")
        shot(monitor, "demo-monitor")
        participant.get_by_text("How safe did you feel").first.wait_for(timeout=300000)
        shot(participant, "demo-questionnaire")
        out = demo.stdout.read()
        demo.wait(timeout=300)
        reader.join(10)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 0, f"exit {demo.returncode}: " + "".join(said)[-2000:]
    result = json.loads(out.strip().splitlines()[-1])
    assert result["trials"] == trials and result["participant_url"] == urls["participant's view"]
    # Rendering must cost the loop no deadline; only a pause of the whole machine may.
    print(f"deadline misses {result['deadline_misses']}; slowest {result['slowest_ticks'][:3]}")
    assert len(result["miss_windows"]) <= result["deadline_misses"]  # each miss reported with its window
    if strict:
        assert own_misses(result, witness) == [], f"{result}, machine pauses {witness.pauses()}"
    assert Path(result["data"]).is_dir()
    # blinding: every text in every frame the participant's page received
    forbidden = forbidden_words()
    texts = [t for f in frames if f for m in decode_frame(f) for t in strings(m)]
    assert len(frames) > 500 and any("How safe did you feel" in t for t in texts)
    leaks = {t for t in texts for w in re.findall(r"[A-Za-z_]+", t) if w in forbidden or STATUS.match(w)}
    assert not leaks, sorted(leaks)[:10]


def _addresses(said: list[str]) -> dict[str, str]:
    found = {}
    for line in list(said):
        for label in ("participant's view", "experimenter's monitor"):
            if line.strip().startswith(label) and "http://" in line:
                found[label] = line.split()[-1]
    return found if len(found) == 2 else {}


@pytest.mark.parametrize("flag", ["--participant-port", "--monitor-port"])
def test_the_demo_refuses_a_bad_port_plainly(cli, flag):
    r = cli("demo", flag, "http", check=False)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "is not allowed; expected a TCP port" in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("example,trials", [("speed_distance", 6), ("gap_acceptance", 3)])
def test_an_example_studys_demo_runs_on_both_pages_and_draws_its_street(browser, tmp_path, example, trials):
    """`experiment demo --protocol protocols/<example>.yaml`, its factors left out (the
    scenario as written; the paper's study is the default test's, as its 6-trial pilot): the
    session runs on both pages; the gap-acceptance study's stream is drawn on the far lane."""
    from .test_participant_page import yellow_pixels

    text = (ROOT / "protocols" / f"{example}.yaml").read_text()
    factors = text[text.index("\nfactors:") : text.index("\nscenarios:")]  # the key, not a comment's word
    (tmp_path / "example.yaml").write_text(text.replace(factors, ""))
    pport, mport = bus.free_port(), bus.free_port()
    args = ["demo", "--json", "--protocol", str(tmp_path / "example.yaml"), "--data", str(tmp_path / "data")]
    args += ["--participant-port", str(pport), "--monitor-port", str(mport)]
    demo = subprocess.Popen([sys.executable, "-m", "experiment", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    said: list[str] = []
    threading.Thread(target=lambda: said.extend(iter(demo.stderr.readline, "")), daemon=True).start()
    try:
        participant, monitor = browser.new_page(), browser.new_page()
        monitor.set_viewport_size({"width": 1280, "height": 720})
        urls = wait_for(lambda: _addresses(said), timeout=120, what="both pages' addresses")
        participant.goto(urls["participant's view"])
        monitor.goto(urls["experimenter's monitor"])

        def trial_time() -> float | None:  # the running trial's, as the monitor shows it
            m = re.search(r"([\d.]+) s · running", monitor.evaluate("document.body.innerText"))
            return float(m.group(1)) if m else None

        # the stream's first car (yellow) passed the crossing at 1.8 s and drives away: 18-60 m ahead at 4-9 s
        wait_for(lambda: (trial_time() or 0.0) >= 4.0, timeout=120, what="4 s into the first trial")
        seen = shot(participant, f"demo-{example}-participant")
        shot_at = trial_time() or 99.0  # a shot of two busy pages takes up to seconds
        shot(monitor, f"demo-{example}-monitor")
        participant.get_by_text("How safe did you feel").first.wait_for(timeout=400000)
        out = demo.stdout.read()
        demo.wait(timeout=300)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 0, "".join(said)[-2000:]
    assert json.loads(out.strip().splitlines()[-1])["trials"] == trials
    if example == "gap_acceptance":
        assert yellow_pixels(seen) > 50, (yellow_pixels(seen), shot_at)  # the stream's first car, on the far lane
    else:
        assert yellow_pixels(seen) < 20, yellow_pixels(seen)  # no road user where the protocol has none
