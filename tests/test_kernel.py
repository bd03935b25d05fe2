"""The kernel's outputs (rvmodel.numerics.kernel.rhs, as recorded in a run's aux rows) against their definitions.

The torque transducer sits between the expander's shaft and the brake motor (paper §3); beyond
it the motor rotor (inertia J_m) is accelerated with the shaft. The transducer therefore reads

    T = −M_m(ω_shaft) + J_m ω̇_shaft,   M_m = Σ a_n (ω_shaft − ω_0)^n (Eq. 23),

with the shaft the rotor (Type-I) or the cylinder (Type-II). The kernel's aux column LOAD is
that torque (it gives the summary's torque extremes) and the frame's output_torque_Nm column
(from the torque balance of the expander's members) must agree with it row by row.
"""

from __future__ import annotations

import numpy as np
import pytest

from rvmodel.numerics import layout as L

RPM = 60.0 / (2.0 * np.pi)

CASES = {
    "I": dict(variant="I"),
    "II": dict(variant="II"),
    "I+flywheel": dict(variant="I", flywheel_inertia_kgm2=5e-3),
    "II, 2 bar(g), 120 rpm, J_m 3e-3": dict(variant="II", inlet_pressure_bar_g=2.0, speed_rpm=120.0,
                                             motor_inertia_kgm2=3e-3),  # fmt: skip
}


def _motor_torque(p, omega, omega_zero):
    """M_m (N m) of Eq. 23 at ω (rad/s), written out from the parameters' a1 … a6."""
    a = [p.motor_a1, p.motor_a2, p.motor_a3, p.motor_a4, p.motor_a5, p.motor_a6]
    dw = omega - omega_zero
    return sum(a_n * dw ** (n + 1) for n, a_n in enumerate(a))


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_transducer_torque_is_minus_motor_torque_plus_motor_inertia_times_acceleration(simulated, case):
    res = simulated(**CASES[case])
    p, run, f = res.params, res.run, res.frame
    assert p.load == "motor" and p.motor_inertia_kgm2 > 0 and p.slot_clearance_mm == 0.0
    aux = run.aux
    if p.variant == "I":
        omega, alpha = run.y[:, L.STATE.W], aux[:, L.AUX.ALPHA]
    else:  # the rigid vane: ω_c = k ω
        omega, alpha = aux[:, L.AUX.K] * run.y[:, L.STATE.W], aux[:, L.AUX.ALPHA_C]
    np.testing.assert_allclose(omega * RPM, f.motor_speed_rpm, rtol=1e-12)  # the shaft's speed, as the frame says
    m_m = _motor_torque(p, omega, run.P[L.PARAM.W0])
    expected = -m_m + p.motor_inertia_kgm2 * alpha
    scale = np.abs(expected).max()
    # the J_m ω̇ term is a visible part of the torque (so that dropping it fails below)
    assert np.abs(p.motor_inertia_kgm2 * alpha).max() > 0.02 * scale
    np.testing.assert_allclose(aux[:, L.AUX.MOTOR], -m_m, rtol=0, atol=1e-9 * scale)  # the motor's own torque
    np.testing.assert_allclose(aux[:, L.AUX.LOAD], expected, rtol=0, atol=1e-9 * scale)  # the kernel, row by row
    np.testing.assert_allclose(f.motor_torque_Nm, -m_m, rtol=0, atol=1e-9 * scale)
    # the frame's column from the members' torque balance: the same torque
    np.testing.assert_allclose(f.output_torque_Nm, expected, rtol=0, atol=1e-6 * scale)
    # and the summary's extremes are taken from it (between rows too, so at least the rows' peak)
    assert res.summary["peak_output_torque_Nm"] >= f.output_torque_Nm.max()
    assert res.summary["peak_output_torque_Nm"] == pytest.approx(f.output_torque_Nm.max(), rel=5e-3)


def test_without_motor_inertia_the_transducer_reads_minus_motor_torque(simulated):
    """J_m = 0 (the paper's M_out = −M_m): output and motor torque are one column."""
    res = simulated(motor_inertia_kgm2=0.0)
    np.testing.assert_allclose(res.frame.output_torque_Nm, res.frame.motor_torque_Nm, rtol=0,
                               atol=1e-6 * res.frame.output_torque_Nm.abs().max())  # fmt: skip
    omega = res.run.y[:, L.STATE.W]
    np.testing.assert_allclose(res.run.aux[:, L.AUX.LOAD], -_motor_torque(res.params, omega, res.run.P[L.PARAM.W0]),
                               rtol=0, atol=1e-9 * res.frame.output_torque_Nm.abs().max())  # fmt: skip
