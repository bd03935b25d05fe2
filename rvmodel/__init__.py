"""rvmodel: the revolving vane (RV) air expander model.

>>> import rvmodel
>>> res = rvmodel.simulate(rvmodel.Parameters(inlet_pressure_bar_g=3.0, speed_rpm=240))
>>> res.summary["peak_output_torque_Nm"]   # doctest: +SKIP

The public names are imported when first used (PEP 562 ``__getattr__``), not by
``import rvmodel``: the command line's ``rvmodel --help`` and ``rvmodel params`` then start
without the compiled model, numba, scipy, CoolProp or pandas (≈ 1 s of imports).
``import rvmodel; rvmodel.simulate(...)`` and ``from rvmodel import simulate`` work as before.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: Each public name and the module (relative to the package) it comes from.
_PUBLIC = {
    "Parameters": ".parameters",
    "P_ATM_BAR": ".parameters",
    "Result": ".result",
    "simulate": ".solver",
    "ConvergenceError": ".solver",
    "sweep": ".studies.sweeps",
    "CancelToken": ".cancel",
    "RunCancelled": ".cancel",
    "RunTimeout": ".cancel",
}

__all__ = [
    "Parameters",
    "Result",
    "simulate",
    "sweep",
    "ConvergenceError",
    "P_ATM_BAR",
    "CancelToken",
    "RunCancelled",
    "RunTimeout",
]
__version__ = "0.1.0"

if TYPE_CHECKING:  # for type checkers and editors: the names as if imported eagerly
    from .cancel import CancelToken, RunCancelled, RunTimeout
    from .parameters import P_ATM_BAR, Parameters
    from .result import Result
    from .solver import ConvergenceError, simulate
    from .studies.sweeps import sweep


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        # not a public name: AttributeError, so that ``from rvmodel import solver`` goes on
        # to import the submodule
        raise AttributeError(f"module 'rvmodel' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # once: later uses do not come here
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
