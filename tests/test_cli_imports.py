"""The command line starts light: ``rvmodel --help`` and ``rvmodel params`` import neither the
compiled model nor numba, scipy, CoolProp or pandas (issue 21: a CLI that answers at once), and
the lazy public names of ``rvmodel`` (PEP 562) still work as eager imports did. What is
imported is checked, in a fresh interpreter; never a time."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("numba", "pandas", "scipy", "CoolProp", "rvmodel.solver", "rvmodel.numerics", "rvmodel.result")

_PROBE = """
import contextlib, io, json, sys
from rvmodel.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        status = main({argv!r})
    except SystemExit as exc:   # --help ends through argparse's exit
        status = exc.code
print(json.dumps({{"status": status, "out": out.getvalue(),
                  "modules": sorted(m for m in sys.modules if m.startswith({heavy!r}))}}))
"""


def _run_cli(argv: list[str]) -> dict:
    code = _PROBE.format(argv=argv, heavy=HEAVY)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["--help"], "simulate"),
        (["params"], "inlet_pressure_bar_g"),
        (["sweep", "--help"], "FIELD=SPEC"),
        (["simulate", "--help"], "--inlet-bar-g"),
    ],
)
def test_light_commands_do_not_load_the_model(argv, expected):
    got = _run_cli(argv)
    assert got["status"] in (0, None)
    assert expected in got["out"]  # the command did its work
    assert got["modules"] == [], f"rvmodel {' '.join(argv)} imported {got['modules']}"


def test_calibrate_help_still_names_the_default_fit():
    """The one help text that needs the calibration module loads it only when printed."""
    from rvmodel.studies.calibrate import DEFAULT_FIT

    got = _run_cli(["calibrate", "--help"])
    assert f"(default: {','.join(DEFAULT_FIT)})" in " ".join(got["out"].split())


def test_lazy_public_names_are_the_real_ones():
    code = (
        "import sys, rvmodel\n"
        "assert 'rvmodel.solver' not in sys.modules\n"
        "from rvmodel import Parameters, simulate, sweep, Result, ConvergenceError, RunTimeout\n"
        "import rvmodel.solver as s, rvmodel.studies.sweeps as sw, rvmodel.result as r\n"
        "assert rvmodel.simulate is s.simulate is simulate and rvmodel.sweep is sw.sweep is sweep\n"
        "assert Result is r.Result and ConvergenceError is s.ConvergenceError\n"
        "assert set(rvmodel.__all__) <= set(dir(rvmodel))\n"
        "from rvmodel import solver\n"  # a submodule, not a public name: still importable
        "assert solver is s\n"
        "try:\n    rvmodel.no_such_name\nexcept AttributeError as exc:\n    print(exc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "no attribute 'no_such_name'" in proc.stdout
