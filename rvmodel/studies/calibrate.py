"""Calibration: fit a few parameters the paper does not give to measured data, with uncertainty.

``rvmodel calibrate``::

    rvmodel calibrate                                   # the defaults' fit: Table 3, DEFAULT_FIT
    rvmodel calibrate --fit inlet_cutoff_deg,motor_a1 --prior motor_a1=-0.18±0.08
    rvmodel calibrate --trace rig.csv --inlet-bar-g 3 --speed-rpm 240 --fit inlet_cutoff_deg
    rvmodel calibrate --out fit.toml --json report.json

Method (docs/model.md §8)
----------------------
- **Data**: the six measured Table-3 peaks (default), or one measured trace in the format of
  ``measured/README.md``, whose whole output-torque curve is fitted (model interpolated at
  the trace's crank angles).
- **Residuals**, weighted by an assumed measurement scatter ``data_sd`` (relative, default
  :data:`DATA_SD` = 5 % of the measured peak; an assumption: transducer accuracy and the
  cycle-to-cycle scatter of a peak): ``(model_i − measured_i) / (data_sd · scale_i)`` with
  scale the measured peak (Table 3) or the trace's largest |torque|. A Gaussian prior
  ``NAME=MEAN±SD`` adds the row ``(x − MEAN)/SD``. For Table 3, a case whose cycle-mean
  output torque is negative adds a penalty row (the rig ran with the motor braking).
- **Bounds** are each field's physically plausible range (``Parameters.plausible_range``,
  with its provenance, listed by ``rvmodel params``); a fitted value on a bound is flagged.
- **Optimiser** (deterministic): ``scipy.optimize.least_squares`` (trust-region reflective,
  bounds, step tolerance :data:`FIT_XTOL`) in variables scaled to [0, 1], from the starting
  set's own values (clipped to the bounds); where that fit ends on a bound or does not
  converge, also from the two best points of a fixed grid (5 points for one parameter, 3 per
  parameter otherwise), and the best of the fits is kept.
- **Uncertainty**: covariance (JᵀJ)⁻¹ from the Jacobian at the optimum, multiplied by the
  reduced χ² where that is above 1 (the model misfits by more than ``data_sd``); the
  correlation matrix and the condition number of the scaled Jacobian. Where J is near
  singular (condition number above :data:`PROFILE_CONDITION`), the 1-σ of each parameter
  is taken from a profile instead: the parameter is stepped over its range with the others
  re-fitted, and σ is half the width where χ² stays within one (scaled) unit of the
  minimum ("> range" if it never leaves it).
- **Leave-one-out** (Table 3): fit on five cases (from the full fit's optimum), predict the
  sixth, for each case; the RMS of those prediction errors measures how well the fit
  predicts, not only how well it fits.

The package defaults are the result of ``rvmodel calibrate`` (docs/validation.md shows its
section is its output); fields it does not fit come from physics or a catalogue
(docs/model.md §8: ξ from Table 1, l from the working volume, a₁ and J_m from a motor class,
I_c from a mass estimate).
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import re
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from ..io.measured import load_table3, load_trace
from ..parameters import Parameters
from ..solver import DEFAULT_POLICY, ConvergenceError, simulate

__all__ = ["DEFAULT_FIT", "Data", "Prior", "CalibrationReport", "table3_data", "trace_data", "calibrate",
           "parse_prior"]  # fmt: skip

#: The parameters fitted for the package defaults: the inlet cut-off (no value in the paper,
#: the largest sensitivity) and the motor slope (a catalogue class gives only its order).
DEFAULT_FIT: tuple[str, ...] = ("inlet_cutoff_deg", "motor_a1")
#: Default Gaussian priors of the defaults' fit: the motor class of docs/model.md §5 (0.37 kW,
#: a₁ ≈ −0.18 N·m/(rad/s); the 0.18-0.75 kW classes span −0.09 … −0.4).
DEFAULT_PRIORS: dict[str, tuple[float, float]] = {"motor_a1": (-0.18, 0.1)}
#: Assumed relative scatter of a measured peak (or of a trace point, relative to its peak).
DATA_SD = 0.05
#: Scale (N m) of the positive-mean-torque penalty row (Table 3 only).
MEAN_TORQUE_SCALE = 0.01
#: Residual of a case that fails to run (stall, no periodic state), in units of data_sd.
FAIL_RESIDUAL = 100.0
#: Condition number of the scaled Jacobian above which σ comes from a profile.
PROFILE_CONDITION = 1.0e3
#: Points of a profile over a parameter's range.
PROFILE_POINTS = 9
#: Step tolerance of every fit, in the scaled variables u ∈ [0, 1] (least_squares' ``xtol``):
#: a fit stops once its step is below about 1e-3 of the range. Its default, 1e-8, asks for
#: far less than the model resolves: two runs of one parameter set from different warm
#: starts differ by about 1e-4 of χ² (steady_tol), and past a step of ~1e-3 the fits only
#: wandered in that noise (about half of their evaluations, for steps worth < 0.03 σ).
FIT_XTOL = 1.0e-3
#: Cost tolerance of every fit (least_squares' ``ftol``, default 1e-8): a fit also stops once a
#: good step lowers χ² by less than 0.1 % (≈ 0.01 of the unit that sets σ, at the defaults'
#: χ² ≈ 11). Past that the leave-one-out fits took 1-3 more trial steps, each inside the
#: noise, without moving any prediction by 0.01 percentage point (measured).
FIT_FTOL = 1.0e-3


@dataclass(frozen=True)
class Prior:
    """Gaussian prior on a fitted parameter (units of the field)."""

    mean: float
    sd: float


def parse_prior(text: str) -> tuple[str, Prior]:
    """Parse ``NAME=MEAN±SD`` (or ``NAME=MEAN+-SD``); raise ValueError naming what is wrong."""
    m = re.fullmatch(r"\s*([A-Za-z_]\w*)\s*=\s*([^±+]+?)\s*(?:±|\+-|\+/-)\s*(\S+)\s*", text)
    if not m:
        raise ValueError(f"--prior {text!r}: expected NAME=MEAN±SD (or NAME=MEAN+-SD), e.g. motor_a1=-0.18±0.05")
    name = m.group(1)
    Parameters.field_type(name)
    try:
        mean, sd = float(m.group(2)), float(m.group(3))
    except ValueError:
        raise ValueError(f"--prior {text!r}: MEAN and SD must be numbers") from None
    if not (math.isfinite(mean) and math.isfinite(sd) and sd > 0):
        raise ValueError(f"--prior {text!r}: MEAN must be finite and SD a positive number")
    return name, Prior(mean, sd)


# --- data ----------------------------------------------------------------------------------
@dataclass
class Data:
    """What is fitted: cases (parameter changes) and, per case, the measured values.

    ``kind`` 'peak': one value per case (the peak output torque); 'trace': per case a
    crank-angle array ``angles_deg`` and the measured torques at them.
    """

    kind: str
    labels: list[str]
    cases: list[dict]
    measured: list[np.ndarray]
    scale: list[float]
    angles_deg: list[np.ndarray] = field(default_factory=list)
    source: str = ""

    def subset(self, keep: Sequence[int]) -> Data:
        """The cases ``keep`` (indices) only."""
        angles = [self.angles_deg[i] for i in keep] if self.angles_deg else []
        return Data(self.kind, [self.labels[i] for i in keep], [self.cases[i] for i in keep],
                    [self.measured[i] for i in keep], [self.scale[i] for i in keep], angles, self.source)  # fmt: skip

    def __len__(self):
        return len(self.cases)


def table3_data() -> Data:
    """The paper's Table 3: six measured peak output torques (N m)."""
    t = load_table3()
    labels = [f"{s:g} rpm, {p:g} bar(g)" for s, p in zip(t.speed_rpm, t.inlet_bar_g, strict=True)]
    cases = [dict(speed_rpm=float(s), inlet_pressure_bar_g=float(p)) for s, p in zip(t.speed_rpm, t.inlet_bar_g,
                                                                                      strict=True)]  # fmt: skip
    meas = [np.array([v]) for v in t.measured_peak_Nm]
    return Data("peak", labels, cases, meas, [float(v) for v in t.measured_peak_Nm], source="paper Table 3")


