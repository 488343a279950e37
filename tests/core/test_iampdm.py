"""IAMPDM picks the cheaper of yielding and going (eq. 7 asks for the arg min)."""

import json
from pathlib import Path

import numpy as np
import pytest

from experiment.core.algorithms import make
from experiment.core.algorithms.base import Observation
from experiment.core.algorithms.iampdm import MpcMemory, Start
from experiment.core.scene import Zone

DATA = Path(__file__).resolve().parents[1] / "data" / "iampdm_hard_states.json"
ALG = make("iampdm")
REFERENCE = make("iampdm", {"max_iter": 300, "restart_max_iter": 300, "rival_max_iter": 300})


def hard_states():
    for st in json.loads(DATA.read_text())["states"]:
        m = st["memory"]
        start = None if m["start"] is None else Start(*(np.array(m["start"][k]) for k in Start._fields))
        obs = st["obs"]
        yield (
            st["why"],
            Observation(**{**obs, "zone": Zone(obs["zone"])}),
            MpcMemory(start=start, chosen=m["chosen"], d_min=m["d_min"]),
        )


def best_of_starts(obs: Observation, memory: MpcMemory) -> float:
    """The cheapest converged plan from the warm start and from braking, holding and going;
    of those that keep d*_min when any does (eq. 7 is a constraint: its softening is a
    numerical device, and a plan that leans on the slack is not a plan of eq. 7)."""
    alg = REFERENCE
    pb = alg.problem(obs, 1.0 if obs.zone == Zone.CROSSING else obs.intention)
    sols = [alg.solve(alg._cold, alg.rollout(pb.x0, a), pb) for a in (alg.braking(pb.x0, pb.d_min), 0.0)]
    sols.append(alg.solve(alg._cold, alg.rollout(pb.x0, alg.going(pb.x0)), pb))
    if memory.start is not None:
        s = memory.start
        sols.append(alg.solve(alg._warm, alg._shift(s, pb.x0), pb, s.lam_g, s.lam_x, shift=True))
    ok = [s for s in sols if s.ok]
    keep = [s for s in ok if not alg.violates(s)] or ok
    return min(s.cost for s in keep)


@pytest.mark.parametrize("why, obs, memory", list(hard_states()), ids=lambda v: v if isinstance(v, str) else "")
def test_the_applied_plan_is_as_cheap_as_the_best_of_several_starts(why, obs, memory):
    applied, decision = ALG.decide(memory, obs)
    assert not decision.fallback
    assert applied.cost <= 1.01 * best_of_starts(obs, memory), (why, decision.status, applied.cost)


def _reference_costs(obs: Observation, memory: MpcMemory) -> dict[int, float]:
    """The cheapest converged plan of each class (0 yield, 1 go) from several starts, of those
    that keep d*_min."""
    alg = REFERENCE
    pb = alg.problem(obs, 1.0 if obs.zone == Zone.CROSSING else obs.intention)
    sols = [alg.solve(alg._cold, alg.rollout(pb.x0, a), pb) for a in (alg.braking(pb.x0, pb.d_min), 0.0)]
    sols.append(alg.solve(alg._cold, alg.rollout(pb.x0, alg.going(pb.x0)), pb))
    for s in (memory.start, memory.rival):
        if s is not None:
            sols.append(alg.solve(alg._warm, alg._shift(s, pb.x0), pb, s.lam_g, s.lam_x, shift=True))
    best: dict[int, float] = {}
    for sol in sols:
        if sol.ok and not alg.violates(sol):
            c = alg.homotopy(sol.z)
            best[c] = min(best.get(c, np.inf), sol.cost)
    return best


@pytest.mark.parametrize("seed", [0, 1])
def test_a_pedestrian_who_presses_and_stays_is_passed_within_one_decision_of_going_being_cheaper(seed):
    from experiment.core.loop import Trial
    from experiment.core.people import closed_loop_ticks, make_person

    trial = Trial(ALG)
    cheaper, decisions = None, []
    for tick in closed_loop_ticks(trial, make_person("press_and_stay", seed)):
        rec = tick.record
        if not rec.decided or not rec.status.startswith("mpc"):
            continue
        decisions.append(rec)
        if cheaper is None and rec.x_veh < 12.0 and rec.v_veh < 3.0:  # yielding to them at the kerb
            obs = Observation(rec.t, rec.x_veh, rec.v_veh, rec.a_veh, rec.y_ped, rec.v_ped, Zone(rec.zone),
                              rec.intention_star, None, 0.0, False, False)  # fmt: skip
            costs = _reference_costs(obs, tick.before.memory)
            if 0 in costs and costs.get(1, np.inf) < 0.99 * costs[0]:
                cheaper = len(decisions) - 1
    assert cheaper is not None, "going never became the cheaper plan"
    assert any(r.status.startswith("mpc_go") for r in decisions[cheaper : cheaper + 2])  # within one decision
    went = next(i for i in range(cheaper, len(decisions)) if decisions[i].status.startswith("mpc_go"))
    assert all(r.v_veh > 0.0 for r in decisions[went + 2 :]) and tick.world.t_end < 30.0  # and it drives on


