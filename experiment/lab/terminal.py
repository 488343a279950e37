"""The experimenter's terminal, read without blocking a loop that also serves other inputs."""

from __future__ import annotations

import queue
import sys
import threading
from collections.abc import Iterable


class LineReader:
    """Lines typed in the terminal, read by one background thread, so that a prompt can also
    be answered from the monitor; None once the terminal is closed."""

    def __init__(self, stream: Iterable[str] | None = None):
        self.lines: queue.Queue[str | None] = queue.Queue()
        self._stream = stream or sys.stdin
        threading.Thread(target=self._read, name="terminal", daemon=True).start()

    def _read(self) -> None:
        for line in self._stream:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def poll(self) -> str | None:
        try:
            line = self.lines.get_nowait()
        except queue.Empty:
            return None
        if line is None:
            raise EOFError("the terminal was closed")
        return line
