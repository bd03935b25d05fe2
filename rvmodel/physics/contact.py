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


@jit
def effective_mass(lever_cyl, lever_rotor, i_cyl, i_rotor):
    """Mass (kg) of the two inertias seen at the contact: 1/m = a_c²/I_c + a_r²/I_r.

    lever_cyl = R_c cos γ and lever_rotor = R_rc (m); inertias in kg·m².
    """
    return 1.0 / (lever_cyl * lever_cyl / i_cyl + lever_rotor * lever_rotor / i_rotor)


@jit
def contact_force(s, s_dot, half_clearance, stiffness, damping):
    """Contact force magnitude F ≥ 0 (N) of the vane on a slot wall.

    Parameters
    ----------
    s : float, m        slot-normal displacement of the vane in the slot (0 = centred)
    s_dot : float, m/s  its rate
    half_clearance : float, m   c, the gap on each side
    stiffness : float, N/m      K
    damping : float, N s/m      C

    Returns 0 inside the gap (|s| ≤ c) and max(0, K δ + C δ̇) in contact, δ = |s| − c.
    """
    delta = abs(s) - half_clearance
    if delta <= 0.0:
        return 0.0
    delta_dot = s_dot if s >= 0.0 else -s_dot
    f = stiffness * delta + damping * delta_dot
    return f if f > 0.0 else 0.0
