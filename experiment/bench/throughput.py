"""``bench throughput``: closed-loop trials per minute of a virtual study with 1, 2, ... workers.

The same virtual study (protocol, participants, seed) runs once per worker count, each
time from scratch in a temporary directory, through ``simulate-study``'s code — stores,
questionnaires and all; the wall time of each run is what is compared.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

PROTOCOL = Path(__file__).resolve().parents[2] / "protocols" / "varga2026.yaml"


def bench_throughput(
    workers: list[int], participants: int, protocol: Path = PROTOCOL, seed: int | None = None, engine: str = "local"
) -> dict:
    """One virtual study per worker count; trials per minute and the speed-up over the first."""
    from ..sim.virtual import simulate_study

    runs = []
    for k in workers:
        with tempfile.TemporaryDirectory(prefix="hil-throughput-") as tmp:
            t0 = time.perf_counter()
            r = simulate_study(protocol, participants, Path(tmp) / "study", workers=k, seed=seed, engine=engine)
            wall = time.perf_counter() - t0
        runs.append(
            {"workers": k, "trials": r["trials_run"], "seconds": wall, "trials_per_min": 60 * r["trials_run"] / wall}
        )
    base = runs[0]["trials_per_min"]
    for r in runs:
        r["speedup"] = r["trials_per_min"] / base
    return {"protocol": str(protocol), "participants": participants, "cpus": os.cpu_count(), "runs": runs}
