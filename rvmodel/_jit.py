"""The one place that configures numba.

Every function in the integrator's inner loop is compiled with ``jit``: the readable
model functions *are* the fast path. ``cache=True`` keeps the machine code on disk, so only
the first run after an install or a change of the source pays the compilation (see the
benchmark in the README). Set ``NUMBA_DISABLE_JIT=1`` to run the same code as plain Python
(slow, for debugging).

numba's disk cache checks only the source file of each function, not the files of the
jitted functions it calls, so an edit of (say) ``flows.py`` would leave ``kernel.rhs``
running the old ``nozzle_flow`` from the cache. The cache therefore lives in a folder named
by a hash of all of rvmodel's sources: any edit starts a fresh cache. The folder is under
``RVMODEL_CACHE``, else ``NUMBA_CACHE_DIR``, else ``~/.cache/rvmodel``.
"""

import hashlib
import os
from pathlib import Path

import numba


def _cache_dir() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for f in sorted(Path(__file__).parent.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    base = (
        os.environ.get("RVMODEL_CACHE")
        or os.environ.get("NUMBA_CACHE_DIR")
        or os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "rvmodel")
    )
    return os.path.join(base, f"numba-{h.hexdigest()[:16]}")


def _configure_cache():
    path = _cache_dir()
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".write-test")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError:
        return  # unwritable: numba falls back to its own locations (or none)
    numba.config.CACHE_DIR = path


_configure_cache()

# nogil: the dashboard runs the model on worker threads; without it each revolution would
# hold the GIL and the server's event loop would wait on it
jit = numba.njit(cache=True, nogil=True, error_model="numpy")
