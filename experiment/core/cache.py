"""Where the rig keeps what it makes once per machine: compiled NLPs (algorithms/iampdm_nlp.py)
and LSL's machine-scope configuration (lab/lsl.py)."""

from __future__ import annotations

import atexit
import functools
import os
import shutil
import stat
import tempfile
from pathlib import Path


def cache_dir() -> Path:
    """``$HIL_CACHE``, else ``~/.cache/hil-experiment``. Where that cannot be written (a read-only
    home): this user's directory in the temporary one, if no one else can write to it (a library is
    loaded from it); else a directory of this process's own. Never a reason to fail."""
    home = Path(os.environ.get("HIL_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "hil-experiment"))
    if _writable(home):
        return home
    spare = Path(tempfile.gettempdir()) / f"hil-experiment-{os.getuid()}"
    try:
        spare.mkdir(mode=0o700, exist_ok=True)
        st = spare.lstat()
        if stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o022 and _writable(spare):
            return spare
    except OSError:
        pass
    return _own_dir()


def _writable(d: Path) -> bool:
    probe = d / f".probe.{os.getpid()}"
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe.touch()
        probe.unlink()
    except OSError:
        return False
    return True


@functools.cache
def _own_dir() -> Path:
    """One per process, removed when it exits."""
    d = Path(tempfile.mkdtemp(prefix="hil-experiment-"))
    atexit.register(shutil.rmtree, d, True)
    return d