def test_decisions_are_the_same_with_the_rival_class_on_a_helper_thread():
    """The loop node solves the rival class on a second core; a replay solves it in line."""
    from concurrent.futures import ThreadPoolExecutor

    from experiment.core.loop import Trial
    from experiment.core.people import make_person, run_trial

    with ThreadPoolExecutor(1) as helper:
        threaded = run_trial(Trial(make("iampdm", helper=helper)), make_person("press_and_stay", 1))
    inline = run_trial(Trial(make("iampdm")), make_person("press_and_stay", 1))
    assert {"mpc_go", "mpc_yield"} <= {r.status for r in inline}  # the rival class won at times
    assert len(threaded) == len(inline)
    assert all(a._replace(solve_ms=0.0) == b._replace(solve_ms=0.0) for a, b in zip(threaded, inline))  # bit for bit


def _feasible_start(alg, pb) -> bool:
    """Whether a plan satisfying d*_min exists: one of the braking, holding, going or full-braking
    rollouts keeps the distance of eq. (7) at every constrained stage (a small margin)."""
    s, d_sq = alg._stride, pb.d_min**2
    for a in (alg.braking(pb.x0, pb.d_min), 0.0, alg.going(pb.x0), alg.params.a_min):
        z = alg.rollout(pb.x0, a)
        xs, ys = z[0::s][1:-1], z[2::s][1:-1]
        if np.all(xs**2 + ys**2 >= d_sq + 0.01):
            return True
    return False


def test_the_softened_distance_constraint_is_exact_whenever_a_plan_satisfying_it_exists():
    """Eq. (7) is softened by an L1 slack so that a pedestrian stepping in never makes the NLP
    infeasible; the penalty is exact: the applied plan uses no slack where d*_min can be kept."""
    from experiment.core.loop import Trial
    from experiment.core.people import closed_loop_ticks, make_person

    checked, largest = 0, 0.0
    for behaviour, seed in [("crossing", 0), ("crossing", 1), ("delayed_crossing", 0), ("press_and_stay", 0)]:
        for _, world, rec, _ in closed_loop_ticks(Trial(ALG), make_person(behaviour, seed)):
            if not (rec.decided and rec.status.startswith("mpc")):
                continue
            obs = Observation(rec.t, rec.x_veh, rec.v_veh, rec.a_veh, rec.y_ped, rec.v_ped, Zone(rec.zone),
                              rec.intention_star, None, 0.0, False, False)  # fmt: skip
            pb = ALG.problem(obs, 1.0 if obs.zone == Zone.CROSSING else rec.intention_star)
            if pb.d_min > 0 and _feasible_start(ALG, pb):
                slack = world.memory.start.z[ALG._stride + ALG.nx + 1 :: ALG._stride]
                largest = max(largest, float(np.max(slack)))
                checked += 1
    assert checked > 100
    assert largest < 1e-4, f"the applied plan leaned on the slack ({largest:.2e}) while d*_min could be kept"


def test_a_solver_cache_that_cannot_be_written_still_gives_a_compiled_solver(tmp_path, monkeypatch):
    """A read-only home: the NLP compiles into core.cache's spare directory, never fails."""
    import shutil
    import tempfile

    import casadi as ca

    from experiment.core.algorithms import iampdm_nlp

    if not (shutil.which("gcc") or shutil.which("cc")):
        pytest.skip("no C compiler: the solver runs uncompiled")
    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv("HIL_CACHE", str(tmp_path / "a-file" / "cache"))  # no directory can be made under a file
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    problem, eq = iampdm_nlp.nlp(3, 0.3, 0.1, "per_stage")
    lib = iampdm_nlp._compile(ca.nlpsol("small", "ipopt", problem, {"expand": True}))
    assert lib is not None and lib.is_file() and lib.parent.parent == tmp_path / "tmp"
    solver = ca.nlpsol("small", "ipopt", str(lib), iampdm_nlp._options("ipopt", eq, 10, 1e-6, 1e-3))
    assert solver.n_in() > 0  # it loads
