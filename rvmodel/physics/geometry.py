"""Geometry and kinematics of the revolving vane mechanism (paper §2.1, §2.3.1).

All functions take SI lengths (m) and angles in radians, and work on scalars or numpy
arrays (they are compiled with numba and are the same code the integrator calls). θ is
the rotor angle measured from the rotor–cylinder tangency point (fixed in space);
ε = R_c − R_r is the eccentricity.

References
----------
Tan, K.M., Ooi, K.T. et al., "Torque Characteristics of the Revolving Vane Air Expander",
Machines 2020, 8(3), 58 (the paper). Equation numbers below refer to it.
"""

from __future__ import annotations

import numpy as np

from .._jit import jit

TWO_PI = 2.0 * np.pi


@jit
def trig(theta, r_rotor, r_cyl):
    """ε = R_c − R_r, sin θ, cos θ and D = √(R_c² − ε² sin²θ) = R_c cos γ (m).

    The terms all of the kinematics below share: :func:`rvmodel.numerics.kernel.rhs` computes them
    once per call (a sin/cos pair costs ~10 ns and rhs needs them for six functions).
    """
    eps = r_cyl - r_rotor
    s, c = np.sin(theta), np.cos(theta)
    return eps, s, c, np.sqrt(r_cyl**2 - (eps * s) ** 2)


@jit
def vane_length(theta, r_rotor, r_cyl):
    """Distance from the rotor centre to the cylinder wall along the vane, R_rc (m).

    Eq. 11: R_rc(θ) = √(R_c² − ε² sin²θ) − ε cos θ, so R_rc(0) = R_r and
    R_rc(π) = R_c + ε.

    Parameters
    ----------
    theta : numeric, rad
    r_rotor, r_cyl : float, m
    """
    eps, _, c, root = trig(theta, r_rotor, r_cyl)
    return root - eps * c


@jit
def vane_length_derivative(theta, r_rotor, r_cyl):
    """dR_rc/dθ (m/rad), analytic derivative of :func:`vane_length`."""
    eps, s, c, root = trig(theta, r_rotor, r_cyl)
    return _vane_length_derivative(eps, s, c, root)


@jit
def _vane_length_derivative(eps, s, c, root):
    return -(eps**2) * s * c / root + eps * s


@jit
def gamma(theta, r_rotor, r_cyl):
    """Angle γ (rad) at the wall point between the vane line and the cylinder radius.

    Law of sines in the triangle O_c O_r W (Eq. 18, f₁): sin γ = ε sin θ / R_c.
    """
    eps = r_cyl - r_rotor
    return np.arcsin(eps * np.sin(theta) / r_cyl)


@jit
def _gamma(eps, s, r_cyl):
    """γ (rad) of :func:`gamma` from ε and sin θ."""
    return np.arcsin(eps * s / r_cyl)


@jit
def cylinder_angle(theta, r_rotor, r_cyl):
    """Cylinder angle θ_c = θ − γ(θ) (rad) of a rigid vane (no slot clearance)."""
    return theta - gamma(theta, r_rotor, r_cyl)


@jit
def kinematic_ratio(theta, r_rotor, r_cyl):
    """Kinematic ratio k = dθ_c/dθ = R_rc / (R_c cos γ) (dimensionless).

    The factor in the paper's Eq. 20. For the prototype k runs from R_r/R_c = 0.829 at
    θ = 0 to (R_c + ε)/R_c = 1.171 at θ = π.
    """
    eps, _, c, root = trig(theta, r_rotor, r_cyl)  # root = R_c cos γ
    return _kinematic_ratio(eps, c, root)


@jit
def _kinematic_ratio(eps, c, root):
    return 1.0 - eps * c / root


@jit
def kinematic_ratio_derivative(theta, r_rotor, r_cyl):
    """k'(θ) = dk/dθ (1/rad), analytic.

    With D = √(R_c² − ε² sin²θ) = R_c cos γ and k = 1 − ε cos θ / D:
    k' = ε sin θ / D − ε³ cos²θ sin θ / D³.
    """
    eps, s, c, d = trig(theta, r_rotor, r_cyl)
    return _kinematic_ratio_derivative(eps, s, c, d)


@jit
def _kinematic_ratio_derivative(eps, s, c, d):
    return eps * s / d - eps**3 * c * c * s / d**3


@jit
def swept_area_integral(theta, r_rotor, r_cyl, length):
    """Swept volume S(θ) = (l/2) ∫₀^θ (R_rc² − R_r²) dφ (m³), θ in [0, 2π].

    The paper's Eq. 13 carries a stray factor θ_r in front of the integral; it is a typo
    (with it, the volume over one revolution would not equal the crescent volume
    π(R_c² − R_r²) l). The integral has the closed form used here:
    ∫ R_rc² dφ = ∫ (R_c² − ε² sin²φ + ε² cos²φ − 2ε cos φ √(R_c² − ε² sin²φ)) dφ, and
    ∫ cos φ √(R_c² − ε² sin²φ) dφ is elementary in u = ε sin φ.
    """
    eps, s, c, root = trig(theta, r_rotor, r_cyl)
    return _swept_area_integral(theta, eps, s, c, root, _gamma(eps, s, r_cyl), r_rotor, r_cyl, length)