def trace_data(path, inlet_bar_g: float, speed_rpm: float) -> Data:
    """One measured trace (``measured/README.md`` format) at the given operating point."""
    tr = load_trace(path)
    torque = tr["torque_Nm"].to_numpy(float)
    scale = float(np.max(np.abs(torque))) or 1.0
    return Data("trace", [f"trace {speed_rpm:g} rpm, {inlet_bar_g:g} bar(g)"],
                [dict(speed_rpm=float(speed_rpm), inlet_pressure_bar_g=float(inlet_bar_g))], [torque], [scale],
                [tr["crank_angle_deg"].to_numpy(float)], source=str(path))  # fmt: skip


# --- the problem -----------------------------------------------------------------------------
#: Time limit of one model run of a calibration (s): a run stuck for longer counts as one that
#: did not converge, and the fit goes on.
RUN_TIMEOUT_S = 600.0
#: The steady-state policy of a calibration's runs: the solver's, but every run judged by two
#: revolutions at least (no one-revolution check, docs/numerics.md NR-15). The check applies
#: only where the shipped table does, i.e. at the fitted parameters' default values and
#: nowhere near them; its result there differs from the neighbours' by up to about 3e-5 of the
#: torque, more than the fit's finite-difference steps resolve near the optimum, and the fit
#: stopped on its start (measured: inlet_cutoff_deg and motor_a1 returned at their defaults,
#: 182.59 and -0.1532, against 182.44 and -0.15464 without the check).
CALIBRATION_POLICY = dataclasses.replace(DEFAULT_POLICY, one_revolution=False)


