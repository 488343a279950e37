"""Virtual studies: N simulated participants run headless through the normal session code
into normal participant stores, in worker processes, resumable after any crash.

Each participant is created as a person would be (``participant new``: plan and color key
from the protocol, the index and the seed) and then run as ``run --inputs sim --clock sim``
runs them; the simulated participant keeps their traits through the session. A re-run
skips finished participants and resumes the others where their store stands (the
session's own crash recovery). ``virtual-study.json`` in the data directory records the
protocol and seed, so a second run cannot silently mix two studies.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import IO, TYPE_CHECKING

from ..core.cohort import UNIFORM, Cohort, cohort_mapping
from ..core.params import ConfigError
from .cohort import digest
from .engine import Progress, executor, run_jobs

if TYPE_CHECKING:
    from ..study.protocol import Protocol

MANIFEST = "virtual-study.json"


def participant_id(index: int, n: int) -> str:
    return f"P{index + 1:0{max(2, len(str(n)))}d}"


def _prepare(
    protocol_path: Path, n: int, data: Path, seed: int | None, cohort: Cohort = UNIFORM
) -> tuple[Protocol, list[str]]:
    """The protocol, and the ids of the N participants of ``cohort``, created where missing."""
    from ..core.people import draw_demographics
    from ..study.protocol import load_protocol
    from ..study.registry import create_participant
    from ..study.store import participants

    if n < 1:
        raise ConfigError(f"--participants {n}: expected at least 1")
    protocol = load_protocol(protocol_path)
    seed = protocol.seed if seed is None else seed
    data.mkdir(parents=True, exist_ok=True)
    manifest = data / MANIFEST
    want = {"study": protocol.study, "protocol": str(protocol.path), "sha256": protocol.sha256, "seed": seed}
    if cohort != UNIFORM:  # a study of the uniform cohort records none, as before cohorts were data
        want["cohort"] = f"{cohort.name} {digest(cohort)[:16]}"
    if manifest.is_file():
        have = json.loads(manifest.read_text())
        for k in ("study", "sha256", "seed", "cohort"):
            if have.get(k) != want.get(k):
                raise ConfigError(
                    f"{manifest}: this directory holds a virtual study with {k} {have.get(k)!r}, not {want.get(k)!r}; "
                    "use another --data directory (or the same protocol, --seed and --cohort to continue it)"
                )
    elif participants(data):
        raise ConfigError(
            f"{data} already holds participants that simulate-study did not create; "
            "choose an empty --data directory (real participants' data is never mixed with virtual ones)"
        )
    else:
        manifest.write_text(json.dumps(want, indent=2) + "\n")
    existing = set(participants(data))
    kept = None if cohort == UNIFORM else cohort_mapping(cohort)
    ids = []
    for i in range(n):
        pid = participant_id(i, n)
        if pid not in existing:
            who = draw_demographics([seed, i], cohort)  # a cohort with demographics: their age and sex
            create_participant(data, protocol, pid, seed, i, who, simulated="virtual", cohort=kept)
        ids.append(pid)
    return protocol, ids


def run_participant(data: str, pid: str) -> dict:
    """Run (or resume) one participant's whole session headless, in this process."""
    from ..study.console import AutoUI
    from ..study.locks import session_lock
    from ..study.session import SimExecutor, participant_protocol, progress, run_session
    from ..study.store import open_participant

    t0 = time.perf_counter()
    with open_participant(Path(data), pid) as store, session_lock(Path(data), pid):
        protocol = participant_protocol(store)
        run_session(store, protocol, SimExecutor(protocol), AutoUI(protocol, store, quiet=True), say=lambda s: None)
        done, total = progress(store, protocol)
    return {"id": pid, "complete": done, "trials": total, "seconds": time.perf_counter() - t0}


def run_shipped(protocol, store_bytes: bytes) -> tuple[dict, bytes]:
    """``run_participant`` on a worker that cannot see the data directory (another machine):
    the store travels as bytes and comes back finished; the protocol travels as an object."""
    from ..study.console import AutoUI
    from ..study.session import SimExecutor, progress, run_session
    from ..study.store import STORE_FILE, Store

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hil-virtual-") as tmp:
        path = Path(tmp) / STORE_FILE
        path.write_bytes(store_bytes)
        with Store(path) as store:
            run_session(store, protocol, SimExecutor(protocol), AutoUI(protocol, store, quiet=True), say=lambda s: None)
            done, total = progress(store, protocol)
            pid = store.meta("participant")["id"]
        out = path.read_bytes()  # closing the last connection checkpointed the WAL into the file
    return {"id": pid, "complete": done, "trials": total, "seconds": time.perf_counter() - t0}, out


