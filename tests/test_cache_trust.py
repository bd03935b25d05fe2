"""Shared machines (issue 18, N3): a cache folder another local user could have written is
never used, and nothing in it is unpickled.

The hostile user plants ``<tmp>/rvmodel-cache-<uid>`` (the fallback's name) before the victim
starts, with a numba index file whose unpickling writes a file. As root the folder is
really given to another uid (12345); as an ordinary user the victim's process is told it
is another uid (``os.getuid`` patched before rvmodel is imported), which is the same check.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from rvmodel import _jit

HOSTILE_UID = 12345


class _Payload:
    """Unpickling this writes ``path`` (what a planted index would do as the victim)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _plant_index(folder: Path, pwned: Path) -> Path:
    """A numba-looking index file (numba's version pickle, then the hostile one)."""
    folder.mkdir(parents=True, exist_ok=True)
    index = folder / "rvmodel" / "fluid._cell-251.py312.nbi"
    index.parent.mkdir(parents=True, exist_ok=True)
    index.write_bytes(pickle.dumps("0.68.1") + pickle.dumps(_Payload(pwned)))
    return index


def _give_away(path: Path, env: dict) -> None:
    """Make ``path`` (recursively) another user's: chown as root, else pretend to the victim."""
    if os.geteuid() == 0:
        for root, dirs, files in os.walk(path):
            for name in dirs + files:
                os.lchown(os.path.join(root, name), HOSTILE_UID, HOSTILE_UID)
        os.lchown(path, HOSTILE_UID, HOSTILE_UID)
    else:
        env["RVMODEL_TEST_FAKE_UID"] = str(os.getuid() + 1)


# the victim: with RVMODEL_TEST_FAKE_UID, this process believes it runs as that uid (and its
# tmp folder name follows it), so that the files the test wrote are "another user's"
_VICTIM = """
import os, sys
fake = os.environ.get("RVMODEL_TEST_FAKE_UID")
if fake:
    os.getuid = lambda: int(fake)
from rvmodel import _jit
print(_jit.CACHE_DIR)
"""


def _victim(env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _VICTIM], env=env, capture_output=True, text=True, timeout=120)


def _env(tmp_path: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    # the usual folder cannot be written: the fallback in the (shared) temporary folder is used
    env.update(RVMODEL_CACHE="/proc/rvmodel-cache", HOME="/proc/nonexistent-home", TMPDIR=str(tmp_path))
    return env


def _victim_uid(env: dict) -> int:
    return int(env.get("RVMODEL_TEST_FAKE_UID", os.getuid()))


def test_planted_fallback_folder_of_another_user_is_not_used(tmp_path):
    # on the old main: the planted index is unpickled at import (pwned exists) and its
    # folder used as the cache
    pwned = tmp_path / "pwned"
    env = _env(tmp_path)
    if os.geteuid() != 0:
        env["RVMODEL_TEST_FAKE_UID"] = str(os.getuid() + 1)
    planted = tmp_path / f"rvmodel-cache-{_victim_uid(env)}"
    index = _plant_index(planted / f"numba-{_jit._source_hash()}", pwned)
    planted.chmod(0o777)
    _give_away(planted, env)
    proc = _victim(env)
    assert proc.returncode == 0, proc.stderr
    assert not pwned.exists(), "the planted index was unpickled"
    cache = Path(proc.stdout.strip().splitlines()[-1])
    assert planted not in cache.parents and cache.parent.is_dir()
    st = os.lstat(cache.parent)
    assert st.st_mode & 0o077 == 0 and not cache.parent.is_symlink()
    assert "not using the temporary cache folder" in proc.stderr and "uid" in proc.stderr
    assert index.exists()  # not ours to remove


@pytest.mark.parametrize("how", ["symlink", "mode"])
def test_fallback_name_taken_by_a_link_or_an_open_folder_is_not_used(tmp_path, how):
    pwned = tmp_path / "pwned"
    env = _env(tmp_path)
    target = tmp_path / "elsewhere"
    _plant_index(target / f"numba-{_jit._source_hash()}", pwned)
    name = tmp_path / f"rvmodel-cache-{os.getuid()}"
    if how == "symlink":
        name.symlink_to(target)  # a link to a folder full of planted files
    else:
        target.rename(name)
        name.chmod(0o777)  # ours, but anyone may have added files
    proc = _victim(env)
    assert proc.returncode == 0, proc.stderr
    assert not pwned.exists()
    cache = Path(proc.stdout.strip().splitlines()[-1])
    assert name not in cache.parents and os.lstat(cache.parent).st_mode & 0o077 == 0
    assert "not using the temporary cache folder" in proc.stderr


def test_fresh_fallback_folder_is_private(tmp_path):
    env = _env(tmp_path)
    proc = _victim(env)
    assert proc.returncode == 0, proc.stderr
    base = tmp_path / f"rvmodel-cache-{os.getuid()}"
    st = os.lstat(base)
    assert st.st_uid == os.getuid() and st.st_mode & 0o777 == 0o700
    assert Path(proc.stdout.strip().splitlines()[-1]).parent == base


def test_foreign_file_inside_own_cache_folder_is_removed_unread(tmp_path):
    """A file another user wrote into the user's own cache folder (while it was open, say)."""
    pwned = tmp_path / "pwned"
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["RVMODEL_CACHE"] = str(cache)
    index = _plant_index(cache / f"numba-{_jit._source_hash()}", pwned)
    if os.geteuid() == 0:
        os.chown(index, HOSTILE_UID, HOSTILE_UID)
    else:
        index.chmod(0o666)  # writable by anyone: as good as anyone's
    proc = _victim(env)
    assert proc.returncode == 0, proc.stderr
    assert not pwned.exists() and not index.exists()
    assert "another user could have written" in proc.stderr


def test_cache_folder_named_by_the_user_but_writable_by_others_is_not_used(tmp_path):
    pwned = tmp_path / "pwned"
    shared = tmp_path / "shared"
    _plant_index(shared / f"numba-{_jit._source_hash()}", pwned)
    shared.chmod(0o777)
    env = _env(tmp_path)
    env["RVMODEL_CACHE"] = str(shared)
    proc = _victim(env)
    assert proc.returncode == 0, proc.stderr
    assert not pwned.exists()
    assert "not safe" in proc.stderr
    assert shared not in Path(proc.stdout.strip().splitlines()[-1]).parents