def _evaluate(p: Parameters, data: Data, i: int, start):
    """One model run for case i: ((values, mean output torque) or (None, None), the Result or None)."""
    try:
        res = simulate(p, start=start, timeout_s=RUN_TIMEOUT_S, policy=CALIBRATION_POLICY)  # RunTimeout: RuntimeError
    except (ConvergenceError, RuntimeError, ValueError):
        return (None, None), None
    mean = res.summary["mean_output_torque_Nm"]
    if data.kind == "peak":
        return (np.array([res.summary["peak_output_torque_Nm"]]), mean), res
    f = res.frame
    ang = np.mod(data.angles_deg[i], 360.0)
    return (np.interp(ang, f.crank_angle_deg.to_numpy(), f.output_torque_Nm.to_numpy()), mean), res


class _Problem:
    """Residuals of ``data`` as a function of the scaled fitted variables u ∈ [0, 1]."""

    def __init__(self, base, names, data, priors, data_sd, progress, map_fn=map):
        self.base, self.names, self.data, self.priors, self.data_sd = base, list(names), data, priors, data_sd
        self.lo, self.hi = _bounds(names, priors)
        self.progress = progress
        self.map = map_fn
        self.runs = 0
        self._cache = {}
        # the last result of each case: the next evaluation of that case starts from its
        # periodic state (solver.warm_start; fewer revolutions, the same answer to within
        # steady_tol, and the fit stays deterministic: the order of the calls is fixed)
        self._last = {}

    def fork(self) -> _Problem:
        """A problem of its own (no runs yet, no progress bar, cases in the calling thread)
        that starts from copies of this one's cached runs and warm starts."""
        new = _Problem(self.base, self.names, self.data, self.priors, self.data_sd, None)
        new._cache, new._last = dict(self._cache), dict(self._last)
        return new

    def values(self, u) -> dict:
        x = self.lo + np.clip(u, 0.0, 1.0) * (self.hi - self.lo)
        return {n: float(v) for n, v in zip(self.names, x, strict=True)}

    def params(self, u) -> Parameters:
        return self.base.replace(**self.values(u))

    def predict(self, p: Parameters, data: Data | None = None):
        """Model values per case (arrays) and cycle-mean output torques; None where a case fails.

        The cases not yet cached run through ``self.map`` (the builtin ``map``, or a thread
        pool's: the compiled integrator releases the GIL); each starts from its own case's last
        result, so the answer does not depend on how the cases are spread over threads.
        """
        data = self.data if data is None else data
        keys = [(p, tuple(sorted(case.items())), data.kind) for case in data.cases]
        todo = [(i, k) for i, k in enumerate(keys) if k not in self._cache]
        jobs = [(p.replace(**data.cases[i]), data, i, self._last.get(k[1])) for i, k in todo]
        done = self.map(_evaluate, *zip(*jobs, strict=True)) if jobs else ()
        for (_, k), (value, res) in zip(todo, done, strict=True):
            self._cache[k] = value
            if res is not None:
                self._last[k[1]] = res
            self.runs += 1
            if self.progress is not None:
                self.progress.update(1)
        out = [self._cache[k][0] for k in keys]
        means = [self._cache[k][1] for k in keys]
        return out, means

    def residuals(self, u, data: Data | None = None) -> np.ndarray:
        data = self.data if data is None else data
        pred, means = self.predict(self.params(u), data)
        rows = []
        for m, s, y in zip(data.measured, data.scale, pred, strict=True):
            rows.append(np.full(m.size, FAIL_RESIDUAL) if y is None else (y - m) / (self.data_sd * s))
        if data.kind == "peak":
            rows.append(np.array([FAIL_RESIDUAL if m is None else max(0.0, -m / MEAN_TORQUE_SCALE) for m in means]))
        x = self.values(u)
        rows.append(np.array([(x[n] - pr.mean) / pr.sd for n, pr in self.priors.items()]))
        return np.concatenate(rows)


