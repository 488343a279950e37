"""Where many closed-loop runs execute: a local process pool (the default), or a Dask
cluster when one machine is not enough.

Both are ``concurrent.futures`` executors, so virtual studies, tuning and power analyses
submit the same jobs either way. Dask was chosen by measurement (README, "Beyond one
machine"): it starts in about a second, installs in ~30 MB of pure Python, and a worker
on another machine is one command (``dask worker tcp://HOST:8786``). Every worker builds
its own CasADi solver (IPOPT/MUMPS is not thread-safe, NOTES.md), so Dask workers run one
thread each.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import IO, Any

ENGINES = ("local", "dask")


def _worker_init() -> None:
    """Die with the parent: a ``kill -9`` of the command must not leave workers writing on."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6").prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass


@contextmanager
def executor(workers: int, engine: str = "local", scheduler: str | None = None) -> Iterator[Executor]:
    """An executor of ``workers`` processes here, or of a Dask cluster.

    ``engine="dask"`` with ``scheduler`` (``tcp://host:8786``) uses that cluster's workers;
    without it, a local Dask cluster of ``workers`` single-threaded processes on 127.0.0.1
    (no dashboard) is started and stopped around the block."""
    if workers < 1:
        raise ValueError(f"--workers {workers}: expected at least 1")
    if engine not in ENGINES:
        raise ValueError(f"--engine {engine!r}: allowed: {', '.join(ENGINES)}")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # bit-exact solves (NOTES.md, determinism)
    if engine == "local":
        with ProcessPoolExecutor(max_workers=workers, initializer=_worker_init) as pool:
            yield pool
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise RuntimeError("--engine dask needs Dask: pip install -e '.[cluster]'") from None
    if scheduler:
        with Client(scheduler, timeout=30) as client:
            yield client.get_executor(pure=False)
        return
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=40,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client.get_executor(pure=False)


def run_jobs(
    pool: Executor,
    fn: Callable[..., Any],
    jobs: Iterable[tuple],
    on_done: Callable[[int, Any], None] | None = None,
    poll: Callable[[], None] | None = None,
    every: float = 0.5,
) -> list[Any]:
    """``fn(*job)`` for every job on ``pool``; results in job order.

    ``on_done(i, result)`` runs in this process as each job finishes, ``poll()`` every
    ``every`` seconds while jobs run (progress bars). A failed job raises here."""
    futures: dict[Future, int] = {pool.submit(fn, *job): i for i, job in enumerate(jobs)}
    results: list[Any] = [None] * len(futures)
    pending = set(futures)
    try:
        while pending:
            done, pending = wait(pending, timeout=every, return_when=FIRST_COMPLETED)
            for f in done:
                results[futures[f]] = f.result()
                if on_done is not None:
                    on_done(futures[f], results[futures[f]])
            if poll is not None:
                poll()
    except BaseException:
        for f in pending:
            f.cancel()
        raise
    return results


class Progress:
    """A one-line progress bar with rate and ETA on a terminal; a line every few seconds elsewhere."""

    def __init__(self, total: int, label: str, out: IO[str] | None, unit: str = "", done: int = 0):
        self.total, self.label, self.out, self.unit = total, label, out, unit
        self.start_done, self.done = done, done
        self.t0 = self.last = time.monotonic()
        self.shown = -1
        self.tty = bool(out is not None and getattr(out, "isatty", lambda: False)())

    def update(self, done: int, note: str = "") -> None:
        self.done = done
        now = time.monotonic()
        if (
            self.out is None
            or done == self.shown
            or (now - self.last < (0.2 if self.tty else 10.0) and done < self.total)
        ):
            return
        self.last, self.shown = now, done
        elapsed, fresh = now - self.t0, done - self.start_done
        eta = (self.total - done) * elapsed / fresh if fresh > 0 else float("nan")
        width = 24
        fill = int(width * done / self.total) if self.total else width
        unit = f" {self.unit}" if self.unit else ""
        line = (
            f"{self.label} ▕{'█' * fill}{'░' * (width - fill)}▏ {done}/{self.total}{unit}"
            f" · {_clock(elapsed)} elapsed · ETA {_clock(eta)}{' · ' + note if note else ''}"
        )
        end = "\n" if not self.tty or done >= self.total else ""
        print(("\r\033[K" if self.tty else "") + line, end=end, file=self.out, flush=True)

    def close(self) -> None:
        if self.out is not None and self.tty and self.done < self.total:
            print(file=self.out, flush=True)


def _clock(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "–:––"
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
