"""The compiled path and the plain-Python path are the same code (rvmodel/_jit.py)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from rvmodel.numerics.layout import STATE
from rvmodel.parameters import Parameters
from rvmodel.solver import Setup, _initial_state, run_revolution

_ONE_REV = """
import json, sys
from rvmodel.numerics.layout import STATE
from rvmodel.parameters import Parameters
from rvmodel.solver import Setup, _initial_state, run_revolution
s = Setup(Parameters())
r = run_revolution(s, _initial_state(s), method=sys.argv[1])
print(json.dumps({"work": r.y[-1, STATE.W_GAS], "mass": r.y[-1, STATE.M_IN], "steps": r.counts["steps"]}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("method", ["rodas4", "bdf"])
def test_plain_python_path_matches_compiled(method):
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", _ONE_REV, method], env=env, capture_output=True, text=True,
                         check=True)  # fmt: skip
    plain = json.loads(out.stdout.strip().splitlines()[-1])
    s = Setup(Parameters())
    r = run_revolution(s, _initial_state(s), method=method)
    # not bit-identical (LLVM contracts multiply-adds, libm differs), so the step control
    # takes other steps; the answers agree to the integration tolerance
    assert abs(plain["steps"] - r.counts["steps"]) < 0.1 * r.counts["steps"]
    assert np.isclose(plain["work"], r.y[-1, STATE.W_GAS], rtol=1e-4)
    assert np.isclose(plain["mass"], r.y[-1, STATE.M_IN], rtol=1e-3)


def test_a_borrowed_view_is_the_same_array_and_other_values_pass_through():
    """_jit.borrowed (the step loops' views without reference counting): the view reads and
    writes the array's own memory, with its shape and strides (a column of a 2-D array too),
    and a value that is not an array comes back as it is."""
    import numba

    from rvmodel._jit import borrowed

    @numba.njit
    def write_through(a, col, x):
        v, c = borrowed(a), borrowed(col)
        v[1, 2] = 7.0
        c[0] = -1.0
        return v.shape[0] * 10 + v.shape[1], c.strides[0], borrowed(x)

    a = np.zeros((3, 4))
    col = a[:, 3]
    shape, stride, x = write_through(a, col, 2.5)
    assert a[1, 2] == 7.0 and a[0, 3] == -1.0 and shape == 34
    assert stride == col.strides[0] == 32 and x == 2.5