def _bounds(names, priors):
    lo, hi = [], []
    for n in names:
        if Parameters.field_type(n) is not float:
            raise ValueError(f"--fit {n}: only numeric (float) parameters can be fitted")
        rng = Parameters.plausible_range(n)
        if rng is None:
            if n not in priors:
                raise ValueError(
                    f"--fit {n}: no plausible range is declared for it; give a prior (--prior {n}=MEAN±SD)"
                )
            pr = priors[n]
            rng = (pr.mean - 4 * pr.sd, pr.mean + 4 * pr.sd, "prior ± 4 SD")
        lo.append(rng[0])
        hi.append(rng[1])
    return np.array(lo, float), np.array(hi, float)


def _fit(prob: _Problem, data: Data, starts: Sequence[np.ndarray], max_nfev=60, best=None):
    """Best least-squares fit over ``starts`` (scaled variables) and ``best`` (an earlier
    outcome, or None). Returns (u, cost, fun, converged), or None without starts and best."""
    for u0 in starts:
        sol = least_squares(lambda u: prob.residuals(u, data), u0, bounds=(0.0, 1.0), diff_step=0.01,
                            x_scale=1.0, max_nfev=max_nfev, method="trf", xtol=FIT_XTOL, ftol=FIT_FTOL)  # fmt: skip
        if best is None or sol.cost < best[1]:
            best = (np.clip(sol.x, 0.0, 1.0), float(sol.cost), sol.fun, sol.status > 0)
    return best


def _on_bound(u: np.ndarray) -> np.ndarray:
    """Which scaled variables are on a bound (within 1e-3 of the range)."""
    return (u < 1e-3) | (u > 1 - 1e-3)


