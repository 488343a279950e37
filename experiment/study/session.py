"""The session: what comes next for a participant, and running it — trials on the
loop, questionnaires between blocks — so that a crash at any instant loses nothing.

The state lives in the store alone. ``next_step`` reads it: the first trial of the
session order whose latest attempt is not complete, else a questionnaire that is due,
else done. A trial left ``running`` by a crash is marked ``aborted`` and gets a new
attempt; an answer is committed the moment it is given and never asked again.
"""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any
from typing import Protocol as Interface  # typing's: a Protocol here is the study's

from ..core.cohort import UNIFORM, Cohort, cohort_from
from ..core.metrics import METRICS
from ..core.outcome import TrialResult, aborted_end
from ..core.params import ConfigError, Source
from ..lab.children import Terminated
from ..wire.messages import trial_number
from .protocol import Protocol
from .store import COMPANION_FIELDS, TICK_FIELDS, Store, TrialRow
from .trials import simulate_group_trial, trial_request

if TYPE_CHECKING:
    pass


@dataclass(frozen=True)
class Step:
    kind: str  # trial, questionnaire, done
    trial: TrialRow | None = None
    questionnaire: str | None = None
    block: int = 0  # the block a questionnaire follows; 0 for the final one


def active_trials(store: Store) -> list[TrialRow]:
    """The latest attempt of each planned trial, in session order (invalid ones left out)."""
    latest: dict[int, TrialRow] = {}
    for t in store.trials():
        if t["idx"] not in latest or t["attempt"] > latest[t["idx"]]["attempt"]:
            latest[t["idx"]] = t
    return sorted((t for t in latest.values() if t["status"] != "invalid"), key=lambda t: t["run_order"])


def questionnaire_done(store: Store, protocol: Protocol, qid: str, block: int) -> bool:
    return not pending_items(store, protocol, qid, block)


def pending_items(store: Store, protocol: Protocol, qid: str, block: int) -> list[tuple[Any, str, str]]:
    """(item, color, text) still unanswered in questionnaire ``qid`` after ``block``."""
    done = {(a["item"], a["color"]) for a in store.answers() if a["questionnaire"] == qid and a["block"] == block}
    return [
        (it, c, text)
        for it in protocol.questionnaires[qid].items
        for c, text in it.texts(protocol.colors)
        if (it.id, c) not in done
    ]


def next_step(store: Store, protocol: Protocol) -> Step:
    trials = active_trials(store)
    for b, block in enumerate(protocol.blocks, start=1):
        for t in trials:
            if t["block"] == b and t["status"] != "complete":
                return Step("trial", trial=t)
        if block.questionnaire and not questionnaire_done(store, protocol, block.questionnaire, b):
            return Step("questionnaire", questionnaire=block.questionnaire, block=b)
    final = protocol.final_questionnaire
    if final and not questionnaire_done(store, protocol, final, 0):
        return Step("questionnaire", questionnaire=final, block=0)
    return Step("done")


def recover(store: Store) -> list[str]:
    """Trials a crash left running become aborted, with a fresh attempt to run."""
    out = []
    for t in active_trials(store):
        if t["status"] == "running":
            store.set_trial(t["trial_id"], "aborted", end_reason="interrupted", ended_at=time.time())
            store.add_event("trial_interrupted", t["trial_id"])
            out.append(t["trial_id"])
    return out


def retry(store: Store, t: TrialRow) -> TrialRow:
    """A new attempt of an aborted trial, in the same place of the session."""
    attempt = max(x["attempt"] for x in store.trials() if x["idx"] == t["idx"]) + 1
    tid = store.new_trial_id(t["idx"], attempt)
    store.add_trial(tid, t["idx"], attempt, t["block"], t["scenario"], t["color"], t["run_order"])
    return store.trial(tid)


def repeat(store: Store, t: TrialRow, reason: str = "repeat") -> TrialRow:
    """Mark a completed trial invalid and append a new one to the end of its scenario."""
    store.set_trial(t["trial_id"], "invalid", end_reason=reason)
    same = [x for x in store.trials() if x["block"] == t["block"] and x["scenario"] == t["scenario"]]
    idx = max(x["idx"] for x in store.trials()) + 1
    order = max(x["run_order"] for x in same) + 1e-3
    tid = store.new_trial_id(idx, 1)
    store.add_trial(tid, idx, 1, t["block"], t["scenario"], t["color"], order)
    store.add_event("trial_repeated", t["trial_id"], replaced_by=tid, reason=reason)
    return store.trial(tid)


