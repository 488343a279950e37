"""``experiment bench view`` (experiment/bench/view.py): its 90 Hz tracker on the lab's Runner,
and one short run through the participant's view in a headless Chromium."""

import pytest

from experiment.bench.view import bench_view, stream
from experiment.wire.messages import decode_tracker

from .conftest import need_browser


class Publisher:
    def __init__(self):
        self.put_ = []

    def put(self, payload: bytes) -> None:
        self.put_.append(decode_tracker(payload))


def test_the_tracker_streams_at_90_hz_and_only_samples_after_the_warm_up_are_measured():
    pub = Publisher()
    sent = stream(pub, seconds=0.5, warm=0.2)
    seqs = [m.seq for m in pub.put_]
    assert seqs[0] == 1 and seqs == sorted(set(seqs))  # one per deadline, in order (a skipped one leaves a gap)
    assert 0.7 * 63 <= len(seqs) <= 64  # 0.7 s at 90 Hz
    assert set(sent) <= set(seqs) and min(sent) > 0.15 * 90 and max(sent) == seqs[-1]
    assert 0.7 * 45 <= len(sent) <= 46
    assert all(abs(m.y - 0.75) <= 1.5 for m in pub.put_)  # walking across the room


@pytest.mark.realtime  # frames per second of a headless page are the measurement
def test_a_short_run_measures_frames_that_showed_samples():
    need_browser()
    r = bench_view(seconds=1.0)
    assert r["latency_ms"]["n"] > 0 and 0 < r["latency_ms"]["median"] <= r["latency_ms"]["max"]
    assert r["camera"] == "monitor" and r["viewport"] == [640, 360] and r["samples"] >= 60