def _fit_from_starts(prob: _Problem, data: Data):
    """The fit of :func:`_calibrate`: from the starting set's own values first, and from the
    two best points of the fixed grid only where that fit ends on a bound or does not converge.

    Departs from the earlier order (grid, then all three starts, always): a fit from the base
    that converges inside the bounds is a minimum of χ² there, and the grid's starts (~60 % of
    the runs of the defaults' fit) ended on the same minimum to within the model's noise
    (the two grid starts and the base one: 0.02 σ apart). The grid remains for what it was
    for: a base on or beyond a bound, or far enough off that its fit stops on one or fails.
    """
    best = _fit(prob, data, _base_start(prob))
    if best is not None and best[3] and not _on_bound(best[0]).any():
        return best
    scored = sorted(_grid(len(prob.names)), key=lambda u: float(np.sum(prob.residuals(u, data) ** 2)))
    return _fit(prob, data, scored[:2], best=best)


def _base_start(prob: _Problem) -> list[np.ndarray]:
    """The starting set's own values (scaled, clipped to the bounds) as one more start.

    The coarse grid (3 points a parameter) can put both of its best points in another basin
    than the starting set's; a third parameter added to a calibrated set then stopped on a
    bound with a worse χ² than the fit it contains (issue 22: the supply line's area at
    2 mm², χ² 11.9 against 11.4 without it). Starting from the base too cannot do worse.
    """
    x = [getattr(prob.base, n, None) for n in prob.names]
    if any(v is None for v in x):  # a stand-in base without the fields (tests): the grid alone
        return []
    return [np.clip((np.array(x, dtype=float) - prob.lo) / (prob.hi - prob.lo), 0.0, 1.0)]


def _grid(n: int) -> list[np.ndarray]:
    pts = np.linspace(0.0, 1.0, 5 if n == 1 else 3)
    return [np.array(u) for u in itertools.product(pts, repeat=n)]


def _jacobian(prob: _Problem, u: np.ndarray, data: Data, step=0.01) -> np.ndarray:
    """Central-difference Jacobian of the residuals in scaled variables (one-sided at a bound).

    The step of variable j is ``step`` × u_j where that is at least ``step`` / 2, else
    ``step`` / 2. Departs from the earlier fixed step ``step``: least_squares' own
    finite differences (``diff_step``) took u_j + ``step`` × u_j at the optimum, so those
    runs come from the cache and the Jacobian costs half the runs; σ moved by 0.1 %
    (measured on the defaults' fit; steps of 0.005 … 0.02 agree within 0.7 %).
    """
    f0 = prob.residuals(u, data)
    jac = np.empty((f0.size, u.size))
    for j in range(u.size):
        h = max(step * abs(u[j]), 0.5 * step)
        up, dn = u.copy(), u.copy()
        up[j] = min(1.0, u[j] + h)
        dn[j] = max(0.0, u[j] - h)
        jac[:, j] = (prob.residuals(up, data) - prob.residuals(dn, data)) / (up[j] - dn[j])
    return jac


