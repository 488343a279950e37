"""The live session's side of a trial on a loop node: what it makes of the trial's end."""

from pathlib import Path

from experiment.core.algorithms import make
from experiment.core.loop import Trial
from experiment.core.metrics import metrics_of_ticks
from experiment.core.people import make_person, run_trial
from experiment.study.live import BusExecutor
from experiment.study.protocol import load_protocol

PILOT = load_protocol(Path(__file__).resolve().parents[2] / "protocols" / "pilot.yaml")


def test_a_trial_the_loop_node_could_not_end_is_aborted_and_the_session_says_why():
    """A trial_ended naming an error (the loop node's metrics failed) ends the attempt at once:
    aborted, to run again, the cause on the experimenter's terminal; the metrics from the store."""
    recs = run_trial(Trial(make("nia"), PILOT.geometry), make_person("crossing", 0))

    class Recorder:
        def __init__(self):
            self.batches, self.rejected = {"T": {0}}, {}

        def poll(self):
            return []

    class Store:
        def ticks(self, tid):
            return recs

        def companion_ticks(self, tid):
            return []

    said = []
    ended = {"event": "trial_ended", "trial_id": "T", "t": 9.0, "end": "aborted:internal", "ticks": len(recs)}
    ended |= {"batches": 1, "metrics": dict.fromkeys(("T_end", "TTC_avg", "DST_avg")), "flags": []}
    ended["error"] = "the loop node could not compute the metrics: ZeroDivisionError: no"
    result = BusExecutor(PILOT, None, "lab", Recorder(), say=said.append)._as_stored(
        Store(), {"trial_id": "T", "scenario": "crossing"}, ended, 0
    )
    assert result.end == "aborted:internal" and result.ticks == len(recs) and result.flags == ()
    assert result.metrics == metrics_of_ticks(recs, PILOT.geometry)
    cause = "the loop node could not compute the metrics: ZeroDivisionError: no"
    assert said == [f"   ! trial T: {cause}; the trial is run again"]


def test_the_views_and_the_loop_node_are_told_one_calibration():
    """The session's state and every start request take the study's street from one place, so
    the view's room→scene and the loop node's are the same transform."""
    from dataclasses import replace

    from experiment.core.loop import trial_from_request
    from experiment.core.scene import Calibration
    from experiment.study.trials import protocol_scene, trial_request

    p = replace(PILOT, calibration=Calibration(yaw=0.3, offset_x=1.5, offset_y=-2.0), ehmi=True)
    key = {"red": "nia", "green": "rbdm", "blue": "iampdm"}
    req = trial_request(p, key, {"trial_id": "T", "color": "red", "scenario": "crossing"})
    scene = protocol_scene(p)
    assert {k: req[k] for k in ("geometry", "calibration")} == {k: scene[k] for k in ("geometry", "calibration")}
    trial, _ = trial_from_request(req)
    assert trial.calibration == p.calibration and trial.ehmi == scene["ehmi"] is True
