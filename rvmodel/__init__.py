"""rvmodel: the revolving vane (RV) air expander model.

>>> import rvmodel
>>> res = rvmodel.simulate(rvmodel.Parameters(inlet_pressure_bar_g=3.0, speed_rpm=240))
>>> res.summary["peak_output_torque_Nm"]   # doctest: +SKIP
"""

from .cancel import CancelToken, RunCancelled, RunTimeout
from .parameters import P_ATM_BAR, Parameters
from .result import Result
from .solver import ConvergenceError, simulate
from .studies.sweeps import sweep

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