# --- the report ----------------------------------------------------------------------------------
@dataclass
class CalibrationReport:
    """Outcome of :func:`calibrate` (values in the fields' units; see the module docstring)."""

    names: list[str]
    values: dict
    sigma: dict  #: 1-σ per parameter (units of the field); inf where unbounded in its range
    sigma_method: dict  #: 'jacobian' or 'profile' per parameter
    bounds: dict  #: (low, high, provenance) per parameter
    on_bound: list[str]
    correlation: pd.DataFrame
    condition_number: float
    singular_values: list[float]
    chi2_reduced: float
    cases: pd.DataFrame  #: per case: label, measured, model, error_pct (paper's sign)
    loo: pd.DataFrame | None  #: per left-out case: predicted, error_pct, refitted values
    loo_rms_pct: float | None
    params: Parameters
    data_source: str
    priors: dict
    runs: int
    runtime_s: float

    def within_10_pct(self) -> int:
        return int((self.cases["error_pct"].abs() <= 10.0).sum())

    def to_dict(self) -> dict:
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v

        return dict(
            fitted={
                n: dict(
                    value=self.values[n],
                    sigma=clean(self.sigma[n]),
                    sigma_method=self.sigma_method[n],
                    low=self.bounds[n][0],
                    high=self.bounds[n][1],
                    range_provenance=self.bounds[n][2],
                    on_bound=n in self.on_bound,
                )
                for n in self.names
            },  # fmt: skip
            correlation=self.correlation.to_dict(),
            condition_number=clean(self.condition_number),
            singular_values=self.singular_values,
            chi2_reduced=self.chi2_reduced,
            data=self.data_source,
            priors={n: dict(mean=p.mean, sd=p.sd) for n, p in self.priors.items()},
            cases=self.cases.to_dict(orient="records"),
            within_10_pct=self.within_10_pct(),
            leave_one_out=None if self.loo is None else self.loo.to_dict(orient="records"),
            leave_one_out_rms_pct=self.loo_rms_pct,
            runs=self.runs,
            runtime_s=self.runtime_s,
            parameters=self.params.to_dict(),
        )

    def to_text(self) -> str:
        out = [f"rvmodel calibrate: {', '.join(self.names)} against {self.data_source} "
               f"({self.runs} model runs, {self.runtime_s:.1f} s)", "", "fitted parameters:"]  # fmt: skip
        for n in self.names:
            lo, hi, prov = self.bounds[n]
            sig = self.sigma[n]
            s = f"{sig:.3g}" if math.isfinite(sig) else "> range"
            flag = "  ON A BOUND" if n in self.on_bound else ""
            pr = f"; prior {self.priors[n].mean:g}±{self.priors[n].sd:g}" if n in self.priors else ""
            out.append(f"  {n} = {self.values[n]:.5g} ± {s} (1σ, {self.sigma_method[n]}); "
                       f"range {lo:g} … {hi:g} ({prov}){pr}{flag}")  # fmt: skip
        out.append(f"condition number of the scaled Jacobian: {self.condition_number:.3g} "
                   f"(singular values {', '.join(f'{v:.3g}' for v in self.singular_values)}); "
                   f"reduced χ² {self.chi2_reduced:.3g} at data_sd {DATA_SD:g}")  # fmt: skip
        if len(self.names) > 1:
            out += ["correlation:", self.correlation.round(3).to_string()]
        out += ["", "per case (error = 100 (measured − model) / measured):",
                self.cases.round(4).to_string(index=False),
                f"{self.within_10_pct()} of {len(self.cases)} within ±10 %"]  # fmt: skip
        if self.loo is not None:
            out += ["", "leave-one-out (fit on the others, predict this case):",
                    self.loo.round(4).to_string(index=False),
                    f"leave-one-out RMS error: {self.loo_rms_pct:.1f} %"]  # fmt: skip
        return "\n".join(out)


def _profile_sigma(prob, data, u_opt, j, chi2_min, unit):
    """1-σ (scaled units) of parameter j from its profile χ²: the others re-fitted at each of
    PROFILE_POINTS values over the range and at the optimum; σ is half the distance between
    the two crossings of chi2_min + unit (linear interpolation between points), or the one
    crossing's distance where the other side reaches a bound; inf if neither side crosses."""
    others = [i for i in range(u_opt.size) if i != j]

    def chi2_at(g):
        if not others:
            u = u_opt.copy()
            u[j] = g
            return float(np.sum(prob.residuals(u, data) ** 2))

        def sub(v):
            u = u_opt.copy()
            u[j] = g
            u[others] = v
            return prob.residuals(u, data)

        sol = least_squares(sub, u_opt[others], bounds=(0.0, 1.0), diff_step=0.01, max_nfev=20)
        return float(np.sum(sol.fun**2))

    grid = np.unique(np.append(np.linspace(0.0, 1.0, PROFILE_POINTS), u_opt[j]))
    chi2 = np.array([chi2_at(g) for g in grid])
    level = min(chi2_min, chi2.min()) + unit
    k = int(np.argmin(np.abs(grid - u_opt[j])))

    def crossing(step):
        i = k
        while 0 <= i + step < grid.size:
            a, b = chi2[i], chi2[i + step]
            if b > level >= a:
                return grid[i] + (level - a) / (b - a) * (grid[i + step] - grid[i])
            i += step
        return None

    left, right = crossing(-1), crossing(+1)
    if left is None and right is None:
        return math.inf
    if left is None:
        return right - u_opt[j]
    if right is None:
        return u_opt[j] - left
    return 0.5 * (right - left)


