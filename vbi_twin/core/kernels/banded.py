"""
Newmark steps of the structure on banded matrices: banded products, Cholesky solve, predictor.

Banded matrices are stored in LAPACK upper form with 6 rows (half bandwidth 5), transposed so
that a column of the band is contiguous (:func:`band_for_kernels`).
"""

from __future__ import annotations

import numpy as np

from vbi_twin.core.jit import kernel
from vbi_twin.core.kernels.newmark_rows import band_columns, newmark_step

#: Half bandwidth of the structures' banded matrices.
BAND = 5


@kernel
def band_matvec2(mt, ct, x1, x2, y):
    """
    ``y = M x1 + C x2`` for symmetric banded ``M``, ``C`` in transposed upper storage.

    ``mt[j, BAND + i - j] = M[i, j]`` for ``j - BAND <= i <= j`` (the transpose of LAPACK's
    upper banded form, so that a column of the band is contiguous).  The band is fixed at
    ``BAND = 5``; the loop over it is written out for speed.
    """
    n = x1.shape[0]
    for j in range(n):
        y[j] = mt[j, 5] * x1[j] + ct[j, 5] * x2[j]
    for j in range(n):
        if j >= 5:
            m0, m1, m2, m3, m4 = mt[j, 0], mt[j, 1], mt[j, 2], mt[j, 3], mt[j, 4]
            c0, c1, c2, c3, c4 = ct[j, 0], ct[j, 1], ct[j, 2], ct[j, 3], ct[j, 4]
            p1 = x1[j]
            p2 = x2[j]
            y[j - 5] += m0 * p1 + c0 * p2
            y[j - 4] += m1 * p1 + c1 * p2
            y[j - 3] += m2 * p1 + c2 * p2
            y[j - 2] += m3 * p1 + c3 * p2
            y[j - 1] += m4 * p1 + c4 * p2
            y[j] += (m0 * x1[j - 5] + m1 * x1[j - 4] + m2 * x1[j - 3] + m3 * x1[j - 2]
                     + m4 * x1[j - 1] + c0 * x2[j - 5] + c1 * x2[j - 4] + c2 * x2[j - 3]
                     + c3 * x2[j - 2] + c4 * x2[j - 1])
        else:
            for i in range(0, j):
                mij = mt[j, 5 + i - j]
                cij = ct[j, 5 + i - j]
                y[i] += mij * x1[j] + cij * x2[j]
                y[j] += mij * x1[i] + cij * x2[i]


@kernel
def band_cho_solve(ut, b):
    """
    Solve ``U^T U x = b`` in place; ``ut`` is scipy's upper banded factor, transposed.

    ``ut[j, BAND]`` holds the reciprocal of the diagonal (see :func:`factor_for_kernels`).
    """
    n = b.shape[0]
    for j in range(n):  # forward: U^T y = b
        if j >= 5:
            b[j] = (b[j] - ut[j, 0] * b[j - 5] - ut[j, 1] * b[j - 4] - ut[j, 2] * b[j - 3]
                    - ut[j, 3] * b[j - 2] - ut[j, 4] * b[j - 1]) * ut[j, 5]
        else:
            acc = b[j]
            for i in range(0, j):
                acc -= ut[j, 5 + i - j] * b[i]
            b[j] = acc * ut[j, 5]
    for i in range(n - 1, -1, -1):  # backward: U x = y
        if i + 5 < n:
            b[i] = (b[i] - ut[i + 1, 4] * b[i + 1] - ut[i + 2, 3] * b[i + 2]
                    - ut[i + 3, 2] * b[i + 3] - ut[i + 4, 1] * b[i + 4]
                    - ut[i + 5, 0] * b[i + 5]) * ut[i, 5]
        else:
            acc = b[i]
            for j in range(i + 1, n):
                acc -= ut[j, 5 + i - j] * b[j]
            b[i] = acc * ut[i, 5]


def factor_for_kernels(ub: np.ndarray) -> np.ndarray:
    """Turn scipy's upper banded Cholesky factor into the layout of :func:`band_cho_solve`."""
    ut = np.ascontiguousarray(ub.T).copy()
    ut[:, -1] = 1.0 / ut[:, -1]
    return ut


def band_for_kernels(ab: np.ndarray) -> np.ndarray:
    """Transpose LAPACK upper banded storage into the kernels' contiguous layout."""
    return np.ascontiguousarray(ab.T)


@kernel
def structure_step(mt, ct, ut, nm, u, v, a, load, u1, v1, a1, tmp, tmp2):
    """
    One Newmark step of ``M u'' + C u' + K u = load`` from ``(u, v, a)`` to ``(u1, v1, a1)``.

    ``mt``, ``ct`` are M and C in the kernels' banded layout, ``ut`` the factor of
    ``K + a0 M + a1 C`` (:func:`factor_for_kernels`); ``load`` is the load at the new time.
    """
    mb = np.empty((6, mt.shape[0]))
    cb = np.empty((6, ct.shape[0]))
    band_columns(mt, mb)
    band_columns(ct, cb)
    newmark_step(mb, cb, True, ut, nm, u, v, a, load, u1, v1, a1, u1, tmp, tmp2)


@kernel
def predict(nm, u, v, a, up, vp, ap):
    """Explicit predictor of the structural state one step ahead (constant acceleration)."""
    dt = nm[6]
    for i in range(u.shape[0]):
        up[i] = u[i] + dt * v[i] + 0.5 * dt * dt * a[i]
        vp[i] = v[i] + dt * a[i]
        ap[i] = a[i]
