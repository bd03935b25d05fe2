"""Properties of air: real gas (CoolProp Helmholtz EOS, tabulated) or ideal gas.

The integrator needs, at every step, p, u, h, c_v and T(∂p/∂T)_ρ as functions of the
chamber state (ρ, T). The paper uses REFPROP; here CoolProp's HEOS backend for "Air"
(Lemmon et al. 2000 pseudo-pure fluid) is evaluated once on a uniform (ρ, T) grid through
the explicit (ρ, T) input pair of an ``AbstractState`` (no iteration, ~2 µs a state; never
``PropsSI``), and the integrator interpolates bilinearly. For the ideal gas the same tables
are filled from p = ρRT, u = c_v T, so both options run the same compiled code.

The interpolation error is tested against CoolProp (below 0.1 %, see tests/test_fluid.py).
Transport properties (μ, k) depend weakly on density here and are tabulated against T at
the mean density of the working range.
"""

from __future__ import annotations

import functools
import hashlib
import os
import threading
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._jit import inline_jit, jit

#: Specific gas constant of air, J/(kg K) (CoolProp: R/M with M = 28.9586 g/mol).
R_AIR = 8.314462618 / 0.0289586
#: Ideal-gas heat capacity ratio of air at 300 K (-).
KAPPA_AIR = 1.4
CV_IDEAL = R_AIR / (KAPPA_AIR - 1.0)
CP_IDEAL = KAPPA_AIR * CV_IDEAL

# Table layout: quantity index along axis 0.
IP, IU, IH, ICV, ITDPDT = 0, 1, 2, 3, 4
NQ = 5

RHO_MIN, RHO_MAX = 0.02, 60.0  # kg/m^3
T_MIN, T_MAX = 120.0, 700.0  # K
N_RHO, N_T = 601, 291
_TABLE_VERSION = 3  # 3: with a sha256 of the arrays


@dataclass(frozen=True)
class FluidTables:
    """Uniform-grid property tables for the compiled integrator.

    Attributes
    ----------
    grid : ndarray (6,)
        rho_min (kg/m³), d_rho (kg/m³), n_rho, T_min (K), d_T (K), n_T.
    props : ndarray (NQ, n_rho, n_T)
        p (Pa), u (J/kg), h (J/kg), c_v (J/(kg K)), T(∂p/∂T)_ρ (Pa).
    transport : ndarray (3, n_T)
        T (K), viscosity μ (Pa s), thermal conductivity k (W/(m K)).
    kind : str
        'real' or 'ideal'.
    entropy : ndarray (n_rho, n_T)
        Specific entropy s (J/(kg K)), for the isentropic reference (not used in the integrator).
    """

    grid: np.ndarray
    props: np.ndarray
    transport: np.ndarray
    kind: str
    entropy: np.ndarray


def _grids():
    rho = np.linspace(RHO_MIN, RHO_MAX, N_RHO)
    T = np.linspace(T_MIN, T_MAX, N_T)
    grid = np.array([RHO_MIN, rho[1] - rho[0], N_RHO, T_MIN, T[1] - T[0], N_T], dtype=float)
    return rho, T, grid


def _transport(T):
    """μ(T), k(T) of air from CoolProp at 2 kg/m³ (mid working range)."""
    import CoolProp.CoolProp as CP

    st = CP.AbstractState("HEOS", "Air")
    mu = np.empty_like(T)
    k = np.empty_like(T)
    for j, t in enumerate(T):
        st.update(CP.DmassT_INPUTS, 2.0, t)
        mu[j] = st.viscosity()
        k[j] = st.conductivity()
    return np.vstack([T, mu, k])


def _build_real():
    import CoolProp.CoolProp as CP

    rho, T, grid = _grids()
    st = CP.AbstractState("HEOS", "Air")
    props = np.empty((NQ, rho.size, T.size))
    entropy = np.empty((rho.size, T.size))
    for i, r in enumerate(rho):
        for j, t in enumerate(T):
            st.update(CP.DmassT_INPUTS, r, t)
            props[IP, i, j] = st.p()
            props[IU, i, j] = st.umass()
            props[IH, i, j] = st.hmass()
            props[ICV, i, j] = st.cvmass()
            props[ITDPDT, i, j] = t * st.first_partial_deriv(CP.iP, CP.iT, CP.iDmass)
            entropy[i, j] = st.smass()
    return grid, props, _transport(T), entropy


