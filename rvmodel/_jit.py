"""The one place that configures numba.

Every function in the integrator's inner loop is compiled with ``jit``: the readable
model functions *are* the fast path. ``cache=True`` keeps the machine code on disk, so only
the first run after an install or a change of the source pays the compilation (see the
benchmark, docs/benchmark.md). Set ``NUMBA_DISABLE_JIT=1`` to run the same code as plain Python
(slow, for debugging).

numba's disk cache checks only the source file of each function, not the files of the
jitted functions it calls, so an edit of (say) ``flows.py`` would leave ``kernel.rhs``
running the old ``nozzle_flow`` from the cache. The cache therefore lives in a folder named
by a hash of all of rvmodel's sources: any edit starts a fresh cache. The folder is under
``RVMODEL_CACHE``, else ``NUMBA_CACHE_DIR``, else ``~/.cache/rvmodel``.
"""

import hashlib
import os
import pickle
import shutil
import sys
import tempfile
from pathlib import Path

import numba


def _base_dir() -> str:
    return (
        os.environ.get("RVMODEL_CACHE")
        or os.environ.get("NUMBA_CACHE_DIR")
        or os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "rvmodel")
    )


def _source_hash() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for f in sorted(Path(__file__).parent.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    return os.path.join(_base_dir(), f"numba-{_source_hash()}")


def _writable(path: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, f".write-test-{os.getpid()}")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError:
        return False
    return True


def notice(text: str) -> None:
    """A one-line notice on standard error (damaged or unwritable caches)."""
    print(f"rvmodel: {text}", file=sys.stderr)


def _check_index(index: Path) -> bool:
    """True if a numba cache index and every data file it names load (unpickle)."""
    try:
        with open(index, "rb") as f:
            pickle.load(f)  # numba's version
            _stamp, overloads = pickle.loads(f.read())
        for name in overloads.values():
            with open(index.with_name(name), "rb") as f:
                data = f.read()
            # not unpickled (that would import rvmodel's modules while this one is being
            # imported): a complete pickle ends with the STOP opcode, a truncated one does not
            if data[-1:] != pickle.STOP:
                return False
    except FileNotFoundError:
        return True  # numba treats a missing data file as "not cached"
    except Exception:  # truncated, empty or garbled: pickle raises many kinds
        return False
    return True


def heal_numba_cache(path: str) -> list[str]:
    """Remove the entries of the compiled-code cache in ``path`` that do not load.

    numba would raise on them at the first call of the function, and again on every later
    run; removed, the function is compiled afresh (once) and cached again. Returns the
    names of the removed index files.
    """
    removed = []
    for index in sorted(Path(path).rglob("*.nbi")):
        if _check_index(index):
            continue
        stem = index.name[: -len(".nbi")]
        for f in index.parent.glob(stem + "*.nbc"):
            f.unlink(missing_ok=True)
        index.unlink(missing_ok=True)
        removed.append(index.name)
    return removed


def _seed(readonly: str, fallback: str) -> None:
    """Copy a read-only but filled cache (a --read-only container's image) to the fallback."""
    try:
        if os.path.isdir(readonly):
            shutil.copytree(readonly, fallback, dirs_exist_ok=True)
        for table in Path(readonly).parent.glob("air-heos-*.npz"):
            shutil.copy2(table, Path(fallback).parent / table.name)
    except OSError:
        pass  # then it is compiled and built afresh


def _configure_cache() -> str | None:
    """Point numba's cache at a writable folder; return it (None: no disk cache at all).

    The usual folder is under ``RVMODEL_CACHE``, ``NUMBA_CACHE_DIR`` or ``~/.cache``; if it
    cannot be written (a container run with ``--read-only`` or ``--user``, an unwritable
    HOME) a temporary folder is used instead, with a one-line notice.
    """
    path = _cache_dir()
    if not _writable(path):
        fallback = os.path.join(tempfile.gettempdir(), f"rvmodel-cache-{os.getuid()}", f"numba-{_source_hash()}")
        if not _writable(fallback):
            notice(f"cache folder {path} is not writable, nor a temporary one; compiling without a disk cache")
            return None
        _seed(path, fallback)
        notice(f"cache folder {path} is not writable; using {fallback}")
        path = fallback
    removed = heal_numba_cache(path)
    if removed:
        notice(f"the compiled-code cache in {path} was damaged ({len(removed)} entries); recompiling them")
    numba.config.CACHE_DIR = path
    return path


CACHE_DIR = _configure_cache()
#: Where the property tables are cached (beside the compiled code), or None.
CACHE_BASE = os.path.dirname(CACHE_DIR) if CACHE_DIR else None

# nogil: the dashboard runs the model on worker threads; without it each revolution would
# hold the GIL and the server's event loop would wait on it
jit = numba.njit(cache=CACHE_DIR is not None, nogil=True, error_model="numpy")

#: ``jit`` (the same options) for the functions kernel.rhs calls that take or pass arrays,
#: inlined into their callers by numba (not left to LLVM, which keeps them as calls). Every
#: array argument of rhs is reference-counted (an atomic increment and decrement, ~5 ns each,
#: ~10 arrays) unless numba's pruning pass can pair them up, and it cannot across a call that
#: may raise (its error exit skips the decrements); inlined, nothing is left to raise. The
#: functions stay ordinary dispatchers when called from Python.
inline_jit = numba.njit(cache=CACHE_DIR is not None, nogil=True, error_model="numpy", inline="always")
