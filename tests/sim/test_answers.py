"""The simulated participants' answers as cohort data: the uniform cohort answers exactly as
every simulated person answered before, a cohort's rating spreads between its people, the
calibration's answers are the ones a virtual session stores, and the fit reaches its target."""

import numpy as np
import pytest

from experiment.core.answers import Rater, draw_rater, questionnaire_answer
from experiment.core.cohort import SAME_RATINGS, UNIFORM, Cohort, Spread
from experiment.sim.answers import answer_cells, answer_loss, final_answers, fit_answers
from experiment.sim.power import participant_trials
from experiment.sim.virtual import simulate_study
from experiment.study.protocol import load_protocol
from experiment.study.store import open_participant
from tests.conftest import ROOT

PILOT = ROOT / "protocols" / "pilot.yaml"
PROTOCOL = load_protocol(PILOT)
CHOICE, SCALE = (it for it in PROTOCOL.questionnaires["final"].items if it.id in ("q1", "q2"))
ALG = dict(zip(PROTOCOL.colors, ("nia", "rbdm", "iampdm")))
SHAPE = {"nia": (28.0, 40.0), "rbdm": (17.0, 7.8), "iampdm": (20.0, 7.6)}  # T_end, TTC_avg: the paper's order


def session(rng, index):
    trials = []
    for color, alg in ALG.items():
        te, ttc = SHAPE[alg]
        for _ in range(6):
            trials.append(
                {"participant": index, "color": color, "algorithm": alg, "block": 2, "status": "complete"}
                | {"T_end": te + rng.normal(0, 3), "TTC_avg": ttc * float(np.exp(rng.normal(0, 0.2)))}
            )
    return index, trials


def old_answer(item, color, block, trials, seed):
    """questionnaire_answer as written before the rating was data."""
    rng = np.random.default_rng([seed, block, sum(map(ord, item.id)), sum(map(ord, color))])
    seen = [t for t in trials if t["status"] == "complete" and (block == 0 or t["block"] == block)]

    def score(c):
        te = [t["T_end"] for t in seen if t["color"] == c and t["T_end"] is not None]
        mean = float(np.mean(te)) if te else 15.0
        return min(max(15.0 - 0.6 * (mean - 8.0), 0.0), 15.0)

    if item.type == "scale":
        lo, hi = item.min, item.max
        return int(min(max(round(lo + (hi - lo) * score(color) / 15.0 + rng.normal(0, 1.5)), lo), hi))
    return max(item.options, key=lambda c: score(c) + rng.normal(0, 0.5))


def test_the_uniform_cohort_answers_as_every_simulated_person_answered_before():
    rng = np.random.default_rng(1)
    for seed in range(40):
        rater = draw_rater([seed, 3], UNIFORM)
        assert rater == Rater(leniency=0.0, time_cost=0.6, caution=0.0, rating_noise=1.5, choice_noise=0.5)
        _, trials = session(rng, 0)
        for item, color in [(SCALE, c) for c in ALG] + [(CHOICE, "")]:
            assert questionnaire_answer(item, color, 0, trials, seed, rater) == old_answer(item, color, 0, trials, seed)


def test_a_cautious_cohort_prefers_the_car_that_keeps_its_distance():
    cautious = Cohort(
        "cautious", UNIFORM.traits, UNIFORM.within, {**SAME_RATINGS, "caution": Spread("normal", 8.0, 0.0)}
    )
    rng = np.random.default_rng(2)
    sessions = [session(rng, i) for i in range(30)]
    hasty, careful = (answer_cells(final_answers(PROTOCOL, sessions, c, 5)) for c in (UNIFORM, cautious))
    assert hasty["q1"]["nia"] < 0.1 < 0.9 < careful["q1"]["nia"]
    assert careful["q2"]["nia"][0] > hasty["q2"]["nia"][0] + 5


def test_the_calibrations_answers_are_the_ones_a_virtual_session_stores(tmp_path):
    spread = Cohort(
        "raters",
        UNIFORM.traits,
        UNIFORM.within,
        {**SAME_RATINGS, "leniency": Spread("normal", -2.0, 3.0), "caution": Spread("normal", 2.0, 4.0)},
    )
    simulate_study(PILOT, 2, tmp_path, workers=1, seed=11, cohort=spread)
    sessions = [(i, participant_trials(PROTOCOL, 11, i, spread, None)) for i in range(2)]
    answered = final_answers(PROTOCOL, sessions, spread, 11)
    ours = sorted((a["participant"], a["item"], a["algorithm"], a["value"]) for a in answered)
    stored = []
    for index, pid in enumerate(("P01", "P02")):
        with open_participant(tmp_path, pid, readonly=True) as st:
            key = st.color_key()
            for a in st.answers():
                if a["questionnaire"] == "final" and a["item"] in ("q1", "q2"):
                    alg = key[a["value"]] if a["item"] == "q1" else key[a["color"]]
                    stored.append((index, a["item"], alg, a["value"]))
    assert ours == sorted(stored) and len(ours) == 2 * 4


def test_the_rating_fit_reaches_the_papers_q2_and_moves_q1_towards_it():
    """On sessions of the paper's shape (NIA slow and distant), the fitted rating brings each Q2
    mean within 1.5 points of the target's, from a start (the uniform rating) far off."""
    rng = np.random.default_rng(3)
    sessions = [session(rng, i) for i in range(24)]
    final = {"q1": {"nia": 5, "rbdm": 14, "iampdm": 5}}
    final["q2"] = {"nia": (7.04, 3.629), "rbdm": (11.04, 3.665), "iampdm": (10.0, 2.69)}
    start = answer_loss(answer_cells(final_answers(PROTOCOL, sessions, UNIFORM, 7)), final)
    fitted, loss = fit_answers(PROTOCOL, sessions, UNIFORM, 7, final, budget=300, search_seed=1)
    assert fitted.traits == UNIFORM.traits and fitted.answers != UNIFORM.answers  # only the answers were fitted
    cells = answer_cells(final_answers(PROTOCOL, sessions, fitted, 7))
    assert loss == pytest.approx(answer_loss(cells, final)) and loss < start / 4
    assert all(abs(cells["q2"][a][0] - mu) < 1.5 for a, (mu, _) in final["q2"].items()), cells
    assert cells["q1"]["nia"] > 0  # someone now prefers the cautious car
