import math
from typing import get_args

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiment.core.algorithms import NAMES, make, parameters
from experiment.core.algorithms.base import BUILT_BASES, AlgorithmStatus, LoopStatus, Observation, built_status
from experiment.core.params import ConfigError
from experiment.core.scene import Geometry, pedestrian_passed, vehicle_passed, zone

G = Geometry()
ALGS = {name: make(name) for name in NAMES}

finite = {"allow_nan": False, "allow_infinity": False}
WORDS = {*get_args(LoopStatus), *get_args(AlgorithmStatus)}


def is_status(s: str) -> bool:
    """``s`` is a Status: a word of the Literals, or one of IAMPDM's as built_status builds it."""
    if s in WORDS:
        return True
    for base in BUILT_BASES:
        if s.startswith(base):
            try:
                return built_status(base, s.removeprefix(base)) == s
            except ValueError:
                return False
    return False


@st.composite
def observations(draw):
    x = draw(st.floats(-40, 120, **finite))
    v = draw(st.floats(0, 15, **finite))
    y = draw(st.floats(-6, 8, **finite))
    t = draw(st.floats(0, 90, **finite))
    still = draw(st.one_of(st.none(), st.floats(0, 1, **finite).map(lambda f: t * f)))
    return Observation(
        t=t,
        x_veh=x,
        v_veh=v,
        a_veh=draw(st.floats(-8, 3, **finite)),
        y_ped=y,
        v_ped=draw(st.floats(-2, 2.5, **finite)),
        zone=zone(y, G),
        intention=draw(st.floats(0, 1, **finite)),
        still_since=still,
        ttc=(abs(x) + abs(y)) / max(v, 0.05),
        ped_passed=pedestrian_passed(y, G),
        veh_passed=vehicle_passed(x, G),
    )


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(obs=observations(), steps=st.integers(1, 3))
def test_every_decision_is_finite_and_within_bounds(name, obs, steps):
    alg = ALGS[name]
    p = alg.params
    memory = alg.initial_memory()
    for _ in range(steps):  # also from a warm memory
        memory, d = alg.decide(memory, obs)
        assert math.isfinite(d.accel) and p.a_min - 1e-9 <= d.accel <= p.a_max + 1e-9
        assert is_status(d.status) and d.solve_ms >= 0 and math.isfinite(d.intention_star)


def test_a_built_status_is_a_base_and_a_suffix_of_what_failed():
    assert built_status("mpc_go") == "mpc_go" and built_status("mpc_yield", "~") == "mpc_yield~"
    assert built_status("mpc_go", ":yield_Maximum_Iterations_Exceeded~") == "mpc_go:yield_Maximum_Iterations_Exceeded~"
    assert built_status("fallback_brake", ":?") == "fallback_brake:?"
    for base, suffix in (("rule_yield", ""), ("mpc_go", "_x"), ("fallback_plan", "x")):
        with pytest.raises(ValueError, match="not a decision status"):
            built_status(base, suffix)  # type: ignore[arg-type]
    assert is_status("nia_crossing_zone") and is_status("watchdog:hold") and not is_status("mpc")


def test_registry_names_the_valid_algorithms():
    with pytest.raises(ConfigError, match="unknown algorithm 'mpc'; allowed: iampdm, rbdm, nia"):
        make("mpc")


def test_parameters_are_validated_with_key_and_allowed_values():
    assert parameters("iampdm", {"w_safe": 250}).w_safe == 250.0
    with pytest.raises(ConfigError, match=r"iampdm\.solver: 'qp' is not allowed; expected one of fatrop, ipopt"):
        parameters("iampdm", {"solver": "qp"}, "iampdm")
    with pytest.raises(ConfigError, match=r"d_min: -1.0 is out of range; expected a number in \[0.0, 50.0\] m"):
        parameters("iampdm", {"d_min": -1.0})
    with pytest.raises(ConfigError, match="unknown key 'w_safe'; allowed keys: tau_rb"):
        parameters("rbdm", {"w_safe": 1})
    with pytest.raises(ConfigError, match="True is not allowed"):
        parameters("nia", {"t_nia": True})


def test_ipopt_and_fatrop_solve_the_same_nlp():
    obs = Observation(
        t=0.0,
        x_veh=30.0,
        v_veh=8.33,
        a_veh=0.0,
        y_ped=2.2,
        v_ped=0.0,
        zone=zone(2.2, G),
        intention=1.0,
        still_since=None,
        ttc=(30 + 2.2) / 8.33,
        ped_passed=False,
        veh_passed=False,
    )
    algs = {s: make("iampdm", {"solver": s, "max_iter": 200}) for s in ("fatrop", "ipopt")}
    a = {s: alg.decide(alg.initial_memory(), obs)[1] for s, alg in algs.items()}
    assert a["fatrop"].status == a["ipopt"].status == "mpc_yield"  # both classes found one plan
    assert abs(a["fatrop"].accel - a["ipopt"].accel) < 1e-3
    unpressed = algs["fatrop"].decide(algs["fatrop"].initial_memory(), obs._replace(intention=0.0))[1]
    assert a["fatrop"].accel < unpressed.accel - 0.1  # the intention makes it brake harder
