"""The session's face on the bus (docs/WIRE.md, "Session"): what it is doing, for the views;
the questionnaire item the participant's page shows; and what comes back — answers from
the page, acknowledged only once stored, and start/repeat/pause/quit from the monitor.

The session owns the store; the pages only ever see colors, instruction texts and items,
never the color key. ``PanelUI`` is the terminal UI with the panel beside it: the same
prompts and read-outs, answers taken from the page (or typed), commands from either.
"""

from __future__ import annotations

import queue
import secrets
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from ..core.outcome import TrialResult
from ..lab.terminal import LineReader
from ..wire import bus
from ..wire.messages import SESSION_COMMANDS, SESSION_PHASES, WireError, decode_json, encode_json, refused, trial_number
from .answers import check_answer, item_json, item_key, not_asked
from .console import TerminalUI, parse_answer, rerun_or_quit
from .protocol import Item, Protocol
from .store import TrialRow
from .trials import protocol_scene, trial_companions, trial_script

AS_TYPED = {"start": "", "repeat": "r", "pause": "p", "resume": "", "quit": "q"}  # a command as the terminal takes it
REPUBLISH = 1.0  # [s] state and questionnaire again, for views that (re)connect


class SessionPanel:
    """Publishes the session's state and questionnaire, serves answers and commands."""

    def __init__(self, s, rig: str, protocol: Protocol, participant: str, unblind: dict[str, str] | None = None):
        self.keys = bus.Keys(rig)
        self.protocol, self.participant = protocol, participant
        self.unblind = unblind  # color -> algorithm, only when the experimenter asked for it
        self._s = s
        self._state_pub = s.declare_publisher(self.keys.session_state)
        self._q_pub = s.declare_publisher(self.keys.session_questionnaire)
        self._progress_pub = s.declare_publisher(self.keys.session_progress)
        self._unblind_pub = s.declare_publisher(self.keys.session_unblinded) if unblind else None
        self._answers_in = s.declare_queryable(self.keys.session_answer, bus.fifo(64))
        self._commands_in = s.declare_queryable(self.keys.session_command, bus.fifo(64))
        self.answers: queue.Queue = queue.Queue()
        self.commands: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self._seq = 0
        self._state: dict[str, Any] = {"phase": "idle"}
        self._questionnaire: dict[str, Any] = {"item": None}
        self._progress: dict[str, Any] = {"participant": participant, "trials": [], "questionnaire": None}
        self._pending = None  # the page's query for the answer being stored
        self._listening: frozenset[str] = frozenset()  # the commands a prompt waits for now
        self._asked: dict | None = None  # the item the page is asked now; an answer to any other is refused
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="session-panel", daemon=True)
        self._thread.start()
        self.state("idle")

    # -- what the views see -------------------------------------------------------------------
    def state(self, phase: str, trial: TrialRow | None = None, instruction: str = "", **extra) -> None:
        """The session's phase: idle, preflight, joystick_check, instruction, trial, after_trial,
        paused, questionnaire or done; with the trial as the participant may know it."""
        assert phase in SESSION_PHASES, phase  # docs/schemas/session.schema.json lists them for the views
        p = self.protocol
        shown: dict[str, Any] | None = None
        if trial is not None:
            shown = {
                k: trial[k] for k in ("block", "scenario", "color", "attempt") if k in trial
            }  # no id: it names the participant
            if "idx" in trial:
                shown["number"] = trial_number(trial["idx"])
            shown.update({k: extra.pop(k) for k in ("done", "total") if k in extra})
        with self._lock:
            self._state = {
                "phase": phase,
                "study": p.study,  # never the participant's id: the page hears this (the monitor: progress)
                "trial": shown,
                "instruction": instruction,
                "scene": protocol_scene(p, trial["scenario"] if trial else None),  # the start request's own
                "script": trial_script(p, trial),
                "companions": trial_companions(p, trial),
                **extra,
            }
            if phase != "questionnaire":
                self._questionnaire = {"item": None}
        self._publish()

    def _publish(self) -> None:
        with self._lock:
            self._seq += 1
            state = {**self._state, "seq": self._seq, "elapsed": time.monotonic() - self._t0}
            q = {**self._questionnaire, "seq": self._seq}
            progress = {**self._progress, "seq": self._seq}
            trial = state.get("trial")
            secret = None
            if self.unblind and trial:  # the unblinded key has a publisher exactly when the key is given
                secret = {"seq": self._seq, "color": trial["color"], "algorithm": self.unblind.get(trial["color"], "")}
        self._state_pub.put(encode_json(state))
        self._q_pub.put(encode_json(q))
        self._progress_pub.put(encode_json(progress))
        if secret is not None and self._unblind_pub is not None:
            self._unblind_pub.put(encode_json(secret))

    def progress(self, **what) -> None:
        """For the monitor: ``trials`` (those done, as :func:`session.trials_done` lists them) and
        ``questionnaire`` (its title, block, answered and count; None between questionnaires)."""
        with self._lock:
            self._progress.update(what)
        self._publish()

    # -- answers from the page ----------------------------------------------------------------
    def ask(
        self,
        qid: str,
        title: str,
        block: int,
        item: Item,
        color: str,
        text: str,
        position: int,
        count: int,
        typed: Callable[[], str | None] | None = None,
    ):
        """Show one item on the page and wait for its answer (or, with ``typed``, a line
        typed in the terminal); invalid answers are refused with what is allowed."""
        # the nonce binds an answer to this asking of this item in this session: only who hears
        # the questionnaire (the participant's page) can answer it, and never a later one
        want = {"questionnaire": qid, "block": block, "item": item.id, "color": color, "nonce": secrets.token_hex(8)}
        with self._lock:
            self._asked = want
            self._questionnaire = {
                "nonce": want["nonce"],
                "questionnaire": qid,
                "title": title,
                "block": block,
                "item": item_json(item, color, text, self.protocol.answer_table),
                "position": position,
                "count": count,
            }
        self._publish()
        while True:
            if typed is not None and (line := typed()) is not None:
                try:
                    return parse_answer(item, line)
                except ValueError as e:
                    print(f"   ✗ {e}", flush=True)
                    continue
            try:
                msg, q = self.answers.get(timeout=0.05)
            except queue.Empty:
                continue
            if (why := not_asked(want, msg)) is not None:
                self._reply(q, refused("not_asked", why))
                continue
            try:
                value = check_answer(item, msg.get("value"))
            except ValueError as e:
                self._reply(q, refused("invalid_answer", str(e)))
                continue
            with self._lock:
                self._asked = None  # taken: a second answer to it is refused, never stored later
            self._pending = q
            return value

    def stored(self, key: str) -> None:
        """The answer is committed: only now does the page hear that it is saved."""
        q, self._pending = self._pending, None
        if q is not None:
            self._reply(q, {"ok": True, "stored": key})

    # -- the serving thread ---------------------------------------------------------------------
    def _serve(self) -> None:
        try:
            self._serving()
        except Exception:  # the bus session closed under us: the session is ending
            if not self._stop.is_set():
                raise

    def _serving(self) -> None:
        last = time.monotonic()
        while not self._stop.is_set():
            busy = False
            while (q := self._commands_in.try_recv()) is not None:
                busy = True
                msg = self._decode(q)
                if msg is None:
                    continue
                cmd = msg.get("command")
                if cmd not in SESSION_COMMANDS:
                    allowed = ", ".join(SESSION_COMMANDS)
                    self._reply(q, refused("unknown_command", f"unknown command {cmd!r}; allowed: {allowed}"))
                    continue
                with self._lock:  # one press, one action: a second one finds nobody listening
                    listening, taken = self._listening, cmd in self._listening
                    if taken:
                        self._listening = frozenset()
                if not taken:
                    waits = ", ".join(c for c in SESSION_COMMANDS if c in listening) or "no command"
                    phase = self._state.get("phase", "")
                    self._reply(q, refused("not_now", f"{cmd}: not now; the session ({phase}) waits for {waits}"))
                    continue
                if cmd == "repeat" and (wrong := self._not_the_last(msg.get("trial"))):
                    with self._lock:
                        self._listening = listening  # refused: the prompt still waits
                    self._reply(q, refused("wrong_trial", wrong))
                    continue
                self.commands.put(cmd)
                self._reply(q, {"ok": True, "command": cmd})
            while (q := self._answers_in.try_recv()) is not None:
                busy = True
                msg = self._decode(q)
                if msg is None:
                    continue
                with self._lock:
                    asked = self._asked
                if (why := not_asked(asked, msg)) is not None:  # out of its phase: refused now
                    self._reply(q, refused("not_asked", why))
                    continue
                self.answers.put((msg, q))
            if time.monotonic() - last >= REPUBLISH:
                last = time.monotonic()
                self._publish()
            if not busy:
                time.sleep(0.01)

    def _not_the_last(self, trial) -> str:
        """Why a repeat does not name the trial it would repeat (the last that ended), or ''."""
        with self._lock:
            done = self._progress.get("trials") or []
        last = done[-1]["number"] if done else None
        if trial is not None and trial == last:
            return ""
        return f'repeat: name the trial it repeats ("trial": {last}, the last that ended); this one names {trial!r}'

    def listen(self, commands=()) -> None:
        """The monitor's commands the session waits for now; any other (or a second press) is refused."""
        with self._lock:
            self._listening = frozenset(commands)

    def _decode(self, q) -> dict | None:
        try:
            return decode_json(q.payload.to_bytes() if q.payload is not None else b"")
        except WireError as e:
            self._reply(q, refused("malformed", f"not a valid message: {e}"))
            return None

    def _reply(self, q, reply: dict) -> None:
        try:
            q.reply(q.key_expr, encode_json(reply))
        except Exception:  # the asker gave up (a timeout): it sees the state and asks again
            pass
        finally:
            q.drop()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for q in (self._answers_in, self._commands_in):
            q.undeclare()