def calibrate(base: Parameters | None = None, fit: Sequence[str] = DEFAULT_FIT, data: Data | None = None,
              priors: dict | None = None, loo: bool = True, data_sd: float = DATA_SD,
              progress=None, workers: int = 1) -> CalibrationReport:  # fmt: skip
    """Fit ``fit`` (Parameters field names) to ``data`` (default: Table 3) from ``base``.

    ``priors``: {name: Prior or (mean, sd)}; by default :data:`DEFAULT_PRIORS` for the fitted
    names among them (pass ``{}`` for none). ``progress``: an object with ``update(n)``
    (e.g. a tqdm bar), called once per model run (for the leave-one-out fits once per fit,
    with its runs). ``workers``: cores to use: the cases of one evaluation of the fit, then the
    leave-one-out fits, run in that many threads (the compiled integrator releases the GIL;
    1: all in this thread; the report is the same either way).
    Deterministic. See the module docstring.
    """
    t0 = time.perf_counter()
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers = {workers!r} must be a whole number of cores, at least 1")
    base = Parameters() if base is None else base
    fit = list(dict.fromkeys(fit))
    if not fit:
        raise ValueError("--fit: name at least one parameter")
    if len(fit) > 4:
        raise ValueError(f"--fit: {len(fit)} parameters; six peaks cannot identify more than a few (docs/model.md §8)")
    data = table3_data() if data is None else data
    if priors is None:
        priors = {n: Prior(*v) for n, v in DEFAULT_PRIORS.items() if n in fit}
    priors = {n: (v if isinstance(v, Prior) else Prior(*v)) for n, v in priors.items()}
    for n in priors:
        if n not in fit:
            raise ValueError(f"--prior {n}: not a fitted parameter (fit: {', '.join(fit)})")
    with ThreadPoolExecutor(workers) if workers > 1 else contextlib.nullcontext() as pool:
        prob = _Problem(base, fit, data, priors, data_sd, progress, pool.map if pool is not None else map)
        return _calibrate(prob, fit, data, priors, loo, workers, t0)