@jit
def _swept_area_integral(theta, eps, s, c, root, gam, r_rotor, r_cyl, length):
    """S(θ) of :func:`swept_area_integral` from :func:`trig`'s terms and γ = asin(ε sin θ / R_c)."""
    u = eps * s
    # ∫₀^θ (R_c² − ε² sin²φ + ε² cos²φ) dφ = R_c² θ + ε² sin θ cos θ
    a = r_cyl**2 * theta + eps**2 * s * c
    # ∫₀^θ 2ε cos φ √(R_c² − ε² sin²φ) dφ = u√(R_c² − u²) + R_c² asin(u/R_c)
    b = u * root + r_cyl**2 * gam
    return 0.5 * length * (a - b - r_rotor**2 * theta)


@jit
def swept_area_rate(theta, r_rotor, r_cyl, length):
    """dS/dθ = (l/2)(R_rc² − R_r²) (m³/rad)."""
    rrc = vane_length(theta, r_rotor, r_cyl)
    return 0.5 * length * (rrc**2 - r_rotor**2)


@jit
def crescent_volume(r_rotor, r_cyl, length):
    """Total volume between rotor and cylinder, S(2π) = π(R_c² − R_r²) l (m³)."""
    return np.pi * (r_cyl**2 - r_rotor**2) * length


@jit
def chamber_volumes(theta, r_rotor, r_cyl, length, vane_thickness, dead_volume):
    """Suction and discharge chamber volumes and their θ-derivatives.

    V_s = V₀ + S(θ) − (t l/2)(R_rc − R_r),  V_d = V₀ + S(2π) − S(θ) − (t l/2)(R_rc − R_r).
    The vane (thickness t) protrudes R_rc − R_r from the rotor; half of it is taken out of
    each chamber. V₀ is a dead (port) volume, an assumption.

    Parameters
    ----------
    theta : numeric, rad in [0, 2π]
    r_rotor, r_cyl, length, vane_thickness : float, m
    dead_volume : float, m³

    Returns
    -------
    v_s, dv_s, v_d, dv_d : m³, m³/rad, m³, m³/rad
    """
    eps, s, c, root = trig(theta, r_rotor, r_cyl)
    gam = _gamma(eps, s, r_cyl)
    return _chamber_volumes(theta, eps, s, c, root, gam, r_rotor, r_cyl, length, vane_thickness, dead_volume)


@jit
def _chamber_volumes(theta, eps, s, c, root, gam, r_rotor, r_cyl, length, vane_thickness, dead_volume):
    """:func:`chamber_volumes` from :func:`trig`'s terms and γ (shared with the kernel's other kinematics)."""
    rrc = root - eps * c
    drrc = _vane_length_derivative(eps, s, c, root)
    swept = _swept_area_integral(theta, eps, s, c, root, gam, r_rotor, r_cyl, length)
    ds = 0.5 * length * (rrc**2 - r_rotor**2)
    vane = 0.5 * vane_thickness * length * (rrc - r_rotor)
    dvane = 0.5 * vane_thickness * length * drrc
    total = crescent_volume(r_rotor, r_cyl, length)
    v_s = dead_volume + swept - vane
    v_d = dead_volume + total - swept - vane
    return v_s, ds - dvane, v_d, -ds - dvane


@jit
def chamber_wall_areas(theta, v_s, v_d, r_rotor, r_cyl, length):
    """Wetted wall areas (m²) of the suction and discharge chambers, for heat transfer.

    Two end faces (V/l each) plus the rotor arc R_r θ, the cylinder arc R_c θ_c
    (θ_c = θ − γ) and the vane face R_rc − R_r, times the length l; the discharge chamber
    has the complementary arcs. An estimate: the paper gives none.

    Parameters: theta in rad; v_s, v_d in m³; r_rotor, r_cyl, length in m.
    """
    return _chamber_wall_areas(theta, gamma(theta, r_rotor, r_cyl), vane_length(theta, r_rotor, r_cyl), v_s, v_d,
                               r_rotor, r_cyl, length)  # fmt: skip


@jit
def _chamber_wall_areas(theta, gam, rrc, v_s, v_d, r_rotor, r_cyl, length):
    """:func:`chamber_wall_areas` from γ and R_rc (computed once in the kernel)."""
    th_c = theta - gam
    side = rrc - r_rotor
    a_s = 2.0 * v_s / length + length * (r_rotor * theta + r_cyl * th_c + side)
    a_d = 2.0 * v_d / length + length * (r_rotor * (TWO_PI - theta) + r_cyl * (TWO_PI - th_c) + side)
    return a_s, a_d


def angle_at_swept_volume(volume, r_rotor, r_cyl, length, vane_thickness=0.0, dead_volume=0.0):
    """Rotor angle (rad) at which the suction volume V_s reaches ``volume`` (m³).

    Used to read the paper's "working volume 12 cm³" as an inlet cut-off angle
    (docs/model.md §1: ≈ 163° without the vane correction, ≈ 166° with it).
    """
    from scipy.optimize import brentq

    def f(th):
        return chamber_volumes(th, r_rotor, r_cyl, length, vane_thickness, dead_volume)[0] - volume

    return brentq(f, 1e-9, TWO_PI - 1e-9)
