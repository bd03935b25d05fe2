"""Friction (paper Eq. 22) and load (paper Eq. 23) torques, N·m."""

from __future__ import annotations

from .._jit import jit


@jit
def friction_torque(m_gas, omega, xi, zeta, signed):
    """Friction torque M_f (N·m) opposing the rotor, referred to θ.

    Default (``signed`` False): M_f = ξ |M_g| + ζ ω. The paper's Eq. 22 prints
    M_f = ξ M_g + ζ θ_r: its second term is described as "a proportion of the rotation
    speed" acting as damping, so it is ζ ω (θ_r, an angle, would make friction grow
    without bound); and friction opposes motion, so the gas-torque part is taken in
    magnitude. ``signed`` True gives the literal ξ M_g + ζ ω for comparison: it turns
    into a driving torque wherever M_g < 0 (the discharge-dominated part of the cycle).

    Parameters
    ----------
    m_gas : float, N·m     omega : float, rad/s     xi : float, -     zeta : float, N·m·s/rad
    """
    if signed:
        return xi * m_gas + zeta * omega
    return xi * abs(m_gas) + zeta * omega


@jit
def motor_torque(omega, omega_zero, coeffs):
    """Motor torque M_m (N·m) of the paper's Eq. 23, a polynomial of Δω = ω − ω_0.

    M_m = a₁Δω + a₂Δω² + … + a₆Δω⁶; ω_0 (rad/s) is the zero-torque speed set by the
    frequency controller; M_m < 0 (braking) above ω_0 for a₁ < 0. ``coeffs`` holds a₁…a₆
    in N·m/(rad/s)^n. The load torque on the expander shaft is −M_m.
    """
    dw = omega - omega_zero
    m = 0.0
    x = dw
    for i in range(coeffs.shape[0]):
        m += coeffs[i] * x
        x *= dw
    return m
