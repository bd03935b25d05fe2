"""Cross-section of the revolving vane expander at a rotor angle: coordinates for drawing.

Pure numpy; no plotting. The dashboard draws these outlines to scale so that a student
sees the rotor, the cylinder, the vane, the slot and the two working chambers at the current
crank angle (paper Figs. 1 and 2).

Frame and conventions (all lengths in metres, angles in radians)
-----------------------------------------------------------------
- Origin at the cylinder centre O_c; the rotor–cylinder tangency point T is fixed in space at
  ``(0, R_c)`` (top of the picture), so the rotor centre is O_r = ``(0, ε)``, ε = R_c − R_r.
- The rotor angle θ is measured from the direction O_r→T and increases counter-clockwise:
  the vane points along u(θ) = (−sin θ, cos θ) from O_r.
- The vane centre line meets the bore at the wall point W = O_r + R_rc(θ) u(θ) (Eq. 11),
  which lies at the cylinder angle θ_c = θ − γ(θ) seen from O_c (rigid vane, Eq. 18).
- The suction (expansion) chamber is the part of the crescent between T and the trailing
  face of the vane (rotor angles 0…θ); the discharge chamber is the rest (θ…2π).

The rigid kinematics θ_c = θ − γ let the vane turn by γ relative to the cylinder radius at
W (up to asin(ε/R_c) ≈ 9.9° for the prototype); the paper's generic mechanism takes this up
in a vane bush (Fig. 1), the prototype in a slot cut into the cylinder. The slot is drawn
at the cylinder angle θ_c, with its mouth at W and its axis along the vane (as the bush
holds it), of width t + c for a slot clearance c.

References
----------
Tan, K.M., Ooi, K.T. et al., "Torque Characteristics of the Revolving Vane Air Expander",
Machines 2020, 8(3), 58, Eqs. 11, 12, 18 and Figs. 1, 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import plain
from . import geometry
from .geometry import TWO_PI

# The drawing uses the geometry's plain-Python forms (_jit.plain; equal to round-off): the
# dashboard draws a section as a page opens, and compiling there on a first start would hold
# the server's interpreter, which must keep serving. For 181 points numpy is as quick.
vane_length = plain(geometry.vane_length)
cylinder_angle = plain(geometry.cylinder_angle)

__all__ = ["Section", "cross_section", "polygon_area", "section_of"]


@dataclass(frozen=True)
class Section:
    """Outlines of the machine at one rotor angle. Every array is in metres.

    Attributes
    ----------
    theta, theta_c : float, rad
        Rotor angle and cylinder angle θ_c = θ − γ(θ).
    bore_radius, outer_radius : float, m
        Radius R_c of the bore and of the cylinder body's outline (both about O_c).
    bore : (2, n) array
        Cylinder bore circle, radius R_c about O_c (closed).
    cylinder_outer : (2, n) array
        Outer outline of the cylinder body (closed), radius ``outer_radius``.
    rotor : (2, n) array
        Rotor circle, radius R_r about O_r (closed).
    rotor_centre, wall_point, tangency : (2,) arrays
        O_r, the wall point W where the vane centre line meets the bore, and T.
    vane : (2, 4) array
        Vane rectangle: thickness t, from the rotor surface out to R_r + vane length
        along u(θ) (corners in order: root trailing, tip trailing, tip leading, root leading).
    slot : (2, 4) array
        Slot rectangle in the cylinder: mouth centred on W, axis along u(θ), width t + c,
        depth from the bore to just beyond ``outer_radius`` … see :func:`cross_section`.
    suction, discharge : (2, m) arrays
        Chamber polygons (closed: first point not repeated). Empty (2, 0) when the vane
        covers the whole chamber (θ within the vane's half-width of 0 or 2π).
    """

    theta: float
    theta_c: float
    bore_radius: float
    outer_radius: float
    bore: np.ndarray
    cylinder_outer: np.ndarray
    rotor: np.ndarray
    rotor_centre: np.ndarray
    wall_point: np.ndarray
    tangency: np.ndarray
    vane: np.ndarray
    slot: np.ndarray
    suction: np.ndarray
    discharge: np.ndarray


def _u(phi):
    """Unit vector at rotor angle φ (rad) from +y, counter-clockwise: (−sin φ, cos φ)."""
    return np.array([-np.sin(phi), np.cos(phi)])


def _circle(cx, cy, r, n):
    a = np.linspace(0.0, TWO_PI, n)
    return np.array([cx + r * np.cos(a), cy + r * np.sin(a)])


def _face_distance(theta, eps, r_cyl, offset):
    """Distance s from O_r along u(θ) where the line O_r + s u(θ) + offset n(θ) meets the bore.

    n(θ) = du/dθ = (−cos θ, −sin θ) points towards increasing θ (the leading side).
    In the (u, n) basis O_r = (ε cos θ, −ε sin θ), so |O_r + s u + o n|² = R_c² gives
    s = −ε cos θ + √(R_c² − (o − ε sin θ)²).
    """
    return -eps * np.cos(theta) + np.sqrt(r_cyl**2 - (offset - eps * np.sin(theta)) ** 2)


def polygon_area(xy) -> float:
    """Area of a simple polygon (shoelace formula), in the square of the input unit."""
    x, y = np.asarray(xy, dtype=float)
    if x.size < 3:
        return 0.0
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def cross_section(
    theta,
    r_rotor,
    r_cyl,
    vane_len,
    vane_thickness,
    slot_clearance=0.0,
    outer_radius=None,
    n=181,
) -> Section:
    """Coordinates of the machine's cross-section at rotor angle ``theta``.

    Parameters
    ----------
    theta : float, rad
        Rotor angle from the tangency point; any value, taken modulo 2π.
    r_rotor, r_cyl : float, m
        Rotor radius R_r and cylinder inner radius R_c (R_r < R_c).
    vane_len : float, m
        Vane length beyond the rotor surface (paper Table 2: 16 mm).
    vane_thickness : float, m
        Vane thickness t (Table 2 "vane width": 4 mm).
    slot_clearance : float, m
        Total vane–slot clearance c; the slot is drawn t + c wide (the vane stays centred).
    outer_radius : float, m, optional
        Outer radius of the cylinder body; default R_c + vane length + 0.1 R_c, so that
        the slot (depth ``vane_len`` + 0.05 R_c) stays inside the body.
    n : int
        Points per circle / chamber arc.

    Returns
    -------
    Section
    """
    theta = float(np.mod(theta, TWO_PI))
    eps = r_cyl - r_rotor
    if not 0.0 < eps:
        raise ValueError(f"r_rotor = {r_rotor!r} must be smaller than r_cyl = {r_cyl!r}")
    half_t = 0.5 * vane_thickness
    if outer_radius is None:
        outer_radius = r_cyl + vane_len + 0.1 * r_cyl
    o_r = np.array([0.0, eps])
    u = _u(theta)
    nrm = np.array([-np.cos(theta), -np.sin(theta)])
    rrc = float(vane_length(theta, r_rotor, r_cyl))
    w = o_r + rrc * u
    theta_c = float(cylinder_angle(theta, r_rotor, r_cyl))

    root = np.sqrt(r_rotor**2 - half_t**2)  # the vane's side faces meet the rotor circle here
    vane = _strip(o_r, u, nrm, root, r_rotor + vane_len, half_t)
    # the slot starts just inside the bore so the mouth is drawn open
    slot = _strip(o_r, u, nrm, rrc - 0.02 * r_cyl, rrc + (vane_len + 0.05 * r_cyl), half_t + 0.5 * slot_clearance)
    suction, discharge = _chambers(theta, r_rotor, r_cyl, half_t, root, n)

    return Section(
        theta=theta,
        theta_c=theta_c,
        bore_radius=float(r_cyl),
        outer_radius=float(outer_radius),
        bore=_circle(0.0, 0.0, r_cyl, n),
        cylinder_outer=_circle(0.0, 0.0, outer_radius, n),
        rotor=_circle(0.0, eps, r_rotor, n),
        rotor_centre=o_r,
        wall_point=w,
        tangency=np.array([0.0, r_cyl]),
        vane=vane,
        slot=slot,
        suction=suction,
        discharge=discharge,
    )


def _strip(o_r, u, nrm, near, far, half_width):
    """(2, 4) corners of a rectangle along u from ``near`` to ``far`` (m from O_r), ``half_width``
    to each side: near trailing, far trailing, far leading, near leading."""
    return np.array(
        [
            o_r + near * u - half_width * nrm,
            o_r + far * u - half_width * nrm,
            o_r + far * u + half_width * nrm,
            o_r + near * u + half_width * nrm,
        ]
    ).T


def _chambers(theta, r_rotor, r_cyl, half_t, root, n):
    """The suction and discharge chamber polygons beside a vane of half-thickness ``half_t`` (m).

    Each is an arc of the bore and an arc of the rotor between the tangency line and the
    vane's face: the trailing face (offset −t/2) bounds the suction chamber, the leading
    face (+t/2) the discharge one. Empty (2, 0) where the vane covers the chamber.
    """
    eps = r_cyl - r_rotor
    o_r = np.array([0.0, eps])

    def bore_arc(phi):  # points on the bore, parametrised by the rotor angle φ about O_r
        return o_r[:, None] + vane_length(phi, r_rotor, r_cyl) * _u(phi)

    def rotor_arc(phi):
        return o_r[:, None] + r_rotor * _u(phi)

    phi_b_trail = theta - np.arctan2(half_t, _face_distance(theta, eps, r_cyl, -half_t))
    phi_r_trail = theta - np.arctan2(half_t, root)
    phi_b_lead = theta + np.arctan2(half_t, _face_distance(theta, eps, r_cyl, +half_t))
    phi_r_lead = theta + np.arctan2(half_t, root)
    suction = discharge = np.zeros((2, 0))
    if phi_b_trail > 0.0 and phi_r_trail > 0.0:
        suction = np.hstack(
            [bore_arc(np.linspace(0.0, phi_b_trail, n)), rotor_arc(np.linspace(phi_r_trail, 0.0, n)[:-1])]
        )
    if phi_b_lead < TWO_PI and phi_r_lead < TWO_PI:
        discharge = np.hstack(
            [rotor_arc(np.linspace(phi_r_lead, TWO_PI, n)), bore_arc(np.linspace(TWO_PI, phi_b_lead, n)[1:])]
        )
    return suction, discharge


def section_of(p, crank_angle_deg: float, n: int = 181) -> Section:
    """The cross-section of the machine described by ``p`` at the crank angle (deg).

    ``p`` is an :class:`rvmodel.Parameters` (or anything with its geometry fields in mm:
    ``rotor_radius_mm``, ``cylinder_radius_mm``, ``vane_length_mm``, ``vane_thickness_mm``,
    ``slot_clearance_mm``). The result is in metres, as from :func:`cross_section`.
    """
    mm = 1e-3
    return cross_section(
        np.radians(crank_angle_deg),
        p.rotor_radius_mm * mm,
        p.cylinder_radius_mm * mm,
        p.vane_length_mm * mm,
        p.vane_thickness_mm * mm,
        slot_clearance=p.slot_clearance_mm * mm,
        n=n,
    )
