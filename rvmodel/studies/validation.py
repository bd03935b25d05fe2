"""Validation against the paper's Table 3: measured and calculated peak output torque.

All six operating points (speed, inlet pressure) of Table 3 are run with ONE parameter set
(by default the package defaults, i.e. the calibrated prototype); only ``speed_rpm`` and
``inlet_pressure_bar_g`` change from case to case.

Error sign, as in the paper (see ``measured/README.md``)::

    error_pct = 100 (measured - model) / measured

so a negative error means the model over-predicts the measured peak.

A further model column (e.g. the vane-knocking model with a slot clearance) is added by
appending a :class:`ModelColumn` to :data:`MODEL_COLUMNS` (or passing ``columns=``): each
column is a transformation of the case's parameters, run through the same loop.

References
----------
.. [1] "Torque Characteristics of the Revolving Vane Air Expander", Machines 2020, 8(3), 58,
   doi:10.3390/machines8030058, Table 3 and Fig. 6.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import pandas as pd

from ..io.measured import load_table3
from ..parameters import Parameters
from ..solver import simulate

__all__ = ["ModelColumn", "MODEL_COLUMNS", "TABLE_COLUMNS", "case_parameters", "error_pct", "validate"]

#: Columns that :func:`validate` always returns, in this order (the CLI's JSON keys).
TABLE_COLUMNS = ("speed_rpm", "inlet_bar_g", "measured_peak_Nm", "paper_peak_Nm")


@dataclass(frozen=True)
class ModelColumn:
    """One model compared with Table 3.

    Attributes
    ----------
    peak_column : str
        Name of the column with the model's peak output torque (N m).
    error_column : str
        Name of the column with ``100 (measured - model) / measured`` (%).
    transform : callable(Parameters) -> Parameters, optional
        Applied to each case's parameters before simulating (e.g. set a slot clearance);
        ``None`` runs the parameters unchanged.
    """

    peak_column: str
    error_column: str
    transform: Callable[[Parameters], Parameters] | None = None


#: Slot clearance (mm, total) of the clearance-model column: a running fit of a 4 mm vane in
#: its slot (ISO H7/g6 on 4 mm gives 4-24 µm); one value for all six cases, not fitted.
#: A ``params`` with its own ``slot_clearance_mm`` > 0 uses that instead.
VALIDATION_CLEARANCE_MM = 0.02


def _rigid(p: Parameters) -> Parameters:
    return p.replace(slot_clearance_mm=0.0)


def _with_clearance(p: Parameters) -> Parameters:
    return p if p.slot_clearance_mm > 0.0 else p.replace(slot_clearance_mm=VALIDATION_CLEARANCE_MM)


#: The model columns of ``rvmodel validate``: the rigid-vane model of docs/model.md §1-6 and,
#: side by side, the vane-knocking model of §7.
MODEL_COLUMNS: list[ModelColumn] = [
    ModelColumn("model_peak_Nm", "error_pct", _rigid),
    ModelColumn("clearance_model_peak_Nm", "clearance_error_pct", _with_clearance),
]


def error_pct(measured, model):
    """Relative error in %, the paper's sign: 100 (measured - model) / measured."""
    return 100.0 * (measured - model) / measured


def case_parameters(params: Parameters, speed_rpm: float, inlet_bar_g: float) -> Parameters:
    """The parameters of one Table-3 case: ``params`` with its speed and inlet pressure."""
    return params.replace(speed_rpm=float(speed_rpm), inlet_pressure_bar_g=float(inlet_bar_g))


def validate(
    params: Parameters | None = None,
    columns: Sequence[ModelColumn] | None = None,
    *,
    timeout_s: float | None = None,
    workers: int = 1,
) -> pd.DataFrame:
    """Run the six Table-3 cases with one parameter set and compare the peak torques.

    Parameters
    ----------
    params : Parameters, optional
        The one parameter set for all six cases (default ``Parameters()``); its
        ``speed_rpm`` and ``inlet_pressure_bar_g`` are replaced by each case's values.
    columns : sequence of ModelColumn, optional
        The models to compare (default :data:`MODEL_COLUMNS`).
    timeout_s : float, optional
        Time budget of each run, s (:class:`rvmodel.RunTimeout` beyond it).
    workers : int
        Threads the runs share (default 1; the table is the same for any number).

    Returns
    -------
    pandas.DataFrame
        Six rows in the paper's order with columns ``speed_rpm`` (rev/min), ``inlet_bar_g``
        (bar gauge), ``measured_peak_Nm``, ``paper_peak_Nm`` (N m), and for each model its
        peak (N m) and error (%) columns: by default ``model_peak_Nm``, ``error_pct`` (rigid
        vane) and ``clearance_model_peak_Nm``, ``clearance_error_pct`` (slot clearance
        :data:`VALIDATION_CLEARANCE_MM`, or that of ``params``).

    Raises
    ------
    ConvergenceError, ValueError
        From :func:`rvmodel.simulate` if a case does not run.
    """
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers = {workers!r} must be a whole number of threads, at least 1")
    params = Parameters() if params is None else params
    columns = MODEL_COLUMNS if columns is None else list(columns)
    table = load_table3()
    out = table[list(TABLE_COLUMNS)].copy()
    peaks = _peaks(_case_runs(params, columns, table), timeout_s, workers)
    n = len(table)
    for k, col in enumerate(columns):
        out[col.peak_column] = peaks[k * n : (k + 1) * n]
        out[col.error_column] = error_pct(out["measured_peak_Nm"], out[col.peak_column])
    return out.reset_index(drop=True)


def _case_runs(params: Parameters, columns: Sequence[ModelColumn], table: pd.DataFrame) -> list[Parameters]:
    """The parameter sets to run: for each model column, the six cases in the table's order."""
    runs = []
    for col in columns:
        for speed, inlet in zip(table["speed_rpm"], table["inlet_bar_g"], strict=True):
            p = case_parameters(params, speed, inlet)
            runs.append(col.transform(p) if col.transform is not None else p)
    return runs


def _peaks(runs: list[Parameters], timeout_s: float | None, workers: int) -> list[float]:
    """The peak output torque (N m) of each run, in order, on ``workers`` threads."""

    def peak(p):
        return (simulate(p, timeout_s=timeout_s) if timeout_s else simulate(p)).summary["peak_output_torque_Nm"]

    # threads: the compiled integrator releases the GIL
    with ThreadPoolExecutor(workers) if workers > 1 else contextlib.nullcontext() as pool:
        return list((pool.map if pool is not None else map)(peak, runs))


def leave_one_out_rms_pct(params: Parameters | None = None, workers: int = 1) -> float:
    """Leave-one-out RMS error (%) of the default calibration started from ``params``.

    Each of the six cases is predicted by the calibration (``rvmodel calibrate``'s default
    fit: the inlet cut-off and the motor slope, with their priors) refitted on the other
    five; the RMS of the six prediction errors judges the fit better than its in-sample
    error. Costs a whole calibration (about 230 model runs, 2-4 s on two cores).
    """
    from .calibrate import calibrate  # calibrate imports this module's neighbours; import on use

    return float(calibrate(Parameters() if params is None else params, workers=workers).loo_rms_pct)