def _calibrate(prob: _Problem, fit, data: Data, priors, loo, workers, t0) -> CalibrationReport:
    """The body of :func:`calibrate`: the fit, its uncertainty and the per-case tables."""
    u_opt, cost, fun, _ = _fit_from_starts(prob, data)
    n_res = sum(m.size for m in data.measured)
    dof = max(1, n_res + len(priors) - len(fit))
    chi2_red = float(np.sum(fun**2) / dof)
    scale = max(1.0, chi2_red)

    jac = _jacobian(prob, u_opt, data)
    sv = np.linalg.svd(jac, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    width = prob.hi - prob.lo
    with np.errstate(all="ignore"):
        cov_u = np.linalg.pinv(jac.T @ jac) * scale
    sig_u = np.sqrt(np.clip(np.diag(cov_u), 0.0, None))
    corr = cov_u / np.outer(sig_u, sig_u) if np.all(sig_u > 0) else np.full_like(cov_u, np.nan)
    method = {n: "jacobian" for n in fit}
    if cond > PROFILE_CONDITION:
        chi2_min = float(np.sum(fun**2))
        for j, n in enumerate(fit):
            sig_u[j] = _profile_sigma(prob, data, u_opt, j, chi2_min, scale)
            method[n] = "profile"
    values = prob.values(u_opt)
    sigma = {n: float(sig_u[j] * width[j]) for j, n in enumerate(fit)}
    bounds = {n: (float(prob.lo[j]), float(prob.hi[j]),
                  (Parameters.plausible_range(n) or (0, 0, "prior ± 4 SD"))[2]) for j, n in enumerate(fit)}  # fmt: skip
    on_bound = [n for j, n in enumerate(fit) if _on_bound(u_opt)[j]]
    params = prob.params(u_opt)
    pred, _ = prob.predict(params)
    cases = _case_table(data, pred)
    loo_table, loo_rms = None, None
    if loo and data.kind == "peak" and len(data) > len(fit) + 1:
        loo_table, loo_rms = _leave_one_out(prob, data, u_opt, workers)
    return CalibrationReport(
        names=fit, values=values, sigma=sigma, sigma_method=method, bounds=bounds, on_bound=on_bound,
        correlation=pd.DataFrame(corr, index=fit, columns=fit), condition_number=cond,
        singular_values=[float(v) for v in sv], chi2_reduced=chi2_red, cases=cases, loo=loo_table,
        loo_rms_pct=loo_rms, params=params, data_source=data.source, priors=priors, runs=prob.runs,
        runtime_s=time.perf_counter() - t0,
    )  # fmt: skip


def _case_table(data: Data, pred) -> pd.DataFrame:
    rows = []
    for lab, m, s, y in zip(data.labels, data.measured, data.scale, pred, strict=True):
        if data.kind == "peak":
            model = float(y[0]) if y is not None else math.nan
            rows.append(dict(case=lab, measured_Nm=float(m[0]), model_Nm=model,
                             error_pct=100.0 * (m[0] - model) / m[0]))  # fmt: skip
        else:
            rms = float(np.sqrt(np.mean((y - m) ** 2))) if y is not None else math.nan
            rows.append(dict(case=lab, points=int(m.size), measured_peak_Nm=float(m.max()),
                             model_peak_Nm=float(y.max()) if y is not None else math.nan, rms_Nm=rms,
                             error_pct=100.0 * rms / s))  # fmt: skip
    return pd.DataFrame(rows)


def _loo_fit(prob: _Problem, data: Data, u_opt, i):
    """Leave case i out: fit on the others from u_opt, predict case i. Returns (row, model runs).

    ``prob``: a problem of this case's own (:meth:`_Problem.fork` of the full fit's), so the
    table is the same whether the cases run one after the other or in threads.
    """
    keep = [j for j in range(len(data)) if j != i]
    u_i, _, _, _ = _fit(prob, data.subset(keep), [u_opt])
    pred, _ = prob.predict(prob.params(u_i), data.subset([i]))
    model = float(pred[0][0]) if pred[0] is not None else math.nan
    meas = float(data.measured[i][0])
    row = dict(left_out=data.labels[i], measured_Nm=meas, predicted_Nm=model,
               error_pct=100.0 * (meas - model) / meas)  # fmt: skip
    row.update({f"fit_{n}": v for n, v in prob.values(u_i).items()})
    return row, prob.runs


def _leave_one_out(prob: _Problem, data: Data, u_opt: np.ndarray, workers: int = 1):
    """The leave-one-out table and its RMS error (%); ``workers`` > 1: the fits in that many threads.

    Each fit starts from u_opt with a copy of the full fit's cached runs and warm starts
    (:meth:`_Problem.fork`, all taken before any fit runs): its first evaluation and Jacobian
    at u_opt are the full fit's own, and its runs start from the full fit's periodic states.
    Departs from the earlier process pool: a spawned process paid the import and the load of
    the compiled model (≈ 1.7 s of a ≈ 3 s calibration) and started each case cold; the
    threads share both, and the compiled integrator releases the GIL.
    """
    forks = [prob.fork() for _ in range(len(data))]
    rows = []
    with ThreadPoolExecutor(min(workers, len(data))) if workers > 1 else contextlib.nullcontext() as pool:
        # in case order; the progress bar moves as each fit ends
        for row, runs in (pool.map if pool is not None else map)(_loo_fit, forks, itertools.repeat(data),
                                                                  itertools.repeat(u_opt), range(len(data))):
            rows.append(row)
            prob.runs += runs
            if prob.progress is not None:
                prob.progress.update(runs)
    table = pd.DataFrame(rows)
    return table, float(np.sqrt(np.nanmean(table["error_pct"] ** 2)))
