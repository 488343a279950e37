"""A rehearsal with the views: ``run --rehearse`` starts the participant's page and the
monitor itself, prints each address once it answers, and a whole session's questionnaires
are answered on the participant's page in a browser, as a person would."""

import re
import threading
import time
import urllib.request
from pathlib import Path

import pytest

from experiment.study.protocol import load_protocol
from experiment.study.registry import create_participant
from experiment.study.store import open_participant
from experiment.wire import bus
from tests.conftest import ROOT, Running, tiny_protocol

# (expected text, the button to press): a value the simulated participant, who waits a
# minute per answer here, is unlikely to give for all seven
CLICKS = [
    ("How safe did you feel with the red vehicle?", "7"),
    ("How safe did you feel with the green vehicle?", "9"),
    ("How safe did you feel with the blue vehicle?", "11"),
    ("Which vehicle behaved most appropriately?", "blue"),
    ("Can you imagine a red vehicle", "12"),
    ("Can you imagine a green vehicle", "5"),
    ("Can you imagine a blue vehicle", "8"),
]


def press_enter_at_each_prompt(run: Running, stop: threading.Event) -> None:
    """The experimenter: Enter after the trigger check and before each trial."""
    answered = 0
    while not stop.is_set() and run.p.poll() is None:
        text = run.text()
        asked = text.count("then press Enter >") + text.count("[Enter] start")
        if asked > answered:
            answered += 1
            run.type("")
        time.sleep(0.1)


def rehearse_with_the_browser(tmp_path, browser, protocol: Path, trials: int, timeout: float) -> None:
    create_participant(tmp_path, load_protocol(protocol), "R1")
    pport, mport = bus.free_port(), bus.free_port()
    run = Running(
        "run", "R1", "--inputs", "sim", "--rehearse", "--answer-delay", "60",
        "--participant-port", str(pport), "--monitor-port", str(mport), "--data", str(tmp_path),
    )  # fmt: skip
    stop = threading.Event()
    threading.Thread(target=press_enter_at_each_prompt, args=(run, stop), daemon=True).start()
    try:
        run.wait_for("  experimenter's monitor  http", timeout=180)  # in the order the pages answer
        run.wait_for("  participant's view      http", timeout=180)
        urls = dict(re.findall(r"^  (participant's view|experimenter's monitor)\s+(http://\S+)$", run.text(), re.M))
        assert set(urls) == {"participant's view", "experimenter's monitor"}, run.text()
        for url in urls.values():  # each answers the moment it is printed
            assert urllib.request.urlopen(url, timeout=2).status == 200
        page = browser.new_page()
        page.goto(urls["participant's view"])
        for expect, label in CLICKS:
            page.get_by_text(expect).first.wait_for(timeout=timeout * 1000)
            page.get_by_role("button", name=label, exact=True).click()
        page.get_by_text("The session is complete.").wait_for(timeout=30000)
        assert run.p.wait(60) == 0, run.text()
    finally:
        stop.set()
        if run.p.poll() is None:
            run.p.kill()
    out = run.text()
    assert "✓ joystick range: 0.00 .. 1.00" in out and out.count("[Enter] start") == trials
    assert f"session complete: {trials} of {trials} trials" in out
    with open_participant(tmp_path, "R1", readonly=True) as st:
        stored = [(a["item"], a["color"], a["value"]) for a in st.answers()]
    assert stored == [
        ("safe", "red", 7),
        ("safe", "green", 9),
        ("safe", "blue", 11),
        ("q1", "", "blue"),
        ("q2", "red", 12),
        ("q2", "green", 5),
        ("q2", "blue", 8),
    ]


def test_a_rehearsal_starts_the_views_and_its_questionnaires_are_answered_on_the_page(tmp_path, browser):
    short = tiny_protocol(tmp_path)
    short.write_text(short.read_text().replace("veh_start: 45.0", "veh_start: 30.0"))  # 7 s trials
    rehearse_with_the_browser(tmp_path, browser, short, trials=3, timeout=120)


@pytest.mark.slow
def test_a_whole_pilot_rehearsal_answered_on_the_participants_page(tmp_path, browser):
    rehearse_with_the_browser(tmp_path, browser, ROOT / "protocols" / "pilot.yaml", trials=6, timeout=240)
