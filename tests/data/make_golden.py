"""Make the golden recordings in tests/data/golden/ — the only way they are made.

    .venv/bin/python tests/data/make_golden.py

Each is a short trial recorded in closed loop with a seeded simulated participant, through
the same step and the same start request as a session (so the files change only when the
loop, an algorithm or the simulated people change). tests/replay/test_golden.py replays
them on every test run; when a change of an algorithm is intended, run this command and
commit the new files with the change.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from experiment.core.guards import Stale  # noqa: E402
from experiment.core.loop import Inputs, trial_from_request  # noqa: E402
from experiment.core.people import closed_loop_ticks, make_person  # noqa: E402
from experiment.replay.recordings import save_golden  # noqa: E402
from experiment.replay.replay import Recording  # noqa: E402

OUT = ROOT / "tests" / "data" / "golden"
SHORT = {"veh_start": 45.0}  # the vehicle starts 45 m out: the encounter, without the long approach

# name: (description, algorithm, parameters, scenario, person seed, silent tracker from..to [s] or None)
CASES = {
    "iampdm_crossing": ("IAMPDM yields to a pedestrian who presses and crosses", "iampdm", {}, "crossing", 1, None),
    "iampdm_fallback": (
        "IAMPDM with its solver capped at 3/2 iterations: capped solves fall back to the previous plan",
        "iampdm",
        {"max_iter": 3, "restart_max_iter": 2},
        "delayed_crossing",
        2,
        None,
    ),
    "rbdm_delayed_crossing": (
        "RBDM yields to a pedestrian who changes their mind and presses",
        "rbdm",
        {},
        "delayed_crossing",
        10,
        None,
    ),
    "nia_crossing": ("NIA stops, waits t_NIA and drives off", "nia", {}, "crossing", 4, None),
    "rbdm_watchdog": (
        "RBDM; the tracker falls silent 2.0–2.6 s: the watchdog brakes, then the trial resumes",
        "rbdm",
        {},
        "crossing",
        5,
        (2.0, 2.6),
    ),
}
WATCHDOG_TIMEOUT = 0.1  # [s] the loop node's default tracker timeout


def record(name: str) -> tuple[Recording, str]:
    """Run one case in closed loop; what the loop consumed is what a live node would record."""
    description, algorithm, params, scenario, seed, silent = CASES[name]
    request = {
        "command": "start",
        "trial_id": name,
        "algorithm": algorithm,
        "parameters": params,
        "scenario": scenario,
        "color": "red",
        "geometry": SHORT,
        "calibration": {},
        "trial": {"timeout": 40.0},
    }
    trial, _ = trial_from_request(request)
    person = make_person(scenario, seed, trial.geometry, trial.calibration)
    last = [None]  # the tracker sample in the slot

    def sense(t, tracker, joystick) -> Inputs:
        stale: Stale = ""
        if silent and silent[0] <= t < silent[1]:  # no new sample: the slot keeps the last one
            tracker = last[0]
            if tracker is not None and t - tracker.t > WATCHDOG_TIMEOUT:
                stale = "tracker"
        last[0] = tracker
        return Inputs(tracker, joystick, stale)

    ticks = list(closed_loop_ticks(trial, person, sense))
    return Recording("golden", name, request, [k.record for k in ticks], ticks[-1].world.end), description


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    for name in CASES:
        rec, description = record(name)
        path = OUT / f"{name}.json.gz"
        save_golden(path, rec, description)
        statuses = sorted({r.status for r in rec.ticks})
        size = path.stat().st_size // 1024
        print(f"{path.relative_to(ROOT)}: {len(rec.ticks)} ticks, {rec.end}, {size} KiB; {statuses}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
