import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def run_cli(*args: str, check: bool = True, timeout: float = 600):
    """Run ``python -m experiment ARGS`` in a fresh interpreter, as a user would."""
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run(
        [sys.executable, "-m", "experiment", *args], capture_output=True, text=True, env=env, cwd=ROOT, timeout=timeout
    )
    if check and p.returncode != 0:
        raise AssertionError(f"exit {p.returncode}\nstdout:\n{p.stdout}\nstderr:\n{p.stderr}")
    return p


@pytest.fixture
def cli():
    return run_cli
