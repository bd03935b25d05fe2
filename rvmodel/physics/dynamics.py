"""Rotational dynamics of rotor and cylinder (paper §2.3.2, Eq. 15-20, 24; docs/model.md §6).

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

import numpy as np

from .._jit import inline_jit, jit
from .contact import contact_force, contact_loss_power, effective_mass, squeeze_damping
from .loads import motor_torque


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


@inline_jit
def rigid_dynamics(drive, omega, k, kp, i_rotor, i_cyl, type2, constant_speed, coeffs, omega_zero):
    """Rigid vane: accelerations and load for the motor or the ideal speed controller.

    The ideal speed controller holds the *shaft* speed constant: the rotor's for Type-I,
    the cylinder's for Type-II (then ω = ω_set/k and θ̈ = −k' ω²/k, so θ̈_c = 0), and the
    load is whatever torque keeps it so. The motor load is Eq. 23 at the shaft speed.

    Returns
    -------
    alpha, alpha_c : rad/s² (rotor, cylinder)
    load_shaft : N·m, torque delivered to the load at the shaft (= −M_m)
    load_theta : N·m, the same referred to θ (virtual work: × k for Type-II)
    """
    # the motor's torque at every call, also where the speed controller holds the shaft (then
    # unused): the array ``coeffs`` is last used outside the branches, which lets numba drop
    # its reference count once inlined into kernel.rhs (_jit.inline_jit)
    motor = motor_torque(k * omega if type2 else omega, omega_zero, coeffs)
    if constant_speed:
        alpha = -kp * omega * omega / k if type2 else 0.0
        load_theta = drive - (i_rotor + i_cyl * k * k) * alpha - i_cyl * k * kp * omega * omega
        load_shaft = load_theta / k if type2 else load_theta
    else:
        load_shaft = -motor
        load_theta = k * load_shaft if type2 else load_shaft
        alpha = rigid_acceleration(drive, load_theta, omega, k, kp, i_rotor, i_cyl)
    return alpha, k * alpha + kp * omega * omega, load_shaft, load_theta


@jit
def slot_displacement(theta, phi, omega_c, omega, r_rotor, r_cyl):
    """Slot-normal displacement s = R_c cos γ · φ (m) of the vane and its rate ds/dt (m/s).

    φ = θ_c − (θ − γ(θ)) (rad) is the cylinder's lead over the rigid-vane position, so
    dφ/dt = ω_c − k ω; R_c cos γ = √(R_c² − ε² sin²θ).
    """
    eps = r_cyl - r_rotor
    sn, cs = np.sin(theta), np.cos(theta)
    d = np.sqrt(r_cyl * r_cyl - eps * eps * sn * sn)
    dd = -eps * eps * sn * cs / d  # d(R_c cos γ)/dθ
    k = 1.0 - eps * cs / d
    return d * phi, d * (omega_c - k * omega) + dd * omega * phi


@inline_jit
def clearance_dynamics(theta, drive, omega, phi, omega_c, r_rotor, r_cyl, r_rc, k, i_rotor, i_cyl, type2,
                       constant_speed, coeffs, omega_zero, half_clearance, stiffness, zeta, coupled=False,
                       coupling_torque=0.0, hc_damping=0.0, squeeze=0.0, film_min=1e-6):  # fmt: skip
    """Rotor and cylinder as two degrees of freedom coupled by the vane–slot contact (§7).

    I_r θ̈_r = M_g − M_f − [load on rotor] + Q_r,   I_c θ̈_c = −[load on cylinder] + Q_c,
    Q_c = −N R_c cos γ,  Q_r = +N R_rc, N = sgn(s) F + c_sq ṡ the vane's slot-normal force
    (contact law and squeeze film, physics.contact). The ideal speed controller holds
    the shaft member's speed (θ̈ = 0 of the rotor for Type-I, of the cylinder for Type-II).
    With ``coupled`` the shaft drives the motor rotor through the transducer coupling, whose
    torque ``coupling_torque`` (N·m) is the load on the shaft instead of the motor curve; the
    caller integrates the motor rotor (docs/model.md §5; kernel.rhs). ``hc_damping`` (s/m),
    ``squeeze`` (N s m²) and ``film_min`` (m): the optional losses (physics.contact; 0: none).

    Returns
    -------
    alpha, alpha_c : rad/s²
    load_shaft : N·m at the shaft       load_theta : N·m, shaft power / ω (for the work books)
    normal : N, the slot-normal force N, signed by the slot wall (+ for s > 0)
    phi_dot : rad/s
    """
    out = clearance_dynamics_losses(theta, drive, omega, phi, omega_c, r_rotor, r_cyl, r_rc, k, i_rotor, i_cyl,
                                    type2, constant_speed, coeffs, omega_zero, half_clearance, stiffness, zeta,
                                    coupled, coupling_torque, hc_damping, squeeze, film_min)  # fmt: skip
    return out[0], out[1], out[2], out[3], out[4], out[5]


@inline_jit
def clearance_dynamics_losses(theta, drive, omega, phi, omega_c, r_rotor, r_cyl, r_rc, k, i_rotor, i_cyl, type2,
                              constant_speed, coeffs, omega_zero, half_clearance, stiffness, zeta, coupled,
                              coupling_torque, hc_damping, squeeze, film_min):  # fmt: skip
    """:func:`clearance_dynamics`, and the powers (W) its contact law and squeeze film
    dissipate (physics.contact.contact_loss_power; c_sq ṡ²) as two more results."""
    s_n, s_dot = slot_displacement(theta, phi, omega_c, omega, r_rotor, r_cyl)
    motor = motor_torque(omega_c if type2 else omega, omega_zero, coeffs)  # at every call: see rigid_dynamics
    lever_c = np.sqrt(r_cyl * r_cyl - (r_cyl - r_rotor) ** 2 * np.sin(theta) ** 2)
    if constant_speed:  # the drive holds the shaft member: only the free one moves at the contact
        m_eff = i_rotor / (r_rc * r_rc) if type2 else i_cyl / (lever_c * lever_c)
    else:
        m_eff = effective_mass(lever_c, r_rc, i_cyl, i_rotor)
    damping = 2.0 * zeta * np.sqrt(stiffness * m_eff)
    f = contact_force(s_n, s_dot, half_clearance, stiffness, damping, hc_damping)
    c_sq = squeeze_damping(s_n, s_dot, half_clearance, squeeze, film_min)
    sg = 1.0 if s_n >= 0.0 else -1.0
    normal = sg * f + c_sq * s_dot
    q_c = -normal * lever_c
    q_r = normal * r_rc
    if type2:
        if constant_speed:
            alpha_c = 0.0
            load_shaft = q_c
        else:
            load_shaft = coupling_torque if coupled else -motor
            alpha_c = (q_c - load_shaft) / i_cyl
        alpha = (drive + q_r) / i_rotor
        load_theta = load_shaft * omega_c / omega
    else:
        if constant_speed:
            alpha = 0.0
            load_shaft = drive + q_r
        else:
            load_shaft = coupling_torque if coupled else -motor
            alpha = (drive - load_shaft + q_r) / i_rotor
        alpha_c = q_c / i_cyl
        load_theta = load_shaft
    p_impact = contact_loss_power(s_n, s_dot, half_clearance, stiffness, f)
    return alpha, alpha_c, load_shaft, load_theta, normal, omega_c - k * omega, p_impact, c_sq * s_dot * s_dot


def torque_components(gas, friction, alpha, alpha_c, k, i_rotor, i_cyl, variant):
    """Torque components the paper plots (Fig. 7, 12), referred to the output shaft (N·m).

    Type-I (shaft on the rotor):  M_out = M_g − M_f − I_r θ̈ − I_c θ̈_c k.
    Type-II (shaft on the cylinder), each θ-torque divided by k (virtual work):
        M_out = (M_g − M_f − I_r θ̈)/k − I_c θ̈_c.
    For the rigid vane θ̈_c = k θ̈ + k' ω². With a slot clearance the same identities hold
    with the actual accelerations, because the vane's torques on cylinder and rotor are in
    the ratio −1/k (docs/model.md §7). Returns gas, friction, rotor inertia, cylinder inertia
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
