"""
The Newmark step of the structure in passes over the rows of its banded matrices.

:func:`~.banded.structure_step` forms ``tmp = a0 u + a2 v + a3 a`` (and ``tmp2`` for ``C``),
the right-hand side ``M tmp + C tmp2 + load`` (:func:`~.banded.band_matvec2`), solves with
the factor of the effective stiffness (:func:`~.banded.band_cho_solve`) and updates the
velocity and acceleration.  Here the same operations run in the same order, so the numbers
are the same bit for bit, but arranged for the processor:

- the bands of ``M`` and ``C`` are held by diagonals (:func:`band_columns`: ``mb[k, j] =
  mt[j, k]``), so that the right-hand side of the inner rows is one loop over the rows with
  unit strides, which the compiler vectorizes (:func:`rhs_of`); each row is still summed in
  the order in which :func:`~.banded.band_matvec2` adds into it;
- the substitutions keep the last five values in registers (:func:`solve_update`): they are
  chains of dependent operations, and memory round trips lengthen them;
- with ``C = 0`` (:func:`damped` false) the products with ``C``, which add only signed
  zeros, are skipped.

The loops index with offsets from zero-based loop counters, so that the compiler knows the
indices are not negative (no wrap-around of negative indices in the loops to vectorize).
The arrays are :func:`~.borrow.borrow`-ed inside.
"""

from __future__ import annotations

from vbi_twin.core.jit import kernel
from vbi_twin.core.kernels.borrow import borrow


@kernel
def damped(ct):
    """Return whether the banded damping matrix ``ct`` has a nonzero entry."""
    for j in range(ct.shape[0]):
        for i in range(ct.shape[1]):
            if ct[j, i] != 0.0:
                return True
    return False


@kernel
def band_columns(mt, out):
    """Fill ``out`` (float[6, n]) with the band ``mt`` (float[n, 6]) by diagonals."""
    for j in range(mt.shape[0]):
        for k in range(6):
            out[k, j] = mt[j, k]


@kernel(inline=True)
def _edge_row(mb, cb, cflag, x1, x2, r, n):
    """Row ``r`` of ``M x1 + C x2`` (bands by diagonals), in the order of ``band_matvec2``."""
    y = mb[5, r] * x1[r] + cb[5, r] * x2[r] if cflag else mb[5, r] * x1[r]
    if r >= 5:
        acc = mb[0, r] * x1[r - 5]
        for i in range(r - 4, r):
            acc += mb[5 + i - r, r] * x1[i]
        if cflag:
            for i in range(r - 5, r):
                acc += cb[5 + i - r, r] * x2[i]
        y = y + acc
    else:
        for i in range(0, r):
            if cflag:
                y += mb[5 + i - r, r] * x1[i] + cb[5 + i - r, r] * x2[i]
            else:
                y += mb[5 + i - r, r] * x1[i]
    for k in range(r + 1, min(r + 6, n)):
        if cflag:
            y += mb[5 + r - k, k] * x1[k] + cb[5 + r - k, k] * x2[k]
        else:
            y += mb[5 + r - k, k] * x1[k]
    return y


@kernel
def rhs_of(mb, cb, cflag, nm, u, v, a, rhs, tmp, tmp2):
    """
    Fill ``rhs`` with ``M tmp + C tmp2`` of the state ``(u, v, a)`` (a step's, without load).

    ``mb``, ``cb`` are ``M`` and ``C`` by diagonals (:func:`band_columns`); ``tmp = a0 u +
    a2 v + a3 a`` and ``tmp2 = a1 u + a4 v + a5 a`` are filled (``tmp2`` only when
    ``cflag``) as :func:`~.banded.structure_step` forms them.
    """
    mb, cb, u, v, a = borrow(mb), borrow(cb), borrow(u), borrow(v), borrow(a)
    rhs, tmp, tmp2 = borrow(rhs), borrow(tmp), borrow(tmp2)
    a0, a1c, a2, a3, a4, a5 = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5]
    n = u.shape[0]
    for i in range(n):
        tmp[i] = a0 * u[i] + a2 * v[i] + a3 * a[i]
    if cflag:
        for i in range(n):
            tmp2[i] = a1c * u[i] + a4 * v[i] + a5 * a[i]
    for r in range(min(n, 5)):
        rhs[r] = _edge_row(mb, cb, cflag, tmp, tmp2, r, n)
    m0, m1, m2, m3, m4, m5 = mb[0], mb[1], mb[2], mb[3], mb[4], mb[5]
    x = tmp
    if cflag:           # row i + 5
        c0, c1, c2, c3, c4, c5 = cb[0], cb[1], cb[2], cb[3], cb[4], cb[5]
        w = tmp2
        for i in range(n - 10):
            rhs[i + 5] = (((((((m5[i + 5] * x[i + 5] + c5[i + 5] * w[i + 5])
                               + (m0[i + 5] * x[i] + m1[i + 5] * x[i + 1]
                                  + m2[i + 5] * x[i + 2] + m3[i + 5] * x[i + 3]
                                  + m4[i + 5] * x[i + 4] + c0[i + 5] * w[i]
                                  + c1[i + 5] * w[i + 1] + c2[i + 5] * w[i + 2]
                                  + c3[i + 5] * w[i + 3] + c4[i + 5] * w[i + 4]))
                              + (m4[i + 6] * x[i + 6] + c4[i + 6] * w[i + 6]))
                             + (m3[i + 7] * x[i + 7] + c3[i + 7] * w[i + 7]))
                            + (m2[i + 8] * x[i + 8] + c2[i + 8] * w[i + 8]))
                           + (m1[i + 9] * x[i + 9] + c1[i + 9] * w[i + 9]))
                          + (m0[i + 10] * x[i + 10] + c0[i + 10] * w[i + 10]))
    else:
        for i in range(n - 10):
            rhs[i + 5] = (((((m5[i + 5] * x[i + 5]
                              + (m0[i + 5] * x[i] + m1[i + 5] * x[i + 1]
                                 + m2[i + 5] * x[i + 2] + m3[i + 5] * x[i + 3]
                                 + m4[i + 5] * x[i + 4]))
                             + m4[i + 6] * x[i + 6]) + m3[i + 7] * x[i + 7])
                           + m2[i + 8] * x[i + 8]) + m1[i + 9] * x[i + 9]) \
                + m0[i + 10] * x[i + 10]
    for r in range(max(n - 5, 5), n):
        rhs[r] = _edge_row(mb, cb, cflag, tmp, tmp2, r, n)


