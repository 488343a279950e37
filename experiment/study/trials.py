"""The trials of a protocol: the street of each scenario, the loop node's start request for a
trial, and a trial with simulated people in closed loop (the session's ``--clock sim``, virtual
studies, power analyses), through the very trial a loop node would build."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from functools import partial
from typing import Any

from ..core.cohort import UNIFORM, Cohort
from ..core.group import CompanionTick, group_trial_metrics
from ..core.loop import TickRecord
from ..core.metrics import metrics_of_ticks
from ..core.outcome import TrialResult
from ..core.params import ConfigError
from ..core.scene import scene_json
from .protocol import Protocol


def protocol_scene(protocol: Protocol, scenario: str | None = None) -> dict:
    """The street of a scenario (between trials, the protocol's) — geometry, room→scene
    calibration, eHMI — as the session's state tells the views and every start request tells
    the loop node: one source for both."""
    if scenario is None:
        return scene_json(protocol.geometry, protocol.calibration, protocol.ehmi)
    geometry, ehmi, _ = protocol.street(scenario)
    return scene_json(geometry, protocol.calibration, ehmi, protocol.scenarios[scenario].traffic)


def companions_of(protocol: Protocol) -> int:
    """The most companions any scenario of the protocol has (0: a study of one pedestrian)."""
    return max((len(sc.companions) for sc in protocol.scenarios.values()), default=0)


def pedestrian_devices(protocol: Protocol) -> list[tuple[str, str]]:
    """The (kind, device) pairs a protocol of several pedestrians names (tracker p1, joystick p1,
    ...), each once, in order; [] for a study of one pedestrian."""
    seen: dict[tuple[str, str], None] = {}
    for sc in protocol.scenarios.values():
        for p in sc.pedestrians():
            seen |= {("tracker", p["tracker"]): None, ("joystick", p["joystick"]): None}
    return list(seen)


def trial_script(p: Protocol, trial: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The trial's simulated person (core.script), for a simulated participant that follows the session."""
    script = p.scenarios[trial["scenario"]].person if trial and "scenario" in trial else None
    return None if script is None else dataclasses.asdict(script)


def trial_companions(p: Protocol, trial: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The trial's simulated companions (kerb, place, script), for those that follow the session."""
    found = p.scenarios[trial["scenario"]].companions if trial and "scenario" in trial else ()
    return [{"kerb": c.kerb, "offset": c.offset, "script": dataclasses.asdict(c.person)} for c in found]


def trial_request(protocol: Protocol, key: dict[str, str], t: Mapping[str, Any]) -> dict:
    """The loop node's start request for a trial (SPEC geometry, timing, parameters): of a TrialRow,
    or of any mapping with its trial_id, scenario and color (a recording's, a virtual participant's)."""
    algorithm = key[t["color"]]
    tm, scene = protocol.timing, protocol_scene(protocol, t["scenario"])
    return {
        "command": "start",
        "trial_id": t["trial_id"],
        "algorithm": algorithm,
        "parameters": dataclasses.asdict(protocol.parameters(algorithm, t["scenario"])),
        "scenario": t["scenario"],
        "color": t["color"],
        "geometry": scene["geometry"],
        "calibration": scene["calibration"],
        "trial": {
            "rate": tm.rate,
            "timeout": tm.timeout,
            "end_delay": tm.end_delay,
            "x_end": tm.x_end,
            "on_recovery": tm.on_recovery,
            "decision_delay": tm.decision_delay,
            "ehmi": scene["ehmi"],
        },
        **({"traffic": scene["traffic"]} if "traffic" in scene else {}),
        **({"pedestrians": group} if (group := protocol.scenarios[t["scenario"]].pedestrians()) else {}),
    }


def trial_seed(seed: int, index: int, idx: int, attempt: int) -> int:
    """The situation of a simulated trial: fixed by the participant, the trial and the attempt."""
    return seed * 100_003 + index * 1009 + idx * 11 + attempt


def simulate_trial(
    protocol: Protocol, key: dict[str, str], t: Mapping[str, Any], seed: int, index: int, cohort: Cohort = UNIFORM
) -> tuple[list[TickRecord], TrialResult]:
    """Trial ``t`` of simulated participant ``index`` (plan seed ``seed``) in closed loop,
    as fast as the machine allows, through the very trial a loop node would build.

    The participant, one of ``cohort``, keeps their traits across the session
    (``people.draw_participant``); returns the tick records and the outcome ``finish_trial`` stores."""
    records, result, _ = simulate_group_trial(protocol, key, t, seed, index, cohort)
    return records, result


def simulate_group_trial(
    protocol: Protocol, key: dict[str, str], t: Mapping[str, Any], seed: int, index: int, cohort: Cohort = UNIFORM
) -> tuple[list[TickRecord], TrialResult, list[CompanionTick]]:
    """:func:`simulate_trial`, and the companions' rows of a scenario with companions (each a
    simulated person of their own, drawn from the trial's situation); their metrics are the group's."""
    from ..core.companions import COMPANION_SEED, companion_rows, make_companion
    from ..core.loop import trial_from_request
    from ..core.outcome import trial_result
    from ..core.people import closed_loop_ticks, draw_participant, make_person
    from ..core.script import CompanionScript

    p, sc = protocol, protocol.scenarios[t["scenario"]]
    if sc.person is None:
        raise ConfigError(f"{p.path}: scenarios.{t['scenario']}: no person script: a simulated participant needs one")
    trial, _ = trial_from_request(trial_request(p, key, t))
    who = draw_participant([seed, index], p.geometry, cohort)
    situation = trial_seed(seed, index, int(t["idx"]), int(t["attempt"]))
    street = p.street(t["scenario"])[0]
    person = make_person(t["scenario"], situation, street, p.calibration, who, sc.person, cohort)
    companions = tuple(
        make_companion(CompanionScript(c.person, c.kerb, c.offset), situation + COMPANION_SEED * n, person, cohort)
        for n, c in enumerate(sc.companions, 1)
    )
    ticks = list(closed_loop_ticks(trial, person, companions=companions))
    records, rows, world = [t.record for t in ticks], companion_rows(ticks, trial.geometry), ticks[-1].world
    assert world.end  # the closed loop runs until the trial ends
    metrics = partial(group_trial_metrics, rows=rows) if companions else metrics_of_ticks
    return records, trial_result(world.end, world.flags, records, trial.geometry, metrics), rows
