"""Regenerate ``iampdm_hard_states.json``: decisions of IAMPDM where a single warm-started
solve is trapped in the wrong homotopy class (its plan costs over 5 % more than the best
of several starts), taken from closed-loop trials with simulated pedestrians, plus the
state of issue #10 (a car creeping towards a pedestrian who presses and stays).

Each state keeps the observation and the memory the loop had (the warm start), so a
test can replay the decision. Run from the repository root:

    .venv/bin/python tests/data/make_iampdm_hard_states.py
"""

import json
from pathlib import Path

import numpy as np

from experiment.core.algorithms import make
from experiment.core.algorithms.base import Observation
from experiment.core.algorithms.iampdm import MpcMemory, Start
from experiment.core.loop import Inputs, Trial, initial_world, step
from experiment.core.people import initial_state, make_person, person_step
from experiment.core.scene import Geometry, zone

OUT = Path(__file__).with_name("iampdm_hard_states.json")
G = Geometry()
REFERENCE = make("iampdm", {"max_iter": 300, "restart_max_iter": 300, "rival_max_iter": 300})


def starts(alg, pb, memory):
    """Costs of the converged solves from the warm start and from braking, holding and going."""
    guesses = {
        "braking": alg.braking(pb.x0, pb.d_min),
        "holding": 0.0,
        "going": alg.going(pb.x0),
    }
    out = {k: alg.solve(alg._cold, alg.rollout(pb.x0, a), pb) for k, a in guesses.items()}
    if memory.start is not None:
        s = memory.start
        out["warm"] = alg.solve(alg._warm, alg._shift(s, pb.x0), pb, s.lam_g, s.lam_x, shift=True)
    return {k: sol.cost for k, sol in out.items() if sol.ok}


def observation(rec) -> Observation:
    """The observation of a recorded tick, with I* as the intention (no discount to replay)."""
    return Observation(
        rec.t, rec.x_veh, rec.v_veh, rec.a_veh, rec.y_ped, rec.v_ped, zone(rec.y_ped, G), rec.intention_star,
        None, 0.0, False, False,
    )  # fmt: skip


def as_json(obs: Observation, m: MpcMemory, why: str) -> dict:
    return {
        "why": why,
        "obs": {k: (int(v) if k == "zone" else v) for k, v in obs._asdict().items()},
        "memory": {
            "chosen": m.chosen,
            "d_min": m.d_min,
            "start": None if m.start is None else {k: [float(x) for x in v] for k, v in m.start._asdict().items()},
        },
    }


def from_trials(limit: int = 10) -> list[dict]:
    found = []
    trial = Trial(make("iampdm"), G)
    for behaviour, seeds in (("press_and_stay", range(4)), ("delayed_crossing", range(6)), ("crossing", range(6))):
        for seed in seeds:
            person, world = make_person(behaviour, seed, G), initial_world(trial)
            s = initial_state(person)
            while not world.end and len(found) < limit:
                t = world.tick / trial.rate
                s, tr, js = person_step(person, s, world.tick, t, 1 / trial.rate, *world.vehicle)
                before = world.memory
                world, _, rec = step(world, Inputs(tr, js), trial)
                if not rec.decided or not rec.status.startswith("mpc") or before.start is None:
                    continue
                obs = observation(rec)
                pb = REFERENCE.problem(obs, 1.0 if obs.zone == 2 else obs.intention)
                if abs(pb.d_min - before.d_min) > 0.5:
                    continue
                costs = starts(REFERENCE, pb, before)
                if "warm" in costs and costs["warm"] > 1.05 * min(costs.values()) and min(costs.values()) > 1.0:
                    found.append(as_json(obs, before, f"{behaviour} seed {seed} t={rec.t:.1f}: {costs}"))
    return found


def issue_state() -> dict:
    """x_veh 2.68 m, v 0.11 m/s, y_ped 2.02 m, I* 0.2, with the creeping (yielding) plan as warm start."""
    obs = Observation(20.0, 2.68, 0.11, 0.0, 2.02, 0.0, zone(2.02, G), 0.2, None, 0.0, False, False)
    pb = REFERENCE.problem(obs, 0.2)
    creep = REFERENCE.solve(REFERENCE._cold, REFERENCE.rollout(pb.x0, REFERENCE.braking(pb.x0, pb.d_min)), pb)
    memory = MpcMemory(start=Start(creep.z, creep.lam_g, creep.lam_x), chosen=0, d_min=pb.d_min)
    return as_json(obs, memory, f"issue #10: {starts(REFERENCE, pb, memory)}")


if __name__ == "__main__":
    states = [issue_state(), *from_trials()]
    OUT.write_text(json.dumps({"generated_by": "tests/data/make_iampdm_hard_states.py", "states": states}) + "\n")
    print(f"{OUT}: {len(states)} states")
    for st in states:
        print(" ", st["why"])
    np.set_printoptions(precision=3)
