"""The one place that configures numba.

Every function in the integrator's inner loop is compiled with ``jit``: the readable
model functions *are* the fast path. ``cache=True`` keeps the machine code on disk, so only
the very first run on a machine pays the compilation (see the benchmark in the README).
Set ``NUMBA_DISABLE_JIT=1`` to run the same code as plain Python (slow, for debugging).
"""

import numba

jit = numba.njit(cache=True, error_model="numpy")
