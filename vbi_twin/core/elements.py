"""
Element matrices as small pure functions of scalars.

Local DOF order of a 2D frame element is ``(u_i, w_i, theta_i, u_j, w_j, theta_j)``: axial
displacement, transverse displacement (positive upward) and rotation ``theta = dw/dx``
(counter-clockwise positive).  Element length ``le`` (m).  All matrices are 6 x 6 numpy arrays
in the same DOF order, so that frame, foundation and Timoshenko terms can be added.
"""

from __future__ import annotations

import math

import numpy as np

_W = (1, 2, 4, 5)  # bending DOFs (w_i, theta_i, w_j, theta_j) inside the 6-DOF element


def _embed_bending(k4: np.ndarray) -> np.ndarray:
    out = np.zeros((6, 6))
    out[np.ix_(_W, _W)] = k4
    return out


def rotation(alpha: float) -> np.ndarray:
    """
    Return the transformation T_e (paper Eq. 4) of an element inclined by ``alpha`` (rad).

    ``d_local = T_e @ d_global``.
    """
    c, s = math.cos(alpha), math.sin(alpha)
    t = np.zeros((6, 6))
    for o in (0, 3):
        t[o, o], t[o, o + 1] = c, s
        t[o + 1, o], t[o + 1, o + 1] = -s, c
        t[o + 2, o + 2] = 1.0
    return t


def bar_stiffness(ea: float, le: float) -> np.ndarray:
    """Axial stiffness EA/le (paper Eq. 1), local coordinates; ``ea`` in N."""
    k = np.zeros((6, 6))
    k[0, 0] = k[3, 3] = ea / le
    k[0, 3] = k[3, 0] = -ea / le
    return k


def beam_stiffness(ei: float, le: float) -> np.ndarray:
    """Euler-Bernoulli bending stiffness (paper Eq. 2), local coordinates; ``ei`` in N m^2."""
    c = ei / le ** 3
    k4 = c * np.array([[12.0, 6 * le, -12.0, 6 * le],
                       [6 * le, 4 * le * le, -6 * le, 2 * le * le],
                       [-12.0, -6 * le, 12.0, -6 * le],
                       [6 * le, 2 * le * le, -6 * le, 4 * le * le]])
    return _embed_bending(k4)


def frame_stiffness(ea: float, ei: float, le: float, alpha: float = 0.0) -> np.ndarray:
    """Global stiffness of a 2D frame element, ``T' (K_bar + K_beam) T`` (paper Eq. 3)."""
    t = rotation(alpha)
    return t.T @ (bar_stiffness(ea, le) + beam_stiffness(ei, le)) @ t


def consistent_mass_local(rho_a: float, le: float) -> np.ndarray:
    """
    Consistent mass of a frame element in local coordinates (paper Eq. 5 without T).

    Parameters
    ----------
    rho_a : float
        Mass per unit length (kg/m).
    le : float
        Element length (m).

    Notes
    -----
    The axial block is the consistent ``rho A le [1/3 1/6; 1/6 1/3]``, the bending block the
    consistent mass of the cubic Hermite element for ``theta = dw/dx``.

    """
    m = np.zeros((6, 6))
    m[0, 0] = m[3, 3] = rho_a * le / 3.0
    m[0, 3] = m[3, 0] = rho_a * le / 6.0
    m[np.ix_(_W, _W)] = hermite_mass(rho_a, le)
    return m


def frame_mass(rho_a: float, le: float, alpha: float = 0.0) -> np.ndarray:
    """Global consistent mass of a 2D frame element, ``T' M_local T``."""
    t = rotation(alpha)
    return t.T @ consistent_mass_local(rho_a, le) @ t


def hermite_mass(mu: float, le: float) -> np.ndarray:
    """``mu * int N^T N dx`` for the cubic Hermite shape functions (4 x 4, DOFs w, theta)."""
    c = mu * le / 420.0
    return c * np.array([[156.0, 22 * le, 54.0, -13 * le],
                         [22 * le, 4 * le * le, 13 * le, -3 * le * le],
                         [54.0, 13 * le, 156.0, -22 * le],
                         [-13 * le, -3 * le * le, -22 * le, 4 * le * le]])


def winkler_stiffness(k: float, le: float) -> np.ndarray:
    """Winkler layer ``k int N_w^T N_w dx`` (paper Eq. 13), 6 x 6; ``k`` in N/m per m (Pa)."""
    return _embed_bending(hermite_mass(k, le))


def shear_layer_stiffness(ks: float, le: float) -> np.ndarray:
    """Shear (Pasternak) layer ``k_s int N_w'^T N_w' dx`` (paper Eq. 14), 6 x 6; ``ks`` in N."""
    c = ks / (30.0 * le)
    k4 = c * np.array([[36.0, 3 * le, -36.0, 3 * le],
                       [3 * le, 4 * le * le, -3 * le, -le * le],
                       [-36.0, -3 * le, 36.0, -3 * le],
                       [3 * le, -le * le, -3 * le, 4 * le * le]])
    return _embed_bending(k4)


