"""A study's data directory: creating its participants, and what it remembers beyond their
stores — the secret the color keys are drawn from, and every id and counterbalancing index
ever given.

Both are written only under the directory's create lock (locks.create_lock). The secret is
made with the directory's first participant, readable by its owner only, and printed
nowhere: without it, nobody can recompute a key from the protocol and a participant's
trials (study.plan). The registry is append-only, so an id or index stays taken after its
participant's folder is moved out or deleted.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import tempfile
import time
from pathlib import Path

from .store import DEMOGRAPHICS_FILE, STORE_FILE, Store, check_id, participants
from .storefile import StoreError

SECRET_FILE = "study.secret"  # 32 random bytes, hex
REGISTRY_FILE = "registry.jsonl"  # one {"id", "index", "created_at"} per participant ever created


def study_secret(data: Path) -> bytes:
    """The directory's secret, made on first use (the caller holds the create lock)."""
    path = Path(data) / SECRET_FILE
    if not path.exists():
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_hex(32) + "\n")
            f.flush()
            os.fsync(f.fileno())
    try:
        secret = bytes.fromhex(path.read_text().strip())
    except (OSError, ValueError) as e:
        raise StoreError(f"{path}: not a study secret ({e}); restore it from the backup of the data directory") from e
    if len(secret) < 16:
        raise StoreError(f"{path}: the study secret is {len(secret)} bytes, expected 32; restore it from a backup")
    return secret


def given(data: Path) -> list[dict]:
    """Every participant the registry remembers, in the order they were created."""
    path = Path(data) / REGISTRY_FILE
    if not path.exists():
        return []
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            out.append({"id": str(row["id"]), "index": int(row["index"])})
        except (ValueError, KeyError, TypeError) as e:
            raise StoreError(
                f'{path}, line {n}: not a registry entry ({e}); expected {{"id": ..., "index": ...}} — '
                "repair the line (every id and index given must stay in it)"
            ) from e
    return out


def remember(data: Path, pid: str, index: int) -> None:
    """Add a participant to the registry, durably (the caller holds the create lock)."""
    line = json.dumps({"id": pid, "index": index, "created_at": time.time()}) + "\n"
    fd = os.open(Path(data) / REGISTRY_FILE, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.write(fd, line.encode())
        os.fsync(fd)
    finally:
        os.close(fd)


def create_participant(
    data: Path,
    protocol,
    pid: str | None = None,
    seed: int | None = None,
    index: int | None = None,
    demographics: dict | None = None,
    simulated: str = "",
    cohort: dict | None = None,
) -> str:
    """Create a participant: record, protocol and hash, plan, color key (apart), trials.

    Built in a temporary directory and renamed into place, so a participant exists
    either completely or not at all; an existing participant is never overwritten, and
    no id or index is given twice (study.registry). ``simulated``: "demo" or "virtual"
    for a simulated person; a virtual cohort's keys come in their public order, so that a
    virtual study is a pure function of its protocol and seed (sim.power). ``cohort``: the
    simulated people's cohort (core.cohort's mapping), kept with them: a resumed or shipped
    session draws them from it again; none, the uniform one."""
    from .locks import create_lock

    with create_lock(data):  # the next index and id are taken under the lock: never shared
        return _create(Path(data), protocol, pid, seed, index, demographics, simulated, cohort)


def _taken(data: Path) -> tuple[set[str], set[int]]:
    """The ids and indices given in ``data``: the registry's, and those of stores older than it."""

    ids, indices = set(), set()
    for row in given(data):
        ids.add(row["id"])
        indices.add(row["index"])
    for pid in participants(data):
        ids.add(pid)
        try:
            with Store(data / pid / STORE_FILE, readonly=True) as st:
                indices.add(int((st.meta("participant") or {})["index"]))
        except (StoreError, KeyError, TypeError, ValueError):
            continue  # damaged: its folder name stays taken; its index cannot be read
    return ids, indices


def _create(data: Path, protocol, pid, seed, index, demographics, simulated: str = "", cohort=None) -> str:
    from .plan import make_plan

    ids, indices = _taken(data)
    if index is None:
        index = max(indices, default=-1) + 1
    elif index in indices:
        raise ValueError(
            f"--index {index} was given to another participant of {data} (indices are never reused: "
            "two participants would share a plan and a color key); the next free one is "
            f"{max(indices, default=-1) + 1}"
        )
    if pid is None:
        pid = next(f"P{n:02d}" for n in range(1, 10_000) if f"P{n:02d}" not in ids)
    check_id(pid)
    final = data / pid
    if final.exists() or pid in ids:
        raise FileExistsError(
            f"participant '{pid}' already exists in {data} (or did: ids are never reused); choose another --id"
        )
    seed = protocol.seed if seed is None else seed
    trials, key = make_plan(protocol, index, seed, None if simulated == "virtual" else study_secret(data))
    tmp = Path(tempfile.mkdtemp(prefix=f".{pid}-", dir=data))
    try:
        with Store(tmp / STORE_FILE, create=True) as st:
            record = {"id": pid, "index": index, "seed": seed, "created_at": time.time()}
            st.set_meta("participant", {**record, "simulated": simulated} if simulated else record)
            st.set_meta("first_trial_number", 1)
            if cohort is not None:
                st.set_meta("cohort", cohort)
            st.set_meta(
                "protocol",
                {"study": protocol.study, "sha256": protocol.sha256, "path": protocol.path, "text": protocol.text},
            )
            st.set_meta(
                "plan", [{"index": t.index, "block": t.block, "scenario": t.scenario, "color": t.color} for t in trials]
            )
            with st.con:
                st.con.executemany("INSERT INTO color_key VALUES (?, ?)", list(key.items()))
            for t in trials:
                st.add_trial(st.new_trial_id(t.index, 1), t.index, 1, t.block, t.scenario, t.color, float(t.index))
        if demographics:
            (tmp / DEMOGRAPHICS_FILE).write_text(json.dumps(demographics, indent=2))
        for leftover in tmp.glob(f"{STORE_FILE}-*"):  # WAL side files of a closed store
            leftover.unlink()
        os.rename(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    remember(data, pid, index)
    return pid