@kernel
def solve_update(ut, nm, u, v, a, rin, load, uo, vo, ao, y):
    """
    Solve ``(K + a0 M + a1 C) u1 = rin + load`` and update the state to ``(uo, vo, ao)``.

    ``ut`` the factor of :func:`~.banded.band_cho_solve`, ``rin`` :func:`rhs_of` of
    ``(u, v, a)``, ``load`` the load at the new time; the substitutions and the update of
    :func:`~.banded.structure_step`.  The outputs may be the inputs (a step in place), and
    ``rin`` may be ``y`` (scratch of ``n`` entries).
    """
    ut, u, v, a, rin = borrow(ut), borrow(u), borrow(v), borrow(a), borrow(rin)
    load, uo, vo, ao, y = borrow(load), borrow(uo), borrow(vo), borrow(ao), borrow(y)
    a0, a2, a3, dt, gam = nm[0], nm[2], nm[3], nm[6], nm[7]
    n = u.shape[0]
    for r in range(min(n, 5)):      # the forward substitution U^T z = rhs
        acc = rin[r] + load[r]
        for i in range(0, r):
            acc -= ut[r, 5 + i - r] * y[i]
        y[r] = acc * ut[r, 5]
    if n > 5:
        b5, b4, b3, b2, b1 = y[0], y[1], y[2], y[3], y[4]     # z[r - 5] .. z[r - 1]
        for q in range(n - 5):
            r = q + 5
            z = ((rin[r] + load[r]) - ut[r, 0] * b5 - ut[r, 1] * b4 - ut[r, 2] * b3
                 - ut[r, 3] * b2 - ut[r, 4] * b1) * ut[r, 5]
            y[r] = z
            b5, b4, b3, b2, b1 = b4, b3, b2, b1, z
    for q in range(min(n, 5)):      # the backward substitution U x = z
        i = n - 1 - q
        acc = y[i]
        for j in range(i + 1, n):
            acc -= ut[j, 5 + i - j] * y[j]
        y[i] = acc * ut[i, 5]
    if n > 5:
        x1, x2, x3, x4, x5 = y[n - 5], y[n - 4], y[n - 3], y[n - 2], y[n - 1]
        for q in range(n - 5):
            i = n - 6 - q
            x = (y[i] - ut[i + 1, 4] * x1 - ut[i + 2, 3] * x2 - ut[i + 3, 2] * x3
                 - ut[i + 4, 1] * x4 - ut[i + 5, 0] * x5) * ut[i, 5]
            y[i] = x
            x5, x4, x3, x2, x1 = x4, x3, x2, x1, x
    for i in range(n):              # the new state
        x = y[i]
        ai = a0 * (x - u[i]) - a2 * v[i] - a3 * a[i]
        vo[i] = v[i] + dt * ((1.0 - gam) * a[i] + gam * ai)
        ao[i] = ai
        uo[i] = x


@kernel
def newmark_step(mb, cb, cflag, ut, nm, u, v, a, load, uo, vo, ao, y, tmp, tmp2):
    """
    :func:`~.banded.structure_step` from ``(u, v, a)`` to ``(uo, vo, ao)``, the same numbers.

    ``mb``, ``cb`` are ``M`` and ``C`` by diagonals (:func:`band_columns`); ``cflag`` false
    (``C = 0``, :func:`damped`) skips the products with ``C``.  The outputs may be the
    inputs (a step in place); ``y``, ``tmp``, ``tmp2`` are scratch of ``n`` entries
    (``tmp2`` unused when ``cflag`` is false).
    """
    rhs_of(mb, cb, cflag, nm, u, v, a, y, tmp, tmp2)
    solve_update(ut, nm, u, v, a, y, load, uo, vo, ao, y)


