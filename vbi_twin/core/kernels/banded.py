"""
Newmark steps of the structure on banded matrices: banded products, Cholesky solve, predictor.

Banded matrices are stored in LAPACK upper form with 6 rows (half bandwidth 5), transposed so
that a column of the band is contiguous (:func:`band_for_kernels`).
"""

from __future__ import annotations

import numpy as np

from vbi_twin.core.jit import kernel
from vbi_twin.core.kernels.borrow import borrow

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
    newmark_step(mt, ct, True, ut, nm, u, v, a, load, u1, v1, a1, u1, tmp, tmp2)


@kernel
def predict(nm, u, v, a, up, vp, ap):
    """Explicit predictor of the structural state one step ahead (constant acceleration)."""
    dt = nm[6]
    for i in range(u.shape[0]):
        up[i] = u[i] + dt * v[i] + 0.5 * dt * dt * a[i]
        vp[i] = v[i] + dt * a[i]
        ap[i] = a[i]


@kernel
def damped(ct):
    """Return whether the banded damping matrix ``ct`` has a nonzero entry."""
    for j in range(ct.shape[0]):
        for i in range(ct.shape[1]):
            if ct[j, i] != 0.0:
                return True
    return False


@kernel
def _rhs_row(mt, ct, cflag, x1, x2, r, n):
    """
    Row ``r`` of ``M x1 + C x2`` summed in the order :func:`band_matvec2` adds into it.

    For the first and last five rows (the others are written out in :func:`newmark_step`);
    ``cflag`` false skips the products with ``C`` (all zero), which adds signed zeros only.
    """
    y = mt[r, 5] * x1[r] + ct[r, 5] * x2[r] if cflag else mt[r, 5] * x1[r]
    if r >= 5:
        acc = 0.0
        for i in range(r - 5, r):
            t = mt[r, 5 + i - r] * x1[i]
            acc = t if i == r - 5 else acc + t
        if cflag:
            for i in range(r - 5, r):
                acc += ct[r, 5 + i - r] * x2[i]
        y = y + acc
    else:
        for i in range(0, r):
            if cflag:
                y += mt[r, 5 + i - r] * x1[i] + ct[r, 5 + i - r] * x2[i]
            else:
                y += mt[r, 5 + i - r] * x1[i]
    for k in range(r + 1, min(r + 6, n)):
        if cflag:
            y += mt[k, 5 + r - k] * x1[k] + ct[k, 5 + r - k] * x2[k]
        else:
            y += mt[k, 5 + r - k] * x1[k]
    return y