def _install(data: Path, pid: str, store_bytes: bytes) -> None:
    """Put a shipped store in place atomically; a stale WAL must not be applied to it."""
    from ..study.store import STORE_FILE

    final = data / pid / STORE_FILE
    tmp = final.with_name(f".{STORE_FILE}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(store_bytes)
        f.flush()
        os.fsync(f.fileno())
    for side in ("-wal", "-shm"):
        Path(f"{final}{side}").unlink(missing_ok=True)
    os.replace(tmp, final)


def _standing(data: Path, ids: list[str]) -> dict[str, tuple[int, int]]:
    """(complete, planned) trials of each participant, read without writing."""
    from ..study.session import active_trials
    from ..study.store import open_participant

    out = {}
    for pid in ids:
        with open_participant(data, pid, readonly=True) as st:
            trials = active_trials(st)
            out[pid] = (sum(t["status"] == "complete" for t in trials), len(trials))
    return out


def simulate_study(
    protocol_path: Path,
    n: int,
    data: Path,
    workers: int = 2,
    seed: int | None = None,
    engine: str = "local",
    scheduler: str | None = None,
    progress: IO[str] | None = None,
    cohort: Cohort = UNIFORM,
) -> dict:
    """Create and run N simulated participants of ``cohort``; returns counts and timings."""
    from ..study.locks import session_lock
    from ..study.session import next_step
    from ..study.store import open_participant

    data = Path(data)
    protocol, ids = _prepare(Path(protocol_path), n, data, seed, cohort)

    def finished(pid: str) -> bool:
        with open_participant(data, pid, readonly=True) as st:
            return next_step(st, protocol).kind == "done"

    todo = [pid for pid in ids if not finished(pid)]
    standing = _standing(data, ids)
    total = sum(p for _, p in standing.values())
    before = sum(c for c, _ in standing.values())
    bar = Progress(total, "simulate-study", progress, "trials", done=before)
    t0 = time.perf_counter()
    with executor(min(workers, max(len(todo), 1)), engine, scheduler) as pool:
        if engine == "local":  # workers write the stores in place; the bar reads them as they grow

            def poll() -> None:
                standing.update(_standing(data, [p for p in todo if standing[p][0] < standing[p][1]]))
                bar.update(sum(c for c, _ in standing.values()))

            results = run_jobs(pool, run_participant, [(str(data), pid) for pid in todo], poll=poll)
        else:

            def install(i: int, res: tuple[dict, bytes]) -> None:
                _install(data, todo[i], res[1])
                standing[todo[i]] = (res[0]["complete"], res[0]["trials"])
                bar.update(sum(c for c, _ in standing.values()))

            with ExitStack() as held:  # while a copy is out, no other session may write the original
                for pid in todo:
                    held.enter_context(session_lock(data, pid))
                jobs = [(protocol, (data / pid / "store.sqlite").read_bytes()) for pid in todo]
                results = [r[0] for r in run_jobs(pool, run_shipped, jobs, on_done=install)]
    wall = time.perf_counter() - t0
    standing = _standing(data, ids)
    bar.update(sum(c for c, _ in standing.values()))
    bar.close()
    return {
        "participants": len(ids),
        "run_now": len(todo),
        "skipped": len(ids) - len(todo),
        "trials": total,
        "complete": sum(c for c, _ in standing.values()),
        "trials_run": sum(c for c, _ in standing.values()) - before,
        "seconds": wall,
        "data": str(data),
        "results": results,
    }


def remove_virtual_study(data: Path) -> None:
    """Delete a directory that holds only a virtual study (used by the throughput benchmark)."""
    if not (Path(data) / MANIFEST).is_file():
        raise ConfigError(f"{data} is not a virtual study (no {MANIFEST}); not deleting it")
    shutil.rmtree(data)
