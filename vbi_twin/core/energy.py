"""
Energy audit of the structures: their energy and the work the axle forces do on them.

The structural energy is ``E = 1/2 v'Mv + 1/2 u'Ku`` (J) over the free DOFs of the corridor.
For the average-acceleration Newmark method (``beta = 1/4``, ``gamma = 1/2``) the energy of
``M a + C v + K u = F`` changes over a step exactly by

    ``E1 - E0 = (u1 - u0)' (F0 + F1) / 2 - (u1 - u0)' C (v0 + v1) / 2``,

the work of the load vector (trapezoidal in time) minus the damping dissipation, because the
method enforces ``u1 - u0 = dt (v0 + v1) / 2``, ``v1 - v0 = dt (a0 + a1) / 2`` and the
equation of motion at both ends.  Summed over the steps of a crossing, the change of ``E``
must therefore equal the work of the contact forces to round-off; anything else (a jump of
the state when vehicles enter or leave the model, a load that is not the scattered contact
forces) shows up as a residual.  :class:`EnergyAudit` accumulates both sides step by step.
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

    """

    def __init__(self, structure: StructuralModel, patch: float = 0.0) -> None:
        self.sm = structure
        self.patch = float(patch)
        n = structure.asm.n_free
        self._load = np.zeros(n)
        self._b = (np.zeros(kernels.MAXW, dtype=np.int64), np.zeros(kernels.MAXW),
                   np.zeros(4), np.zeros(4))
        self.work = 0.0
        self.dissipated = 0.0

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
        """Start a new account (work and dissipation zero)."""
        self.work = 0.0
        self.dissipated = 0.0

    def step(self, u0: np.ndarray, v0: np.ndarray, load0: np.ndarray, u1: np.ndarray,
             v1: np.ndarray, load1: np.ndarray) -> float:
        """
        Account one step from ``(u0, v0)`` under ``load0`` to ``(u1, v1)`` under ``load1``.

        Returns the work (J) of the loads over the step; :attr:`work` and
        :attr:`dissipated` are updated.
        """
        du = u1 - u0
        w = 0.5 * float(np.dot(du, load0 + load1))
        self.work += w
        if self.sm.c_band.any():
            self.dissipated += 0.5 * band_bilinear(self.sm.c_band, du, v0 + v1)
        return w
