"""The experimenter's terminal: what comes next, the instruction to read out, and the
questionnaires typed in with validation per item (for paper-and-pencil labs and until
the browser view takes them)."""

from __future__ import annotations

import sys
from collections.abc import Callable

import numpy as np

from ..core.outcome import TrialResult
from ..wire.messages import trial_number
from .protocol import Item, Protocol, Questionnaire
from .store import TrialRow


def parse_answer(item: Item, raw: str):
    """A typed answer as stored, or ValueError saying what is allowed."""
    raw = raw.strip()
    if item.type == "scale":
        try:
            v = int(raw)
        except ValueError:
            raise ValueError(f"type a whole number from {item.min} to {item.max}") from None
        if not item.min <= v <= item.max:
            raise ValueError(f"type a whole number from {item.min} to {item.max}")
        return v
    if item.type == "choice":
        options = list(item.options)
        if raw.isdigit() and 1 <= int(raw) <= len(options):
            return options[int(raw) - 1]
        if raw.lower() in [o.lower() for o in options]:
            return options[[o.lower() for o in options].index(raw.lower())]
        raise ValueError(f"type one of {', '.join(options)} (or 1-{len(options)})")
    return raw


RERUN_PROMPT = "   trial aborted — [Enter] re-run   q: quit (resume later) > "


def rerun_or_quit(input_fn: Callable[[str], str]) -> str:
    """Ask whether to run an aborted trial again: "rerun" or "quit"."""
    while True:
        a = input_fn(RERUN_PROMPT).strip().lower()
        if a in ("", "s", "start", "r", "rerun"):
            return "rerun"
        if a in ("q", "quit"):
            return "quit"


class TerminalUI:
    """Prompts on a terminal: Enter to start a trial, r to repeat the last, q to quit."""

    def __init__(self, protocol: Protocol, input_fn: Callable[[str], str] = input, out=None, auto_start: bool = False):
        self.p, self.input = protocol, input_fn
        self.out = sys.stdout if out is None else out  # the stdout of now, not of import time
        self.auto_start = auto_start  # --yes: trials start without Enter; answers are still typed

    def say(self, text: str = "") -> None:
        print(text, file=self.out, flush=True)

    def _header(self, t: TrialRow, done: int, total: int, instruction: str, elapsed: float) -> None:
        m, s = divmod(int(elapsed), 60)
        self.say(
            f"\n── trial {trial_number(t['idx'])} · {done} of {total} done · block {t['block']} · {t['scenario']} · "
            f"color {t['color'].upper()} · attempt {t['attempt']} · elapsed {m:02d}:{s:02d}"
        )
        self.say(f"   read out: “{instruction}”")

    def before_trial(self, t: TrialRow, done: int, total: int, instruction: str, elapsed: float) -> str:
        self._header(t, done, total, instruction, elapsed)
        if self.auto_start:
            return "start"
        while True:
            a = self.input("   [Enter] start   r: repeat the last trial   p: pause   q: quit (resume later) > ")
            a = a.strip().lower()
            if a in ("", "s", "start"):
                return "start"
            if a in ("r", "repeat"):
                return "repeat"
            if a in ("q", "quit"):
                return "quit"
            if a in ("p", "pause"):
                self.paused(t, True)
                self.input("   paused — press Enter when the participant is ready > ")
                self.paused(t, False)
                continue
            self.say("   (Ctrl-C during a trial aborts it; it is then run again)")

    def paused(self, t: TrialRow, on: bool) -> None:
        """The session pauses before trial ``t`` (or goes on)."""

    def after_abort(self, t: TrialRow) -> str:
        """Ctrl-C aborted trial ``t``: "rerun" (its next attempt comes next) or "quit". Trials that
        wait for Enter ask at their own prompt; trials that start by themselves ask here, so
        that an abort never starts the next attempt unasked."""
        if not self.auto_start:
            return "rerun"
        return rerun_or_quit(self.input)

    def answered(self, item: Item, color: str, value) -> None:
        """The answer to ``item`` is committed to the store."""

    def finished(self, result: str) -> None:
        """The session ends: "done" or "quit"."""

    def trials_done(self, trials: list[dict]) -> None:
        """The attempts that ended so far (the monitor lists them; the terminal printed each)."""

    def after_trial(self, t: TrialRow, result: TrialResult) -> None:
        te = result.metrics.get("T_end")
        flags = f", flags: {', '.join(result.flags)}" if result.flags else ""
        te_s = f"{te:.1f} s" if isinstance(te, float) and np.isfinite(te) else "n/a"
        self.say(f"   {result.end}: T_end {te_s}, {result.ticks} ticks stored{flags}")

    def questionnaire_start(self, q: Questionnaire, block: int, n: int) -> None:
        where = f"after block {block}" if block else "at the end"
        self.say(f"\n── {q.title} ({where}): {n} answers to enter")
        if self.p.answer_table:
            self.say(
                "   answer table: "
                + "; ".join(f"{a}-{b} {label}" if a != b else f"{a} {label}" for a, b, label in self.p.answer_table)
            )

    def answer(self, item: Item, color: str, text: str, block: int):
        hint = {
            "scale": f"[{item.min}-{item.max}]",
            "choice": "[" + " / ".join(item.options) + "]",
            "text": "[free text]",
        }[item.type]
        while True:
            raw = self.input(f"   {text} {hint} > ")
            try:
                return parse_answer(item, raw)
            except ValueError as e:
                self.say(f"   ✗ {e}")


class AutoUI(TerminalUI):
    """No prompts: trials start at once and the simulated participant answers
    (``--inputs sim``); ``pace`` [s] stands for the time a person takes per answer."""

    def __init__(self, protocol: Protocol, store, out=None, pace: float = 0.0, quiet: bool = False):
        super().__init__(protocol, out=out)
        self.store, self.pace, self.quiet = store, pace, quiet

    def say(self, text: str = "") -> None:
        if not self.quiet:
            super().say(text)

    def before_trial(self, t, done, total, instruction, elapsed) -> str:
        self.say(
            f"trial {trial_number(t['idx']):2d} · {done:2d}/{total} done · block {t['block']} · "
            f"{t['scenario']:17s} · {t['color']:5s} · attempt {t['attempt']}"
        )
        return "start"

    def after_trial(self, t, result) -> None:
        if not self.quiet:
            super().after_trial(t, result)

    def after_abort(self, t) -> str:
        return "quit"  # no one at a prompt: stop, and resume later

    def answer(self, item: Item, color: str, text: str, block: int):
        from ..core.answers import draw_rater, questionnaire_answer
        from .session import stored_cohort

        if self.pace:
            import time

            time.sleep(self.pace)
        p = self.store.meta("participant")
        rater = draw_rater([int(p["seed"]), int(p["index"])], stored_cohort(self.store))
        value = questionnaire_answer(item, color, block, self.store.trials(), int(p["seed"]) + int(p["index"]), rater)
        self.say(f"   {text} → {value}")
        return value