@kernel
def solve_update_pair(ut, nm, u, v, a, rin, load, uo, vo, ao, y, u2, v2, a2s, rin2, load2, uo2,
                      vo2, ao2, y2):
    """
    Two independent :func:`solve_update` at once, interleaved row by row, the same numbers.

    The substitutions are chains of dependent operations whose latency, not their count, sets
    the time of a step; two chains in one loop take about the time of one.  The first step
    ``(u, v, a) -> (uo, vo, ao)`` and the second ``(u2, v2, a2s) -> (uo2, vo2, ao2)`` may share
    their inputs, and the second may be in place (``uo2`` is ``u2``) when the first's input
    is the second's; the first's outputs must not be the second's inputs.
    """
    ut, u, v, a, rin = borrow(ut), borrow(u), borrow(v), borrow(a), borrow(rin)
    load, uo, vo, ao, y = borrow(load), borrow(uo), borrow(vo), borrow(ao), borrow(y)
    u2, v2, a2s, rin2 = borrow(u2), borrow(v2), borrow(a2s), borrow(rin2)
    load2, uo2, vo2, ao2, y2 = borrow(load2), borrow(uo2), borrow(vo2), borrow(ao2), borrow(y2)
    a0, a2, a3, dt, gam = nm[0], nm[2], nm[3], nm[6], nm[7]
    n = u.shape[0]
    for r in range(min(n, 5)):      # the forward substitutions U^T z = rhs
        acc = rin[r] + load[r]
        acc2 = rin2[r] + load2[r]
        for i in range(0, r):
            acc -= ut[r, 5 + i - r] * y[i]
            acc2 -= ut[r, 5 + i - r] * y2[i]
        y[r] = acc * ut[r, 5]
        y2[r] = acc2 * ut[r, 5]
    if n > 5:
        b5, b4, b3, b2, b1 = y[0], y[1], y[2], y[3], y[4]
        c5, c4, c3, c2, c1 = y2[0], y2[1], y2[2], y2[3], y2[4]
        for q in range(n - 5):
            r = q + 5
            t0, t1, t2, t3, t4, t5 = ut[r, 0], ut[r, 1], ut[r, 2], ut[r, 3], ut[r, 4], ut[r, 5]
            z = ((rin[r] + load[r]) - t0 * b5 - t1 * b4 - t2 * b3 - t3 * b2 - t4 * b1) * t5
            z2 = ((rin2[r] + load2[r]) - t0 * c5 - t1 * c4 - t2 * c3 - t3 * c2 - t4 * c1) * t5
            y[r] = z
            y2[r] = z2
            b5, b4, b3, b2, b1 = b4, b3, b2, b1, z
            c5, c4, c3, c2, c1 = c4, c3, c2, c1, z2
    for q in range(min(n, 5)):      # the backward substitutions U x = z
        i = n - 1 - q
        acc = y[i]
        acc2 = y2[i]
        for j in range(i + 1, n):
            acc -= ut[j, 5 + i - j] * y[j]
            acc2 -= ut[j, 5 + i - j] * y2[j]
        y[i] = acc * ut[i, 5]
        y2[i] = acc2 * ut[i, 5]
    if n > 5:
        x1, x2, x3, x4, x5 = y[n - 5], y[n - 4], y[n - 3], y[n - 2], y[n - 1]
        w1, w2, w3, w4, w5 = y2[n - 5], y2[n - 4], y2[n - 3], y2[n - 2], y2[n - 1]
        for q in range(n - 5):
            i = n - 6 - q
            s1, s2, s3, s4 = ut[i + 1, 4], ut[i + 2, 3], ut[i + 3, 2], ut[i + 4, 1]
            s5, s0 = ut[i + 5, 0], ut[i, 5]
            x = (y[i] - s1 * x1 - s2 * x2 - s3 * x3 - s4 * x4 - s5 * x5) * s0
            w = (y2[i] - s1 * w1 - s2 * w2 - s3 * w3 - s4 * w4 - s5 * w5) * s0
            y[i] = x
            y2[i] = w
            x5, x4, x3, x2, x1 = x4, x3, x2, x1, x
            w5, w4, w3, w2, w1 = w4, w3, w2, w1, w
    for i in range(n):              # the new states, the first's inputs read first
        x = y[i]
        ai = a0 * (x - u[i]) - a2 * v[i] - a3 * a[i]
        vi = v[i] + dt * ((1.0 - gam) * a[i] + gam * ai)
        x2 = y2[i]
        ai2 = a0 * (x2 - u2[i]) - a2 * v2[i] - a3 * a2s[i]
        vi2 = v2[i] + dt * ((1.0 - gam) * a2s[i] + gam * ai2)
        vo[i] = vi
        ao[i] = ai
        uo[i] = x
        vo2[i] = vi2
        ao2[i] = ai2
        uo2[i] = x2