def foundation_mass(mf: float, le: float) -> np.ndarray:
    """Foundation mass ``m_f int N_w^T N_w dx`` (paper Eq. 20), 6 x 6; ``mf`` in kg/m."""
    return _embed_bending(hermite_mass(mf, le))


# --- Timoshenko element (interdependent interpolation, exact for static end loads) ----------

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)


def timoshenko_shape(xi: float, le: float, phi: float) -> tuple:
    """
    Shape functions of the interdependent-interpolation Timoshenko element.

    Parameters
    ----------
    xi : float
        Local coordinate in [0, 1].
    le : float
        Element length (m).
    phi : float
        Shear parameter ``12 EI / (kappa G A le^2)``.

    Returns
    -------
    (nw, dnw, nt, dnt) : tuple of 4-vectors
        Transverse displacement ``w``, its derivative ``dw/dx``, rotation ``theta`` and its
        derivative ``dtheta/dx`` for the DOFs ``(w_i, theta_i, w_j, theta_j)``.

    """
    d = 1.0 + phi
    x2, x3 = xi * xi, xi ** 3
    nw = np.array([2 * x3 - 3 * x2 - phi * xi + 1 + phi,
                   le * (x3 - (2 + phi / 2) * x2 + (1 + phi / 2) * xi),
                   -(2 * x3 - 3 * x2 - phi * xi),
                   le * (x3 - (1 - phi / 2) * x2 - (phi / 2) * xi)]) / d
    dnw = np.array([6 * x2 - 6 * xi - phi,
                    le * (3 * x2 - (4 + phi) * xi + (1 + phi / 2)),
                    -(6 * x2 - 6 * xi - phi),
                    le * (3 * x2 - (2 - phi) * xi - phi / 2)]) / (d * le)
    nt = np.array([6 * (x2 - xi) / le,
                   3 * x2 - (4 + phi) * xi + 1 + phi,
                   -6 * (x2 - xi) / le,
                   3 * x2 - (2 - phi) * xi]) / d
    dnt = np.array([6 * (2 * xi - 1) / le,
                    6 * xi - (4 + phi),
                    -6 * (2 * xi - 1) / le,
                    6 * xi - (2 - phi)]) / (d * le)
    return nw, dnw, nt, dnt


def timoshenko_matrices(ei: float, kga: float, rho_a: float, rho_i: float, le: float,
                        winkler: float = 0.0, shear_layer: float = 0.0,
                        found_mass: float = 0.0) -> tuple:
    """
    Stiffness and mass (4 x 4, DOFs w_i, theta_i, w_j, theta_j) of a Timoshenko element.

    Parameters
    ----------
    ei : float
        Bending stiffness E I (N m^2).
    kga : float
        Shear stiffness kappa G A (N).
    rho_a, rho_i : float
        Translational (kg/m) and rotary (kg m) inertia per length.
    le : float
        Element length (m).
    winkler, shear_layer, found_mass : float
        Foundation ``k`` (Pa), ``k_s`` (N) acting on ``dw/dx`` and mass ``m_f`` (kg/m).

    Returns
    -------
    (K, M) : tuple of ndarray
        Integrated with 4-point Gauss quadrature (exact for these polynomials).

    """
    phi = 12.0 * ei / (kga * le * le)
    k = np.zeros((4, 4))
    m = np.zeros((4, 4))
    for gx, gw in zip(_GAUSS_X, _GAUSS_W):
        xi = 0.5 * (gx + 1.0)
        w = 0.5 * gw * le
        nw, dnw, nt, dnt = timoshenko_shape(xi, le, phi)
        gamma = dnw - nt
        k += w * (ei * np.outer(dnt, dnt) + kga * np.outer(gamma, gamma)
                  + winkler * np.outer(nw, nw) + shear_layer * np.outer(dnw, dnw))
        m += w * ((rho_a + found_mass) * np.outer(nw, nw) + rho_i * np.outer(nt, nt))
    return k, m


def timoshenko_frame(ea: float, ei: float, kga: float, rho_a: float, rho_i: float, le: float,
                     winkler: float = 0.0, shear_layer: float = 0.0,
                     found_mass: float = 0.0) -> tuple:
    """6 x 6 stiffness and mass of a horizontal Timoshenko frame element on a foundation."""
    k4, m4 = timoshenko_matrices(ei, kga, rho_a, rho_i, le, winkler, shear_layer, found_mass)
    k = bar_stiffness(ea, le) + _embed_bending(k4)
    m = _embed_bending(m4)
    m[0, 0] = m[3, 3] = rho_a * le / 3.0
    m[0, 3] = m[3, 0] = rho_a * le / 6.0
    return k, m
