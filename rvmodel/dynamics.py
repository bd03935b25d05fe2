"""Rotational dynamics of rotor and cylinder (paper §2.3.2, Eq. 15-20, 24; PHYSICS.md §6).

Rigid vane (no slot clearance): one degree of freedom θ (rotor angle), the cylinder
following with θ_c = θ − γ(θ), ω_c = k ω. Kinetic energy ½(I_r + I_c k²) ω², so

    (I_r + I_c k²) θ̈ + I_c k k' ω² = M_g − M_f − M_load,θ,

with M_load,θ = M_load (Type-I, shaft on the rotor) or k M_load (Type-II, shaft on the
cylinder; virtual work through the shaft). This is the paper's Eq. 24 with
θ̈_c = k θ̈ + k' ω² substituted: Eq. 24 as printed is implicit in θ̈. The flywheel adds its
inertia to the shaft member (the caller folds it into I_r or I_c). The paper's Eq. 16 term
m_b R_b φ̇_b² lacks a square on R_b; it belongs to the vane-bush variant, not modelled.
"""

from __future__ import annotations

from ._jit import jit


@jit
def rigid_acceleration(drive, load_theta, omega, k, kp, i_rotor, i_cyl):
    """Rotor angular acceleration θ̈ (rad/s²) of the rigid-vane mechanism.

    Parameters
    ----------
    drive : float, N·m       (M_g − M_f, referred to θ)
    load_theta : float, N·m  (load torque referred to θ: M_load or k M_load)
    omega : float, rad/s     k : float, -     kp : float, 1/rad (dk/dθ)
    i_rotor, i_cyl : float, kg·m² (including any flywheel on that member)
    """
    return (drive - load_theta - i_cyl * k * kp * omega * omega) / (i_rotor + i_cyl * k * k)


@jit
def rigid_load_for_constant_speed(drive, omega, k, kp, i_cyl):
    """Load torque referred to θ (N·m) that holds ω constant (ideal speed controller)."""
    return drive - i_cyl * k * kp * omega * omega


def torque_components(gas, friction, alpha, alpha_c, k, i_rotor, i_cyl, variant):
    """Torque components the paper plots (Fig. 7, 12), referred to the output shaft (N·m).

    Type-I (shaft on the rotor):  M_out = M_g − M_f − I_r θ̈ − I_c θ̈_c k.
    Type-II (shaft on the cylinder), each θ-torque divided by k (virtual work):
        M_out = (M_g − M_f − I_r θ̈)/k − I_c θ̈_c.
    For the rigid vane θ̈_c = k θ̈ + k' ω². With a slot clearance the same identities hold
    with the actual accelerations, because the vane's torques on cylinder and rotor are in
    the ratio −1/k (PHYSICS.md §7). Returns gas, friction, rotor inertia, cylinder inertia
    and output torque; output = gas − friction − rotor inertia − cylinder inertia in both
    variants. Works on numpy arrays.

    Parameters
    ----------
    gas, friction : N·m (referred to θ)    alpha, alpha_c : rad/s² (rotor, cylinder)
    k : - (kinematic ratio)                i_rotor, i_cyl : kg·m² (with the flywheel)
    variant : 'I' or 'II'
    """
    if variant == "I":
        g, f, r, c = gas, friction, i_rotor * alpha, i_cyl * alpha_c * k
    else:
        g, f, r, c = gas / k, friction / k, i_rotor * alpha / k, i_cyl * alpha_c
    return g, f, r, c, g - f - r - c