@kernel
def newmark_step(mt, ct, cflag, ut, nm, u, v, a, load, uo, vo, ao, y, tmp, tmp2):
    """
    :func:`structure_step` in three passes over the rows, to ``(uo, vo, ao)``.

    The same operations in the same order as :func:`structure_step` (the right-hand side
    as :func:`band_matvec2` sums it, the substitutions of :func:`band_cho_solve`), so the
    numbers are the same; ``cflag`` false (``C = 0``, see :func:`damped`) skips the products
    with ``C``.  The outputs may be the inputs (a step in place); ``y``, ``tmp``, ``tmp2``
    are scratch of ``n`` entries (``tmp2`` unused when ``cflag`` is false).
    """
    a0, a1c, a2, a3, a4, a5, dt, gam = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5], nm[6], nm[7]
    mt, ct, ut, tmp, tmp2 = borrow(mt), borrow(ct), borrow(ut), borrow(tmp), borrow(tmp2)
    n = u.shape[0]
    for i in range(n):
        tmp[i] = a0 * u[i] + a2 * v[i] + a3 * a[i]
    if cflag:
        for i in range(n):
            tmp2[i] = a1c * u[i] + a4 * v[i] + a5 * a[i]
    # the right-hand side and the forward substitution U^T z = rhs, row by row
    for r in range(min(n, 5)):
        acc = _rhs_row(mt, ct, cflag, tmp, tmp2, r, n) + load[r]
        for i in range(0, r):
            acc -= ut[r, 5 + i - r] * y[i]
        y[r] = acc * ut[r, 5]
    if n > 5:
        b5, b4, b3, b2, b1 = y[0], y[1], y[2], y[3], y[4]     # z[r - 5] .. z[r - 1]
        for r in range(5, n):
            if r + 5 < n and not cflag:
                rhs = (((((mt[r, 5] * tmp[r]
                           + (mt[r, 0] * tmp[r - 5] + mt[r, 1] * tmp[r - 4]
                              + mt[r, 2] * tmp[r - 3] + mt[r, 3] * tmp[r - 2]
                              + mt[r, 4] * tmp[r - 1]))
                          + mt[r + 1, 4] * tmp[r + 1]) + mt[r + 2, 3] * tmp[r + 2])
                        + mt[r + 3, 2] * tmp[r + 3]) + mt[r + 4, 1] * tmp[r + 4])
                rhs = (rhs + mt[r + 5, 0] * tmp[r + 5]) + load[r]
            elif r + 5 < n:
                rhs = (((((((mt[r, 5] * tmp[r] + ct[r, 5] * tmp2[r])
                            + (mt[r, 0] * tmp[r - 5] + mt[r, 1] * tmp[r - 4]
                               + mt[r, 2] * tmp[r - 3] + mt[r, 3] * tmp[r - 2]
                               + mt[r, 4] * tmp[r - 1] + ct[r, 0] * tmp2[r - 5]
                               + ct[r, 1] * tmp2[r - 4] + ct[r, 2] * tmp2[r - 3]
                               + ct[r, 3] * tmp2[r - 2] + ct[r, 4] * tmp2[r - 1]))
                           + (mt[r + 1, 4] * tmp[r + 1] + ct[r + 1, 4] * tmp2[r + 1]))
                          + (mt[r + 2, 3] * tmp[r + 2] + ct[r + 2, 3] * tmp2[r + 2]))
                         + (mt[r + 3, 2] * tmp[r + 3] + ct[r + 3, 2] * tmp2[r + 3]))
                        + (mt[r + 4, 1] * tmp[r + 4] + ct[r + 4, 1] * tmp2[r + 4]))
                       + (mt[r + 5, 0] * tmp[r + 5] + ct[r + 5, 0] * tmp2[r + 5]))
                rhs = rhs + load[r]
            else:
                rhs = _rhs_row(mt, ct, cflag, tmp, tmp2, r, n) + load[r]
            z = (rhs - ut[r, 0] * b5 - ut[r, 1] * b4 - ut[r, 2] * b3 - ut[r, 3] * b2
                 - ut[r, 4] * b1) * ut[r, 5]
            y[r] = z
            b5, b4, b3, b2, b1 = b4, b3, b2, b1, z
    # the backward substitution U x = z and the new state, row by row from the last
    x1 = x2 = x3 = x4 = x5 = 0.0     # x[i + 1] .. x[i + 5]
    for i in range(n - 1, -1, -1):
        if i + 5 < n:
            x = (y[i] - ut[i + 1, 4] * x1 - ut[i + 2, 3] * x2 - ut[i + 3, 2] * x3
                 - ut[i + 4, 1] * x4 - ut[i + 5, 0] * x5) * ut[i, 5]
        else:
            acc = y[i]
            for j in range(i + 1, n):
                acc -= ut[j, 5 + i - j] * uo[j]
            x = acc * ut[i, 5]
        ai = a0 * (x - u[i]) - a2 * v[i] - a3 * a[i]
        vi = v[i] + dt * ((1.0 - gam) * a[i] + gam * ai)
        uo[i] = x
        vo[i] = vi
        ao[i] = ai
        x5, x4, x3, x2, x1 = x4, x3, x2, x1, x