def _build_ideal(transport):
    rho, T, grid = _grids()
    rr, tt = np.meshgrid(rho, T, indexing="ij")
    props = np.empty((NQ, rho.size, T.size))
    props[IP] = rr * R_AIR * tt
    props[IU] = CV_IDEAL * tt
    props[IH] = CP_IDEAL * tt
    props[ICV] = CV_IDEAL
    props[ITDPDT] = rr * R_AIR * tt
    entropy = CV_IDEAL * np.log(tt) - R_AIR * np.log(rr)
    return grid, props, transport, entropy


def _cache_dir() -> Path | None:
    from .. import _jit

    return Path(_jit.CACHE_BASE) if _jit.CACHE_BASE else None


_SHAPES = {"grid": (6,), "props": (NQ, N_RHO, N_T), "transport": (3, N_T), "entropy": (N_RHO, N_T)}


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in _SHAPES:
        h.update(np.ascontiguousarray(arrays[name], dtype=float).tobytes())
    return h.hexdigest()


def _load_table_file(path: Path):
    """(grid, props, transport, entropy) from a cached table; raise ValueError if damaged."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: np.array(z[name]) for name in _SHAPES}
            stored = str(z["sha256"])
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{type(exc).__name__}: {exc}") from None
    for name, shape in _SHAPES.items():
        if arrays[name].shape != shape:
            raise ValueError(f"{name} has shape {arrays[name].shape}, expected {shape}")
        if not np.all(np.isfinite(arrays[name])):
            raise ValueError(f"{name} is not finite")
    if _checksum(arrays) != stored:
        raise ValueError("checksum mismatch")
    return tuple(arrays[name] for name in _SHAPES)


def _save_table_file(path: Path, grid, props, transport, entropy) -> None:
    arrays = dict(grid=grid, props=props, transport=transport, entropy=entropy)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.{threading.get_ident()}.tmp.npz")
        np.savez(tmp, sha256=np.array(_checksum(arrays)), **arrays)
        os.replace(tmp, path)
    except OSError:
        pass  # an unwritable cache only costs the rebuild next time


@functools.lru_cache(maxsize=2)
def tables(kind: str = "real") -> FluidTables:
    """Property tables for ``kind`` = 'real' (CoolProp HEOS) or 'ideal'.

    Real-gas tables take about 0.5 s to build (plus ~2.5 s to import CoolProp) and are
    cached on disk (``RVMODEL_CACHE`` or ``~/.cache/rvmodel``), so later runs do not import
    CoolProp at all; a cache that cannot be written is skipped silently. A cached table that
    does not load, has the wrong shape or fails its checksum is rebuilt (once, with a
    one-line notice on standard error). The ideal gas shares the real tables' transport
    properties (μ, k of air).
    """
    if kind not in ("real", "ideal"):
        raise ValueError(f"gas = {kind!r} is not allowed (allowed: real | ideal)")
    if kind == "ideal":
        grid, props, transport, entropy = _build_ideal(tables("real").transport)
        return FluidTables(grid, props, transport, kind, entropy)
    from importlib.metadata import version

    key = hashlib.sha1(
        f"{_TABLE_VERSION}-{version('CoolProp')}-{RHO_MIN}-{RHO_MAX}-{N_RHO}-{T_MIN}-{T_MAX}-{N_T}".encode()
    ).hexdigest()[:12]
    folder = _cache_dir()
    path = folder / f"air-heos-{key}.npz" if folder is not None else None
    if path is not None and path.exists():
        try:
            return _tables(*_load_table_file(path))
        except ValueError as exc:
            from .._jit import notice

            notice(f"property table {path} is damaged ({exc}); rebuilding it")
    grid, props, transport, entropy = _build_real()
    if path is not None:
        _save_table_file(path, grid, props, transport, entropy)
    return FluidTables(grid, props, transport, kind, entropy)


def _tables(grid, props, transport, entropy):
    return FluidTables(grid, props, transport, "real", entropy)


def density_from_pT(p, T, kind: str = "real") -> float:
    """Density (kg/m³) of air at pressure ``p`` (Pa) and temperature ``T`` (K).

    Inverts the same tables the integrator uses (Newton in ρ), so a reservoir state and a
    chamber state at equal (p, T) agree exactly. Used once per run, not in the integrator.
    """
    tab = tables(kind)
    rho = p / (R_AIR * T)
    out = np.empty(NQ)
    for _ in range(30):
        props_at(tab.grid, tab.props, rho, T, out)
        f = out[IP] - p
        d = 1e-6 * rho
        props_at(tab.grid, tab.props, rho + d, T, out)
        rho -= f * d / (out[IP] - p - f)
        if abs(f) < 1e-10 * p:
            break
    return float(rho)


def isentropic_enthalpy_drop(tab: FluidTables, p_in, t_in, p_out) -> float:
    """h(p_in, T_in) − h(p_out, s_in) (J/kg): the ideal expansion work per kg, from the tables.

    Parameters: p_in, p_out in Pa; t_in in K.
    """
    rho1 = density_from_pT(p_in, t_in, tab.kind)
    s1 = interp2(tab.grid, tab.entropy, rho1, t_in)
    h1 = state(tab, rho1, t_in)[IH]
    # solve p(ρ, T) = p_out, s(ρ, T) = s1 by Newton from the ideal-gas isentrope
    t2 = t_in * (p_out / p_in) ** ((KAPPA_AIR - 1.0) / KAPPA_AIR)
    for _ in range(50):
        rho2 = density_from_pT(p_out, t2, tab.kind)
        ds = interp2(tab.grid, tab.entropy, rho2, t2) - s1
        dt = 1e-4 * t2
        ds_dt = (interp2(tab.grid, tab.entropy, density_from_pT(p_out, t2 + dt, tab.kind), t2 + dt) - s1 - ds) / dt
        t2 -= ds / ds_dt
        if abs(ds) < 1e-9 * CP_IDEAL:
            break
    rho2 = density_from_pT(p_out, t2, tab.kind)
    return float(h1 - state(tab, rho2, t2)[IH])


@inline_jit
def _cell(grid, rho, T):
    """Grid cell (i, j) and fractions (fx, fy) of (ρ kg/m³, T K); the edge cell outside the grid."""
    x = (rho - grid[0]) / grid[1]
    y = (T - grid[3]) / grid[4]
    i = min(max(int(np.floor(x)), 0), int(grid[2]) - 2)
    j = min(max(int(np.floor(y)), 0), int(grid[5]) - 2)
    return i, j, x - i, y - j


@jit
def interp2(grid, table, rho, T):
    """Bilinear interpolation of one (n_rho, n_T) table at (ρ kg/m³, T K)."""
    i, j, fx, fy = _cell(grid, rho, T)
    return (1.0 - fx) * ((1.0 - fy) * table[i, j] + fy * table[i, j + 1]) + fx * (
        (1.0 - fy) * table[i + 1, j] + fy * table[i + 1, j + 1]
    )


@inline_jit
def props_at(grid, props, rho, T, out):
    """Bilinear interpolation of the property tables at (ρ kg/m³, T K) into ``out`` (NQ,).

    Outside the grid the edge cell is extrapolated linearly (the tables span 0.02-60 kg/m³
    and 120-700 K); a result whose states leave that range is refused
    (:meth:`rvmodel.Result.check`).
    """
    i, j, fx, fy = _cell(grid, rho, T)
    w00 = (1.0 - fx) * (1.0 - fy)
    w10 = fx * (1.0 - fy)
    w01 = (1.0 - fx) * fy
    w11 = fx * fy
    for q in range(NQ):
        out[q] = (
            w00 * props[q, i, j] + w10 * props[q, i + 1, j] + w01 * props[q, i, j + 1] + w11 * props[q, i + 1, j + 1]
        )


@jit
def transport_at(transport, T):
    """Viscosity μ (Pa s) and thermal conductivity k (W/(m K)) at T (K), linear in T."""
    n = transport.shape[1]
    dT = transport[0, 1] - transport[0, 0]
    y = (T - transport[0, 0]) / dT
    j = min(max(int(np.floor(y)), 0), n - 2)
    f = y - j
    mu = (1.0 - f) * transport[1, j] + f * transport[1, j + 1]
    k = (1.0 - f) * transport[2, j] + f * transport[2, j + 1]
    return mu, k


def state(tab: FluidTables, rho, T):
    """Interpolated (p, u, h, c_v, T∂p/∂T|ρ) at (ρ kg/m³, T K), SI units (Python helper)."""
    out = np.empty(NQ)
    props_at(tab.grid, tab.props, float(rho), float(T), out)
    return tuple(out)
