"""Calibration of the parameters the paper does not give, against Table 3 (one set for all cases).

Run ``python -m rvmodel.calibrate`` (about 2.5 minutes on 2 cores): it prints the sensitivities of the
six Table-3 peaks to every candidate parameter over its plausible range, the calibrated
values as a ``Parameters(...)`` expression, the objective and the per-case errors. The
result is written into the defaults of :mod:`rvmodel.parameters` by hand, with provenance
``calibrated (rvmodel.calibrate, README)``, and recorded in the README.

Method
------
- Candidates and their physically plausible ranges: :data:`CANDIDATES` (port areas and
  cut-off, clearances, motor slope, inertias; see PHYSICS.md §2, §4-6).
- The calibrated subset :data:`CALIBRATED` is chosen from :func:`sensitivities`: the
  parameters that move the peaks by more than a few per cent over their range.
- Residuals ``r_i = (measured_i - model_i) / measured_i`` over the six cases, one parameter
  set. The objective is the robust soft-L1 sum ``Σ 2 f² (√(1 + (r_i/f)²) - 1)`` with
  ``f = 0.10``: quadratic for errors within the paper's ±10 %, linear beyond, so the two
  cases the paper attributes to vane knocking (120 and 360 rev/min at 2 bar(g), which the
  rigid model cannot reproduce) do not dominate the fit. The plain sum of squares is
  reported too.
- A physical constraint: at every case the cycle-mean output torque must be positive (the
  rig ran with the motor braking; an expander that needs driving is not the prototype). A
  violation adds a residual ``-mean_output_torque / 0.05 N m``.
- Optimiser: a fixed coarse grid over the calibrated parameters (deterministic start),
  then :func:`scipy.optimize.least_squares` (trust-region reflective, bounds, soft-L1) from
  the best grid points, in variables scaled to [0, 1], with a finite-difference step well
  above the solver's tolerance noise.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from .measured import load_table3
from .parameters import Parameters
from .solver import ConvergenceError, simulate
from .validation import case_parameters

__all__ = ["CANDIDATES", "CALIBRATED", "CalibrationResult", "sensitivities", "calibrate", "main"]

#: Parameters the paper does not give, with their physically plausible ranges.
CANDIDATES: dict[str, tuple[float, float]] = {
    "inlet_area_mm2": (5.0, 30.0),
    "inlet_cutoff_deg": (120.0, 200.0),
    "discharge_area_mm2": (20.0, 100.0),
    "radial_gap_um": (5.0, 30.0),
    "end_gap_um": (5.0, 30.0),
    "motor_a1": (-0.9, -0.2),
    "cylinder_inertia_kgm2": (1.5e-3, 3.0e-3),
    "rotor_inertia_kgm2": (2.2e-4, 6.0e-4),
}

#: The calibrated subset (chosen from :func:`sensitivities`, see the module docstring).
CALIBRATED: tuple[str, ...] = ("inlet_cutoff_deg", "motor_a1", "cylinder_inertia_kgm2", "inlet_area_mm2")

#: Scale of the soft-L1 loss: relative errors beyond it count linearly.
F_SCALE = 0.10
#: Scale of the positive-mean-torque constraint residual (N m).
MEAN_TORQUE_SCALE = 0.05
#: Residual given to a case that fails to run (stall, no convergence).
FAIL_RESIDUAL = 10.0


def _base(base: Parameters | None) -> Parameters:
    return Parameters() if base is None else base


def _peaks(params: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """Peak and mean output torque (N m) of the six Table-3 cases; NaN where a case fails."""
    table = load_table3()
    peak, mean = [], []
    for speed, inlet in zip(table["speed_rpm"], table["inlet_bar_g"], strict=True):
        try:
            s = simulate(case_parameters(params, speed, inlet)).summary
            peak.append(s["peak_output_torque_Nm"])
            mean.append(s["mean_output_torque_Nm"])
        except (ConvergenceError, RuntimeError):
            peak.append(math.nan)
            mean.append(math.nan)
    return np.array(peak), np.array(mean)


def sensitivities(base: Parameters | None = None, candidates: dict | None = None) -> pd.DataFrame:
    """Peak torque of the six cases at the low and high end of each candidate's range.

    Returns a DataFrame with one row per candidate: ``low``, ``high`` (the range), and
    ``span_pct_<case>`` = 100 (peak(high) - peak(low)) / peak(base) per case, plus
    ``max_abs_span_pct``.
    """
    base = _base(base)
    candidates = CANDIDATES if candidates is None else candidates
    table = load_table3()
    labels = [f"{int(s)}rpm_{int(p)}bar" for s, p in zip(table["speed_rpm"], table["inlet_bar_g"], strict=True)]
    p0, _ = _peaks(base)
    rows = []
    for name, (lo, hi) in candidates.items():
        a, _ = _peaks(base.replace(**{name: lo}))
        b, _ = _peaks(base.replace(**{name: hi}))
        span = 100.0 * (b - a) / p0
        row = {"parameter": name, "low": lo, "high": hi}
        row.update({f"span_pct_{lab}": v for lab, v in zip(labels, span, strict=True)})
        row["max_abs_span_pct"] = float(np.nanmax(np.abs(span)))
        rows.append(row)
    return pd.DataFrame(rows)


@dataclass
class CalibrationResult:
    """Outcome of :func:`calibrate`."""

    values: dict  #: calibrated parameter values
    params: Parameters  #: the base parameters with the calibrated values
    objective: float  #: soft-L1 objective at the optimum (as defined in the module docstring)
    sum_squares: float  #: plain sum of squared relative peak errors
    table: pd.DataFrame  #: per case: measured, paper, model peak, error_pct, mean torque
    evaluations: int  #: model evaluations (each six simulations)
    runtime_s: float

    def parameters_expression(self) -> str:
        body = ", ".join(f"{k}={_fmt(v)}" for k, v in self.values.items())
        return f"Parameters({body})"


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _soft_l1(r: np.ndarray, f: float = F_SCALE) -> float:
    return float(np.sum(2.0 * f * f * (np.sqrt(1.0 + (r / f) ** 2) - 1.0)))


def calibrate(
    base: Parameters | None = None,
    names: tuple[str, ...] = CALIBRATED,
    grid_points: int = 3,
    starts: int = 2,
    max_nfev: int = 40,
    verbose: bool = False,
) -> CalibrationResult:
    """Fit ``names`` (within :data:`CANDIDATES` ranges) to the six measured Table-3 peaks.

    Deterministic: a fixed grid of ``grid_points`` per parameter, then bounded
    ``least_squares`` (soft-L1, ``f_scale`` = :data:`F_SCALE`) from the ``starts`` best grid
    points. See the module docstring for the objective and the constraint.
    """
    t0 = time.perf_counter()
    base = _base(base)
    table = load_table3()
    measured = table["measured_peak_Nm"].to_numpy()
    lo = np.array([CANDIDATES[n][0] for n in names])
    hi = np.array([CANDIDATES[n][1] for n in names])
    n_eval = 0

    def params_of(u):
        u = np.clip(u, 0.0, 1.0)
        values = {n: float(v) for n, v in zip(names, lo + u * (hi - lo), strict=True)}
        return base.replace(**values), values

    def residuals(u):
        nonlocal n_eval
        n_eval += 1
        p, _ = params_of(u)
        peak, mean = _peaks(p)
        r = (measured - peak) / measured
        r = np.where(np.isfinite(r), r, FAIL_RESIDUAL)
        c = np.where(np.isfinite(mean), np.maximum(0.0, -mean / MEAN_TORQUE_SCALE), FAIL_RESIDUAL)
        return np.concatenate([r, c])

    def cost(res):
        return _soft_l1(res)

    grid = [np.array(u) for u in itertools.product(np.linspace(0.0, 1.0, grid_points), repeat=len(names))]
    scored = sorted(((cost(residuals(u)), i) for i, u in enumerate(grid)))
    if verbose:
        print(f"grid: {len(grid)} points, best objective {scored[0][0]:.4f}")
    best_u, best_cost = grid[scored[0][1]], scored[0][0]
    for c0, i in scored[:starts]:
        fit = least_squares(
            residuals,
            grid[i],
            bounds=(0.0, 1.0),
            loss="soft_l1",
            f_scale=F_SCALE,
            diff_step=0.02,
            max_nfev=max_nfev,
            x_scale=1.0,
        )
        c = cost(fit.fun)
        if verbose:
            print(f"start {grid[i].round(2)} objective {c0:.4f} -> {np.round(fit.x, 3)} objective {c:.4f}")
        if c < best_cost:
            best_u, best_cost = fit.x, c
    params, values = params_of(best_u)
    peak, mean = _peaks(params)
    out = table[["speed_rpm", "inlet_bar_g", "measured_peak_Nm", "paper_peak_Nm"]].copy()
    out["model_peak_Nm"] = peak
    out["error_pct"] = 100.0 * (measured - peak) / measured
    out["mean_output_torque_Nm"] = mean
    r = (measured - peak) / measured
    return CalibrationResult(
        values=values,
        params=params,
        objective=best_cost,
        sum_squares=float(np.sum(r**2)),
        table=out,
        evaluations=n_eval,
        runtime_s=time.perf_counter() - t0,
    )


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m rvmodel.calibrate", description=__doc__.split("\n")[0])
    ap.add_argument("--no-sensitivities", action="store_true", help="skip the sensitivity table")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="change a fixed (not calibrated) parameter of the base set, for diagnostics",
    )
    args = ap.parse_args(argv)
    from .cli import parse_set

    fixed = dict(parse_set(item) for item in args.set)
    pd.set_option("display.width", 200)
    pd.set_option("display.max_columns", 20)
    # Calibrate from the pre-calibration values so the run reproduces from any checkout.
    base = Parameters().replace(**PRE_CALIBRATION, **fixed)
    if fixed:
        print(f"diagnostic run with fixed {fixed} (not the package defaults)")
    if not args.no_sensitivities:
        t = time.perf_counter()
        sens = sensitivities(base)
        print("Sensitivity of the six Table-3 peaks over each candidate's range, % of the peak:")
        print(sens.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        print(f"({time.perf_counter() - t:.1f} s)\n")
    res = calibrate(base, verbose=True)
    print(f"\ncalibrated {', '.join(CALIBRATED)} in {res.runtime_s:.1f} s ({res.evaluations} evaluations)")
    print(
        f"objective (soft-L1, f = {F_SCALE}): {res.objective:.5f}; sum of squared relative errors: "
        f"{res.sum_squares:.5f}"
    )
    print(res.table.round(3).to_string(index=False))
    n10 = int((res.table["error_pct"].abs() <= 10.0).sum())
    print(f"{n10} of 6 peaks within ±10 %")
    print("\n" + res.parameters_expression())
    return 0


#: The defaults before calibration (PHYSICS.md §2-6 assumptions): the calibration starts
#: from these, so that re-running it does not depend on the already calibrated defaults.
PRE_CALIBRATION: dict[str, float] = {
    "inlet_area_mm2": 20.0,
    "inlet_cutoff_deg": 163.0,
    "discharge_area_mm2": 50.0,
    "radial_gap_um": 20.0,
    "end_gap_um": 20.0,
    "motor_a1": -0.5,
    "cylinder_inertia_kgm2": 2.0e-3,
    "rotor_inertia_kgm2": 2.6e-4,
}


if __name__ == "__main__":
    raise SystemExit(main())
