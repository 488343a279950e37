"""The paper's own forms beside SPEC's readings: IAMPDM's safety cost (6c) as one reciprocal
over the horizon (``safety_cost: paper``) and RBDM's prose read literally (``rules: paper``)."""

import numpy as np
import pytest

from experiment.core.algorithms import make, parameters
from experiment.core.algorithms.base import Observation
from experiment.core.algorithms.iampdm_nlp import objective
from experiment.core.loop import Trial
from experiment.core.params import ConfigError
from experiment.core.people import make_person, run_trial
from experiment.core.scene import Geometry, Zone, pedestrian_in_collision_zone, vehicle_in_collision_zone
from experiment.core.script import SCRIPTS as BEHAVIOURS

G = Geometry()


def test_the_defaults_are_spec_and_the_paper_forms_are_named_in_errors():
    assert parameters("iampdm").safety_cost == "per_stage" and parameters("rbdm").rules == "spec"
    with pytest.raises(ConfigError, match="rules: 'literal' is not allowed; expected one of spec, paper"):
        parameters("rbdm", {"rules": "literal"})
    with pytest.raises(ConfigError, match="safety_cost: 'sum' is not allowed; expected one of per_stage, paper"):
        parameters("iampdm", {"safety_cost": "sum"})


def _standing(y: float, ttc: float) -> Observation:
    """A pedestrian standing at ``y_ped`` pressing the button, the vehicle 40 m out at 8 m/s."""
    return Observation(10.0, 40.0, 8.0, 0.0, y, 0.0, Zone.SAFE if y > G.near_limit else Zone.NEAR, 1.0, 9.9, ttc,
                       False, False)  # fmt: skip


@pytest.mark.parametrize(
    "rules, y, ttc, status",
    [
        ("spec", 2.5, 9.0, "rule_yield"),  # SPEC §5: stop for an intending pedestrian at the kerb
        ("spec", 3.5, 3.0, "rule_anticipate"),  # ... slow for one approaching the road
        ("spec", 3.5, 9.0, "rule_cruise"),  # ... whose TTC is below τ_RB
        ("paper", 3.5, 3.0, "rule_yield"),  # the prose: stop in the safe zone below τ_RB
        ("paper", 3.5, 9.0, "rule_cruise"),
        ("paper", 2.5, 9.0, "rule_anticipate"),  # ... and only slow in the near zone
    ],
)
def test_rbdm_rules_spec_and_paper_swap_stopping_and_slowing(rules, y, ttc, status):
    alg = make("rbdm", {"rules": rules})
    assert alg.decide(alg.initial_memory(), _standing(y, ttc))[1].status == status


def test_iampdm_paper_safety_cost_is_one_reciprocal_of_the_summed_squared_distances():
    """Eq. (6c) as the paper writes it: w*/(Σ_k x_k² + y_k² + ε) over stages 1..N, in place of
    SPEC's Σ_k w*/(x_k² + y_k² + ε); every other term of J is the same."""
    per_stage, paper = make("iampdm"), make("iampdm", {"safety_cost": "paper"})
    obs = Observation(0.0, 20.0, 6.0, 0.0, 2.5, 0.0, Zone.NEAR, 1.0, None, 4.0, False, False)
    costs, safety = [], []
    for alg in (per_stage, paper):
        pb = alg.problem(obs, 1.0)
        z = alg.rollout(pb.x0, -1.0)
        s = alg._stride
        xs, ys = z[0::s][1:], z[2::s][1:]
        costs.append(float(objective(30, 0.1, safety=alg.params.safety_cost)(z, pb.p)))
        w, eps = alg.params.w_safe, alg.params.safe_eps
        safety.append(np.sum(w / (xs**2 + ys**2 + eps)) if alg is per_stage else w / (np.sum(xs**2 + ys**2) + eps))
    assert costs[0] - safety[0] == pytest.approx(costs[1] - safety[1], rel=1e-9)
    assert safety[0] > 10 * safety[1]  # the paper's form is far weaker for equal distances


@pytest.mark.parametrize("algorithm, form", [("iampdm", {"safety_cost": "paper"}), ("rbdm", {"rules": "paper"})])
@pytest.mark.parametrize("behaviour", BEHAVIOURS)
def test_the_paper_forms_never_put_both_in_the_collision_zone(algorithm, form, behaviour):
    for seed in range(2):
        recs = run_trial(Trial(make(algorithm, form), G), make_person(behaviour, seed, G))
        assert not any(
            vehicle_in_collision_zone(r.x_veh, G) and pedestrian_in_collision_zone(r.y_ped, G) for r in recs
        ), f"{algorithm} {form} {behaviour}/{seed}"
        assert np.isfinite(min(r.t for r in recs if r.x_veh < G.vehicle_clear or r.y_ped < -G.kerb))
        assert not any(r.fallback and r.decided for r in recs)