# -- the terminal, with the panel beside it --------------------------------------------------------


class PanelUI(TerminalUI):
    """The experimenter's terminal, mirrored on the bus: each prompt is also answered by the
    monitor's buttons; questionnaire items go to the participant's page (``answers="browser"``,
    typing in the terminal still works) or are typed (``"terminal"``).

    ``auto_start`` starts each trial by itself once ``instruction_time`` [s] has shown the
    instruction (demos and rehearsals with a simulated participant)."""

    def __init__(
        self,
        protocol: Protocol,
        panel: SessionPanel,
        answers: str = "browser",
        auto_start: bool = False,
        instruction_time: float = 0.0,
        reader: LineReader | None = None,
        out=sys.stdout,
    ):
        self.reader = reader
        super().__init__(protocol, input_fn=self._next_input, out=out, auto_start=False)
        self.panel, self.answers = panel, answers
        self.auto, self.instruction_time = auto_start, instruction_time
        self._trial: dict | None = None
        self._q: tuple[str, str, int, int, int] = ("", "", 0, 0, 0)

    def _next_input(self, prompt: str) -> str:
        """A line from the terminal or a command from the monitor, whichever comes first."""
        print(prompt, end="", file=self.out, flush=True)
        self.panel.listen(SESSION_COMMANDS)
        try:
            while True:
                try:
                    cmd = self.panel.commands.get(timeout=0.05)
                    print(f"[monitor: {cmd}]", file=self.out, flush=True)
                    return AS_TYPED[cmd]
                except queue.Empty:
                    pass
                if self.reader is not None and (line := self.reader.poll()) is not None:
                    return line
        finally:
            self.panel.listen()

    def before_trial(self, t: TrialRow, done: int, total: int, instruction: str, elapsed: float) -> str:
        self._trial = {**t, "done": done, "total": total}
        self.panel.state("instruction", trial=t, instruction=instruction, done=done, total=total)
        if self.auto:
            self._header(t, done, total, instruction, elapsed)
            deadline = time.monotonic() + self.instruction_time
            try:
                while time.monotonic() < deadline:  # the monitor may still pause, repeat or quit
                    self.panel.listen(("pause", "repeat", "quit"))
                    try:
                        cmd = self.panel.commands.get(timeout=0.05)
                    except queue.Empty:
                        continue
                    if cmd in ("repeat", "quit"):
                        return cmd
                    if cmd == "pause":
                        self.panel.state("paused", trial=t, done=done, total=total)
                        self.panel.listen(("resume", "start"))
                        self.panel.commands.get()
            finally:
                self.panel.listen()
            action = "start"
        else:
            action = super().before_trial(t, done, total, instruction, elapsed)
        if action == "start":
            self.panel.state("trial", trial=t, done=done, total=total)
        return action

    def after_abort(self, t: TrialRow) -> str:
        if not (self.auto or self.auto_start):
            return "rerun"  # the next attempt's own prompt asks
        if self.reader is None:  # a session that never asked before asks now (the monitor may answer too)
            self.reader = LineReader()
        return rerun_or_quit(self._next_input)

    def paused(self, t: TrialRow, on: bool) -> None:
        self.panel.state("paused" if on else "instruction", trial=t, **self._counts())

    def after_trial(self, t: TrialRow, result: TrialResult) -> None:
        super().after_trial(t, result)
        self.panel.state(
            "after_trial",
            trial=t,
            **self._counts(not result.end.startswith("aborted")),
            end=result.end,
        )

    def _counts(self, plus: int = 0) -> dict:
        n = self._trial or {}
        return {"done": n.get("done", 0) + plus, "total": n.get("total", 0)}

    def trials_done(self, trials: list[dict]) -> None:
        self.panel.progress(trials=trials, questionnaire=None)

    def questionnaire_start(self, q, block: int, n: int) -> None:
        super().questionnaire_start(q, block, n)
        self._q = (q.id, q.title, block, 0, n)
        self.panel.state("questionnaire", questionnaire=q.id, block=block)
        self.panel.progress(questionnaire={"title": q.title, "block": block, "answered": 0, "count": n})

    def answer(self, item: Item, color: str, text: str, block: int):
        qid, title, b, done, n = self._q
        self._q = (qid, title, b, done + 1, n)
        if self.answers != "browser":
            return super().answer(item, color, text, block)
        typed = self.reader.poll if self.reader is not None else None
        hint = " (or type it here)" if typed else ""
        self.say(f"   {text}  … the participant answers in the browser{hint}")
        value = self.panel.ask(qid, title, block, item, color, text, done + 1, n, typed=typed)
        self.say(f"     → {value}")
        return value

    def answered(self, item: Item, color: str, value) -> None:
        self.panel.stored(item_key(item, color))
        _, title, block, done, n = self._q
        self.panel.progress(questionnaire={"title": title, "block": block, "answered": done, "count": n})

    def finished(self, result: str) -> None:
        self.panel.state("done" if result == "done" else "idle")
