"""core.cache: where what is made once per machine is kept, and what it does on a read-only home."""

import os
import stat
import tempfile

import pytest

from experiment.core.cache import cache_dir


@pytest.fixture
def tmp(tmp_path, monkeypatch):
    """A temporary directory of the test's own, and a home cache that cannot be made (a file is in its way)."""
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv("HIL_CACHE", str(tmp_path / "a-file" / "cache"))
    return tmp_path / "tmp"


def test_hil_cache_is_the_cache_when_it_can_be_written(tmp_path, monkeypatch):
    monkeypatch.setenv("HIL_CACHE", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c" and (tmp_path / "c").is_dir() and list((tmp_path / "c").iterdir()) == []


def test_an_unwritable_cache_gives_this_users_own_directory_in_the_temporary_one(tmp):
    spare = tmp / f"hil-experiment-{os.getuid()}"
    assert cache_dir() == spare and stat.S_IMODE(spare.stat().st_mode) == 0o700


def test_a_spare_directory_others_can_write_to_is_never_used(tmp):
    """Someone else made it first, or opened it: a library loaded from it could be theirs."""
    spare = tmp / f"hil-experiment-{os.getuid()}"
    spare.mkdir()
    spare.chmod(0o777)
    own = cache_dir()
    assert own != spare and own.is_dir() and not own.is_relative_to(spare)
    assert stat.S_IMODE(own.stat().st_mode) == 0o700  # mkdtemp's