def progress(store: Store, protocol: Protocol) -> tuple[int, int]:
    trials = active_trials(store)
    return sum(t["status"] == "complete" for t in trials), len(trials)


def trials_done(store: Store) -> list[dict]:
    """Every attempt that ended, in session order: what the experimenter's monitor lists."""
    return [
        {
            "number": trial_number(t["idx"]),
            "attempt": t["attempt"],
            "scenario": t["scenario"],
            "color": t["color"],
            "status": t["status"],
            "end": t["end_reason"] or "",
            "T_end": t["T_end"] if t["T_end"] is not None and math.isfinite(t["T_end"]) else None,
            "flags": t["flags"],
        }
        for t in store.trials()
        if t["status"] in ("complete", "aborted", "invalid")
    ]


def participant_protocol(store: Store) -> Protocol:
    """The participant's protocol, checked against the hash stored at creation: a study
    whose protocol or parameter files changed mid-way must not go on unnoticed."""
    from .protocol import load_protocol

    meta = store.meta("protocol")
    path = Path(meta["path"])
    if not path.is_file():
        raise FileNotFoundError(f"the participant's protocol {path} is gone (study {meta['study']})")
    p = load_protocol(path)
    if p.sha256 != meta["sha256"]:
        raise ConfigError(
            f"{path} (or a parameter file it names) changed since this participant was created: "
            f"sha256 {p.sha256[:12]} != {meta['sha256'][:12]}; restore it, or create a new participant"
        )
    return p


def standing(store: Store) -> dict:
    """Where a participant stands, for listings."""

    p, meta = store.meta("participant"), store.meta("protocol")
    trials = store.trials()
    try:
        step = next_step(store, participant_protocol(store))
        if step.kind == "trial":
            assert step.trial is not None
            nxt = f"trial {step.trial['trial_id']}"
        else:
            nxt = f"questionnaire {step.questionnaire}" if step.kind == "questionnaire" else "done"
    except (ConfigError, FileNotFoundError) as e:
        nxt = f"(protocol: {e})"
    return {
        "id": p["id"],
        "index": p["index"],
        "study": meta["study"],
        "complete": sum(t["status"] == "complete" for t in trials),
        "trials": len({t["idx"] for t in trials if t["status"] != "invalid"}),
        "answers": len(store.answers()),
        "next": nxt,
    }


def free_disk_ok(path: Path, need: int = 500 * 2**20) -> tuple[bool, str]:
    free = shutil.disk_usage(path).free
    return free >= need, f"free disk {free / 2**30:.1f} GiB in {path} (need {need / 2**20:.0f} MiB)"


# -- executing a trial ---------------------------------------------------------------------------


def stored_cohort(store: Store) -> Cohort:
    """The cohort a virtual participant was drawn from (meta ``cohort``; none kept: the uniform one)."""
    kept = store.meta("cohort")
    return UNIFORM if kept is None else cohort_from(kept, Source(f"{store.path}: meta cohort", {}))


class SimExecutor:
    """``--clock sim``: the trial in this process, as fast as the machine allows, through
    the same loop step; the simulated participant stands in for the devices."""

    batch = 90

    def __init__(self, protocol: Protocol):
        self.protocol = protocol

    def run(self, store: Store, key: dict[str, str], t: TrialRow) -> TrialResult:
        p = store.meta("participant")
        seed, index, cohort = int(p["seed"]), int(p["index"]), stored_cohort(store)
        recs, result, rows = simulate_group_trial(self.protocol, key, t, seed, index, cohort)
        for i in range(0, len(recs), self.batch):
            store.add_ticks(t["trial_id"], TICK_FIELDS, recs[i : i + self.batch])
        if rows:  # a trial of several pedestrians: their rows, as a loop node's batches bring them
            store.add_companion_ticks(t["trial_id"], COMPANION_FIELDS, rows)
        return result


def aborted(reason: str) -> TrialResult:
    """The result of an attempt that was stopped before its end."""
    return TrialResult(aborted_end(reason), {}, (), 0)


