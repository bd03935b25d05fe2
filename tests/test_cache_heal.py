"""The caches heal themselves: a damaged property table or compiled-code cache is rebuilt
once with a one-line notice, and an unwritable cache folder falls back to a temporary one."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rvmodel import _jit
from rvmodel.physics import fluid


@pytest.fixture
def table_path(tmp_path, monkeypatch):
    """A private cache folder holding a copy of the real-gas table (built once per test run)."""
    good = fluid.tables("real")
    monkeypatch.setattr(_jit, "CACHE_BASE", str(tmp_path))
    fluid._save_table_file(tmp_path / "x.npz", good.grid, good.props, good.transport, good.entropy)
    built = fluid.tables.__wrapped__("real")  # writes the table under its proper name
    assert np.array_equal(built.props, good.props)
    (tmp_path / "x.npz").unlink()
    (path,) = tmp_path.glob("air-heos-*.npz")
    return path


def _damage(path: Path, how: str):
    if how == "empty":
        path.write_bytes(b"")
    elif how == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    elif how == "garbage":
        path.write_bytes(os.urandom(4096))
    elif how == "wrong_shape":
        np.savez(path, grid=np.zeros(6), props=np.zeros((5, 10, 10)), transport=np.zeros((3, 10)),
                 entropy=np.zeros((10, 10)), sha256=np.array("0"))  # fmt: skip
    elif how == "flipped_value":
        with np.load(path) as z:
            arrays = {k: np.array(z[k]) for k in z.files}
        arrays["props"][0, 100, 100] *= 1.5
        np.savez(path, **arrays)


@pytest.mark.parametrize("how", ["empty", "truncated", "garbage", "wrong_shape", "flipped_value"])
def test_damaged_property_table_is_rebuilt_once_with_a_notice(table_path, how, capsys):
    # on the old main: a traceback on every run (empty, truncated), or a misleading
    # "expander stalls" (wrong shape), or wrong numbers (a changed value)
    good = fluid.tables("real")
    _damage(table_path, how)
    tab = fluid.tables.__wrapped__("real")
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "damaged" in err and "rebuilding" in err
    assert np.array_equal(tab.props, good.props)
    # rebuilt on disk: the next load is silent
    again = fluid.tables.__wrapped__("real")
    assert capsys.readouterr().err == "" and np.array_equal(again.props, good.props)


def _run(code: str, env: dict, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=timeout)


def test_unwritable_cache_folder_and_home_fall_back_at_import(tmp_path):
    # on the old main: `import rvmodel` fails: "cannot cache function '_cell': no locator available"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(RVMODEL_CACHE="/proc/rvmodel-cache", HOME="/proc/nonexistent-home", TMPDIR=str(tmp_path))
    # the compiled model's modules (``import rvmodel`` alone loads them only when first used)
    proc = _run("import rvmodel.solver; print('ok')", env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
    assert "not writable" in proc.stderr and proc.stderr.count("\n") == 1
    assert (tmp_path / f"rvmodel-cache-{os.getuid()}").is_dir()


@pytest.mark.slow
def test_damaged_compiled_code_cache_is_rebuilt_with_a_notice(tmp_path):
    # on the old main: an EOFError / UnpicklingError traceback on this and every later run
    import rvmodel

    rvmodel.simulate(rvmodel.Parameters())  # make sure the cache is complete
    src = Path(_jit.CACHE_DIR)
    dst = tmp_path / "cache" / src.name
    shutil.copytree(src, dst)
    indexes = sorted(dst.rglob("fluid._cell*.nbi")) or sorted(dst.rglob("*.nbi"))
    index = indexes[0]
    index.write_bytes(index.read_bytes()[:20])  # truncated index
    data = sorted(dst.rglob("*.nbc"))[-1]
    data.write_bytes(data.read_bytes()[:100])  # truncated machine code
    env = dict(os.environ, RVMODEL_CACHE=str(tmp_path / "cache"))
    code = "import rvmodel; r = rvmodel.simulate(rvmodel.Parameters()); print(r.summary['peak_output_torque_Nm'])"
    proc = _run(code, env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "damaged" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    proc = _run(code, env)  # healed: silent
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
