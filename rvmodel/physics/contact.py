"""Vane–slot contact with a clearance: vane knocking (docs/model.md §7; beyond the paper's model).

The paper assumes no clearance between the vane and the cylinder's slot, and blames the
"vane knocking" a manufacturing clearance causes for its largest errors (§4.4). Here the
rotor and the cylinder are two degrees of freedom (θ_r, θ_c), coupled only while the vane
touches a slot wall:

- mismatch φ = θ_c − (θ_r − γ(θ_r)); slot-normal displacement s = R_c cos γ · φ;
- free flight while |s| ≤ c (c = clearance/2 per side); penetration δ = |s| − c > 0;
- contact force F = max(0, K δ + C δ̇) ≥ 0 (Kelvin–Voigt), K dominated by the vane's
  bending stiffness 3EI/L³ (steel vane 4 × 25 mm, free length ~10-16 mm: 5e7-4e8 N/m),
  C = 2 ζ √(K m_eff) with ζ set by the coefficient of restitution e of a linear
  spring-dashpot impact, ζ = −ln e / √(π² + ln² e) (lubricated steel e ≈ 0.5-0.8);
- generalised forces by virtual work: Q_c = −sgn(s) F R_c cos γ on the cylinder and
  Q_r = +sgn(s) F R_rc on the rotor (their ratio −1/k, as the rigid kinematics require).

Two optional losses of a lubricated slot (both off by default, which is the model above):

- a Hunt–Crossley term K α δ δ̇ added to the contact force, whose loss grows with the impact
  speed v: for the linear spring 1 − e² ≈ (4/3) α v, e ≈ 1 − (2/3) α v (derived below at
  :func:`hunt_crossley_restitution`); ``contact_restitution = 1`` leaves the pure law;
- the oil film in the gap the vane closes, squeezed out across the flank (parallel plates of
  length L and width b, b ≤ L, long-plate form): F = μ L b³ ḣ / h³, h the remaining gap
  plus a floor h_min (the flanks' roughness), which keeps it bounded as h → 0 and acts in
  contact too. Only the closing film pushes: the opening one cavitates (half-Sommerfeld).

Each loss is booked on its own (layout.STATE.W_IMPACT, W_SQUEEZE): the contact law's
(F − Kδ) δ̇, what it takes beyond the spring's stored ½Kδ², and the film's c_sq ṡ².
"""

from __future__ import annotations

import numpy as np

from .._jit import jit

#: Approach speed (m/s) below which a contact onset is not counted as a knock (a vane
#: settling onto a wall, not striking it).
KNOCK_SPEED_MIN = 1e-3


def damping_ratio(restitution: float) -> float:
    """Damping ratio ζ (-) of a linear spring-dashpot contact with restitution e (-).

    e = exp(−ζπ/√(1−ζ²))  ⇔  ζ = −ln e / √(π² + ln² e).  e = 1 gives ζ = 0 (elastic).
    """
    le = np.log(restitution)
    return float(-le / np.sqrt(np.pi**2 + le**2))


def clipped_restitution(restitution: float) -> float:
    """Restitution (-) the contact law max(0, Kδ + Cδ̇) gives for the nominal ``restitution`` e.

    ζ is set so that the linear spring-dashpot returns e at δ = 0 (:func:`damping_ratio`); the
    law never pulls, so the vane leaves where Kδ + Cδ̇ = 0, i.e. where δ̈ = 0 and the rebound
    speed is largest. With β = ζ/√(1−ζ²) and δ̇ ∝ e^(−βψ)(cos ψ − β sin ψ), ψ = ω_d t, that
    is at ψ* = π − atan(2β/(1 − β²)): e' = e^(−βψ*) |cos ψ* − β sin ψ*| (0.718 for e = 0.7).
    """
    z = damping_ratio(restitution)
    b = z / np.sqrt(1.0 - z * z)
    psi = np.pi - np.arctan2(2.0 * b, 1.0 - b * b)
    return float(np.exp(-b * psi) * abs(np.cos(psi) - b * np.sin(psi)))


