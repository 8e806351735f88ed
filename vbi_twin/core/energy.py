"""
Energy audit of the structures: their energy and the work the axle forces do on them.

The structural energy is ``E = 1/2 v'Mv + 1/2 u'Ku`` (J) over the free DOFs of the corridor.
For the Newmark method (:mod:`vbi_twin.core.newmark`) applied to ``M a + C v + K u = F`` the
energy changes over a step ``n -> n + 1`` exactly by

    ``E1 - E0 = du' Fm - du' C vm + dt (gamma - 1/2) vm' M da - dt^2 (beta - gamma/2) da' M am``

with ``du = u1 - u0``, ``da = a1 - a0`` and the means ``Fm``, ``vm``, ``am`` of the two ends
(it follows from the Newmark updates ``dv = dt (am + (gamma - 1/2) da)``,
``du = dt vm + dt^2 (beta - gamma/2) da`` and the equation of motion at both ends).  The
first term is the work of the load vector, the second the damping dissipation, the last two
the algorithmic exchange, zero for the average-acceleration rule (``gamma = 1/2``,
``beta = 1/4``) and a loss, on average, in the unresolved modes for ``gamma > 1/2``.
Summed over the steps of a crossing the identity must hold to round-off; anything else (a
jump of the state when vehicles enter or leave the model, a load that is not the scattered
contact forces) shows up as a residual.  :class:`EnergyAudit` accumulates the terms.
"""

from __future__ import annotations

import numpy as np

from vbi_twin.core import kernels
from vbi_twin.core.model import StructuralModel


def band_quadratic(ab: np.ndarray, x: np.ndarray) -> float:
    """
    Return ``x' A x`` for a symmetric ``A`` in LAPACK upper banded storage ``ab``.

    Parameters
    ----------
    ab : ndarray (bw + 1, n)
        ``ab[bw + i - j, j] = A[i, j]`` for ``j - bw <= i <= j``.
    x : ndarray (n,)
        The vector.

    """
    bw = ab.shape[0] - 1
    acc = float(np.dot(ab[bw] * x, x))
    for d in range(1, bw + 1):
        acc += 2.0 * float(np.dot(ab[bw - d, d:] * x[:-d], x[d:]))
    return acc


def band_bilinear(ab: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    """Return ``x' A y`` for a symmetric ``A`` in LAPACK upper banded storage ``ab``."""
    return 0.25 * (band_quadratic(ab, x + y) - band_quadratic(ab, x - y))


class EnergyAudit:
    """
    Structural energy and the work of the axle forces, accumulated step by step.

    Parameters
    ----------
    structure : StructuralModel
        The structures (``asm.k_band``, ``asm.m_band``, ``c_band``).
    patch : float
        Tyre patch length (m) with which the forces are scattered (the profile's ``prof[4]``).

    Attributes
    ----------
    work : float
        Work (J) of the contact forces on the structures since :meth:`reset`.
    dissipated : float
        Energy (J) taken out by the structural damping since :meth:`reset`.
    algorithmic : float
        Energy (J) added by the time integrator itself since :meth:`reset` (negative: lost).

    """

    def __init__(self, structure: StructuralModel, patch: float = 0.0) -> None:
        self.sm = structure
        self.patch = float(patch)
        nm = structure.nm
        self.dt = float(nm[6])
        self.gamma = float(nm[7])
        self.beta = 1.0 / (float(nm[0]) * self.dt * self.dt)
        self._b = (np.zeros(kernels.MAXW, dtype=np.int64), np.zeros(kernels.MAXW),
                   np.zeros(4), np.zeros(4))
        self.work = 0.0
        self.dissipated = 0.0
        self.algorithmic = 0.0

    def energy(self, u: np.ndarray, v: np.ndarray) -> float:
        """Structural energy ``1/2 v'Mv + 1/2 u'Ku`` (J) of the state ``(u, v)``."""
        asm = self.sm.asm
        return 0.5 * (band_quadratic(asm.m_band, v) + band_quadratic(asm.k_band, u))

    def load_vector(self, x: np.ndarray, f: np.ndarray) -> np.ndarray:
        """
        Return the load vector (N) of contact forces ``f`` (N, compression +) at ``x`` (m).

        The vector :func:`vbi_twin.core.kernels.scatter` builds for the structure step.
        """
        load = np.zeros(self.sm.asm.n_free)
        kernels.scatter(self.sm.asm.geo, self.sm.asm.edofs, self.patch,
                        np.ascontiguousarray(x, dtype=float),
                        np.ascontiguousarray(f, dtype=float), load, *self._b)
        return load

    def reset(self) -> None:
        """Start a new account (every term zero)."""
        self.work = 0.0
        self.dissipated = 0.0
        self.algorithmic = 0.0

    @property
    def balance(self) -> float:
        """Energy change (J) the terms account for: work - dissipated + algorithmic."""
        return self.work - self.dissipated + self.algorithmic

    def step(self, state0: tuple, load0: np.ndarray, state1: tuple,
             load1: np.ndarray) -> float:
        """
        Account one step from ``state0 = (u0, v0, a0)`` under ``load0`` to ``state1``.

        Returns the work (J) of the loads over the step; the attributes are updated.
        """
        (u0, v0, a0), (u1, v1, a1) = state0, state1
        du = u1 - u0
        w = 0.5 * float(np.dot(du, load0 + load1))
        self.work += w
        vm = 0.5 * (v0 + v1)
        if self.sm.c_band.any():
            self.dissipated += band_bilinear(self.sm.c_band, du, vm)
        if self.gamma != 0.5 or self.beta != 0.25:
            m = self.sm.asm.m_band
            da = a1 - a0
            self.algorithmic += (self.dt * (self.gamma - 0.5) * band_bilinear(m, vm, da)
                                 - self.dt ** 2 * (self.beta - 0.5 * self.gamma)
                                 * band_bilinear(m, da, 0.5 * (a0 + a1)))
        return w
