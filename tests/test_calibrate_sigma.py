"""The calibration's reported 1-σ (rvmodel.studies.calibrate) on a problem whose answer is known.

The model is replaced by a linear one, peak_i = c_i + g_i · (x − x_true) for the fitted
parameters x (inlet cut-off in degrees, motor slope a₁ in N m/(rad/s)), so that weighted least
squares has the closed-form covariance (Jᵀ W J)⁻¹ with W = 1/(data_sd · scale_i)². What runs
is calibrate's own code: the grid, the bounded least-squares fit, the finite-difference
Jacobian in scaled variables, the χ² scaling and the conversion back to the fields' units.

- Exact data (no noise): χ² = 0, so the reported σ must be the closed form (to 1e-6).
- Noisy data (Gaussian, the assumed data_sd): over repeated fits the spread of the fitted
  values and the mean reported σ must both match the closed form within 25 % — a σ doubled
  or halved fails either test.
"""

from __future__ import annotations

import numpy as np
import pytest

from rvmodel.studies import calibrate as cal

NAMES = ("inlet_cutoff_deg", "motor_a1")
TRUE = {"inlet_cutoff_deg": 170.0, "motor_a1": -0.3}
SPEEDS = [120.0, 160.0, 200.0, 240.0, 280.0, 320.0, 360.0, 400.0]
PEAK = {s: 0.4 + 0.001 * s for s in SPEEDS}  # N m at the true values
DATA_SD = 0.05


def _gradient(speed):
    """∂peak/∂x (N m per degree, N m per N m/(rad/s)) of case `speed`: not proportional between cases."""
    return np.array([0.004 - 0.00001 * speed, -0.5 + 0.004 * speed])


class _Light:
    """What calibrate needs of a Parameters: replace() and equality (cheap, no validation)."""

    def __init__(self, **values):
        self.values = values

    def replace(self, **kw):
        return _Light(**{**self.values, **kw})

    def __eq__(self, other):
        return isinstance(other, _Light) and self.values == other.values

    def __hash__(self):
        return hash(tuple(sorted(self.values.items())))


class _Summary:
    def __init__(self, peak):
        self.summary = {"peak_output_torque_Nm": peak, "mean_output_torque_Nm": 0.1}


def _linear_model(p, start=None, **_run_options):  # timeout_s and the like: no run to limit
    v = p.values
    x = np.array([v[n] - TRUE[n] for n in NAMES])
    return _Summary(PEAK[v["speed_rpm"]] + float(_gradient(v["speed_rpm"]) @ x))


@pytest.fixture
def linear(monkeypatch):
    """calibrate with the linear model in place of the expander."""
    monkeypatch.setattr(cal, "simulate", _linear_model)
    monkeypatch.setattr(cal._Problem, "params", lambda self, u: _Light(**self.values(u)))

    def fit(measured):
        data = cal.Data("peak", [f"{s:g} rpm" for s in SPEEDS], [dict(speed_rpm=s) for s in SPEEDS],
                        [np.array([m]) for m in measured], [PEAK[s] for s in SPEEDS], source="linear")  # fmt: skip
        return cal.calibrate(_Light(), fit=NAMES, data=data, priors={}, loo=False, data_sd=DATA_SD)

    return fit


def _closed_form_sigma():
    """√diag (Jᵀ W J)⁻¹ in the fields' units."""
    jac = np.array([_gradient(s) / (DATA_SD * PEAK[s]) for s in SPEEDS])
    cov = np.linalg.inv(jac.T @ jac)
    return dict(zip(NAMES, np.sqrt(np.diag(cov)), strict=True)), cov


def test_sigma_of_exact_data_is_the_closed_form(linear):
    report = linear([PEAK[s] for s in SPEEDS])
    sigma, cov = _closed_form_sigma()
    for n in NAMES:
        assert report.values[n] == pytest.approx(TRUE[n], rel=1e-6)
        assert report.sigma_method[n] == "jacobian"
        assert report.sigma[n] == pytest.approx(sigma[n], rel=1e-6), n
    rho = cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])
    assert report.correlation.loc[NAMES[0], NAMES[1]] == pytest.approx(rho, rel=1e-6)
    # the test's problem is a real one: σ well inside the plausible ranges, the two correlated
    assert sigma["inlet_cutoff_deg"] < 10 and sigma["motor_a1"] < 0.1 and abs(rho) > 0.3


@pytest.mark.slow
def test_sigma_matches_the_spread_of_repeated_noisy_fits(linear):
    """120 data sets with Gaussian noise of the assumed data_sd: the fitted values' standard
    deviation (the true spread) and the mean reported σ each agree with the closed form within
    25 %. Measured: spread 0.97 and 0.92 of it (the sampling error of a standard deviation from
    120 fits is about 7 %), reported σ 1.11 of it (the χ² scaling max(1, χ²_red) raises σ)."""
    rng = np.random.default_rng(20261218)
    sigma, _ = _closed_form_sigma()
    fitted, reported = {n: [] for n in NAMES}, {n: [] for n in NAMES}
    for _ in range(120):
        measured = [PEAK[s] * (1.0 + DATA_SD * rng.standard_normal()) for s in SPEEDS]
        report = linear(measured)
        assert not report.on_bound
        for n in NAMES:
            fitted[n].append(report.values[n])
            reported[n].append(report.sigma[n])
    for n in NAMES:
        spread = np.std(fitted[n], ddof=1)
        assert np.mean(fitted[n]) == pytest.approx(TRUE[n], abs=3 * spread / np.sqrt(120))  # unbiased
        assert spread == pytest.approx(sigma[n], rel=0.25), n
        assert np.mean(reported[n]) == pytest.approx(sigma[n], rel=0.25), n