@jit
def effective_mass(lever_cyl, lever_rotor, i_cyl, i_rotor):
    """Mass (kg) of the two inertias seen at the contact: 1/m = a_c²/I_c + a_r²/I_r.

    lever_cyl = R_c cos γ and lever_rotor = R_rc (m); inertias in kg·m².
    """
    return 1.0 / (lever_cyl * lever_cyl / i_cyl + lever_rotor * lever_rotor / i_rotor)


@jit
def contact_force(s, s_dot, half_clearance, stiffness, damping, hc_damping=0.0):
    """Contact force magnitude F ≥ 0 (N) of the vane on a slot wall.

    Parameters
    ----------
    s : float, m        slot-normal displacement of the vane in the slot (0 = centred)
    s_dot : float, m/s  its rate
    half_clearance : float, m   c, the gap on each side
    stiffness : float, N/m      K
    damping : float, N s/m      C
    hc_damping : float, s/m     Hunt–Crossley α (0: Kelvin–Voigt only)

    Returns 0 inside the gap (|s| ≤ c) and max(0, K δ + C δ̇ + K α δ δ̇) in contact, δ = |s| − c.
    """
    delta = abs(s) - half_clearance
    if delta <= 0.0:
        return 0.0
    delta_dot = s_dot if s >= 0.0 else -s_dot
    f = stiffness * delta + damping * delta_dot
    if hc_damping != 0.0:  # (a branch: α = 0 gives the earlier force to the last bit)
        f += stiffness * hc_damping * delta * delta_dot
    return f if f > 0.0 else 0.0


@jit
def contact_loss_power(s, s_dot, half_clearance, stiffness, force):
    """Power (W) the contact law of force ``force`` (N, :func:`contact_force`) dissipates.

    (F − K δ) δ̇ in contact, 0 in the gap: the contact's power F δ̇ less the rate of the
    spring's stored energy ½ K δ². Never negative: where F is clipped to 0 the vane leaves
    faster than the spring relaxes (δ̇ < 0) and the stored energy is lost.
    """
    delta = abs(s) - half_clearance
    if delta <= 0.0:
        return 0.0
    delta_dot = s_dot if s >= 0.0 else -s_dot
    return (force - stiffness * delta) * delta_dot


@jit
def squeeze_damping(s, s_dot, half_clearance, coefficient, film_min):
    """Damping coefficient c_sq (N s/m) of the oil film the vane squeezes, F = c_sq ṡ.

    c_sq = μ L b³ / h³ with μ L b³ = ``coefficient`` (N s m², :func:`squeeze_coefficient`)
    and h = max(0, c − sgn(ṡ) s) + h_min the film the vane is closing (the gap ahead of it,
    m) plus the floor ``film_min`` (m). 0 for a dry slot (``coefficient`` = 0).
    """
    if coefficient <= 0.0:
        return 0.0
    h = half_clearance - s if s_dot >= 0.0 else half_clearance + s
    h = (h if h > 0.0 else 0.0) + film_min
    return coefficient / (h * h * h)


def squeeze_coefficient(viscosity, flank_a, flank_b) -> float:
    """μ L b³ (N s m²) of a flank of sides ``flank_a``, ``flank_b`` (m), oil viscosity μ (Pa s).

    The long-plate squeeze film (b the shorter side, the oil escaping across it); for a
    square plate the exact coefficient is 0.42 of this (the viscosity range covers it).
    """
    b, length = min(flank_a, flank_b), max(flank_a, flank_b)
    return float(viscosity * length * b**3)


def hunt_crossley_restitution(alpha, speed):
    """Restitution e (-) of a linear spring with the Hunt–Crossley term K α δ δ̇ at impact
    speed ``speed`` (m/s), α in s/m, to first order in α v.

    Energy lost in one contact, with the undamped δ = (v/Ω) sin Ωt, Ω² = K/m:
    ∫ K α δ δ̇² dt = K α (v³/Ω²)(2/3) = (2/3) m α v³, so 1 − e² = (4/3) α v.
    """
    return np.sqrt(np.maximum(0.0, 1.0 - 4.0 / 3.0 * alpha * np.asarray(speed, dtype=float)))