def finish_trial(store: Store, t: TrialRow, result: TrialResult) -> None:
    """Store a trial's outcome: complete, or aborted with a new attempt to follow."""
    m = result.metrics
    fields: dict[str, Any] = {
        "ended_at": time.time(),
        "end_reason": result.end,
        "flags": result.flags,
        "ticks": result.ticks,
    }
    fields |= {name: m.get(name) for name in METRICS}
    store.set_trial(t["trial_id"], result.status, **fields)
    store.add_event(
        "trial_stored",
        t["trial_id"],
        end=result.end,
        T_end=None if m.get("T_end") is None or math.isnan(m["T_end"]) else m["T_end"],
    )


# -- the session loop --------------------------------------------------------------------------


class Executor(Interface):
    """Where a trial runs: in this process (:class:`SimExecutor`) or on a loop node (study.live's)."""

    def run(self, store: Store, key: dict[str, str], t: TrialRow) -> TrialResult: ...


class SessionUI(Interface):
    """What the session tells and asks the experimenter and the participant (study.console, study.panel)."""

    def trials_done(self, trials: list[dict]) -> None: ...
    def finished(self, result: str) -> None: ...
    def questionnaire_start(self, q: Any, block: int, n: int) -> None: ...
    def answer(self, item: Any, color: str, text: str, block: int) -> Any: ...
    def answered(self, item: Any, color: str, value: Any) -> None: ...
    def before_trial(self, t: TrialRow, done: int, total: int, instruction: str, elapsed: float) -> str: ...
    def after_trial(self, t: TrialRow, result: TrialResult) -> None: ...
    def after_abort(self, t: TrialRow) -> str: ...


def run_session(
    store: Store, protocol: Protocol, executor: Executor, ui: SessionUI, say: Callable[[str], None] = print
) -> str:
    """Run the participant's session from wherever it stands; returns "done" or "quit"."""
    for tid in recover(store):
        say(f"resuming: trial {tid} was interrupted; it is aborted and will be run again")
    key = store.color_key()
    t0 = time.monotonic()
    while True:
        step = next_step(store, protocol)
        ui.trials_done(trials_done(store))
        if step.kind == "done":
            k, n = progress(store, protocol)
            say(f"session complete: {k} of {n} trials, all questionnaires answered")
            ui.finished("done")
            return "done"
        if step.kind == "questionnaire":
            assert step.questionnaire is not None
            q = protocol.questionnaires[step.questionnaire]
            items = pending_items(store, protocol, step.questionnaire, step.block)
            ui.questionnaire_start(q, step.block, len(items))
            for item, color, text in items:
                value = ui.answer(item, color, text, step.block)
                store.add_answer(q.id, step.block, item.id, color, value)  # committed the moment it is given
                ui.answered(item, color, value)
            continue
        t = step.trial
        assert t is not None
        if t["status"] == "aborted":
            t = retry(store, t)
        k, n = progress(store, protocol)
        action = ui.before_trial(t, k, n, protocol.scenarios[t["scenario"]].instruction, time.monotonic() - t0)
        if action == "quit":
            say("stopped; run the same command again to resume here")
            ui.finished("quit")
            return "quit"
        if action == "repeat":
            done = [x for x in active_trials(store) if x["status"] == "complete"]
            if done:
                new = repeat(store, done[-1], "experimenter")
                was, now = trial_number(done[-1]["idx"]), trial_number(new["idx"])
                say(f"trial {was} ({done[-1]['trial_id']}) marked invalid; its repeat, trial {now}, ends its scenario")
            continue
        store.set_trial(t["trial_id"], "running", started_at=time.time())
        store.set_request(t["trial_id"], trial_request(protocol, key, t))  # what replay rebuilds the trial from
        try:
            result = executor.run(store, key, t)
        except Terminated:  # SIGTERM ends the session; the attempt is stored as aborted, to run again
            finish_trial(store, t, aborted("session_ended"))
            raise
        except KeyboardInterrupt:  # Ctrl-C aborts this attempt, and the experimenter says what next
            finish_trial(store, t, aborted("experimenter"))
            ui.after_trial(t, aborted("experimenter"))
            if ui.after_abort(t) == "quit":
                say("stopped; run the same command again to resume here")
                ui.finished("quit")
                return "quit"
            continue
        finish_trial(store, t, result)
        ui.after_trial(t, result)
