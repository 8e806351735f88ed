"""
The Newmark step of the structure for a range of columns of ``(n_free, B)`` states.

:func:`step_columns` takes the operations of :func:`~.banded.structure_step` (as
:func:`~.newmark_rows.rhs_of` and :func:`~.newmark_rows.solve_update` order them) for every
column of a range, so that each column's numbers are those of its one-by-one step bit for
bit; what differs is the arrangement for the processor:

- the columns are taken in chunks of :data:`W`, and within a chunk every row operation is one
  loop over the chunk's columns, which the compiler turns into vector instructions (the same
  operation on neighbouring columns; no change of the order of any column's operations);
- a chunk's intermediate vectors (``tmp = a0 u + a2 v + a3 a``, ``tmp2`` for ``C``, the
  right-hand side being substituted) live in a scratch of ``n_free * W`` entries laid out
  row by row, whose row offsets are compile-time constants;
- the rows near the ends of the band are added term by term, each term one loop over the
  columns, so that they vectorize too;
- the new state may overwrite the old (a step in place): no copy of the states per step.

The kernels index their two-dimensional arguments directly (no row views).
"""

from __future__ import annotations

from vbi_twin.core.jit import kernel

#: Columns per chunk of :func:`step_columns` (its scratch holds ``n_free * W`` entries each).
W = 64


@kernel
def chunk_scratch_size(n_free):
    """Return the entries of each of the three scratch vectors of :func:`step_columns`."""
    return n_free * W


@kernel
def step_columns(mt, ct, cflag, ut, nm, u, v, a, load, uo, vo, ao, ncol, tmp, tmp2, y, ck,
                 chk, inplace, check):
    """
    :func:`~.banded.structure_step` of the columns ``0 .. ncol - 1`` of ``(n, B)`` states.

    Parameters
    ----------
    mt, ct, cflag, ut, nm
        ``M``, ``C`` (banded, transposed), whether ``C`` is nonzero
        (:func:`~.newmark_rows.damped`; false skips the products with ``C``, which add
        only signed zeros), the factor of the effective stiffness and the Newmark constants.
    u, v, a : float[n, B]
        The states the step starts from.
    load : float[n, B]
        The load at the new time (N); the columns stepped are zeroed once added.
    uo, vo, ao : float[n, B]
        Receive the new states of the columns, unless ``inplace``: then ``u``, ``v``, ``a``
        do (and ``uo``, ``vo``, ``ao`` are not used).
    ncol : int
        The columns stepped are ``0 .. ncol - 1``.
    tmp, tmp2, y : float[n * W]
        Scratch (:func:`chunk_scratch_size`).
    ck : float[W]
        Scratch.
    chk : float[B]
        With ``check``, ``x - x`` of every new displacement of a column is added to its entry
        (it stays 0 while the column is finite).
    inplace : bool
        Write the new states into ``u``, ``v``, ``a``.
    check : bool
        Fill ``chk``.

    """
    n = u.shape[0]
    for t in range((ncol + W - 1) // W):
        s = t * W
        nw = min(W, ncol - s)
        _combine(nm, cflag, u, v, a, tmp, tmp2, s, nw, n)
        for r in range(min(n, 5)):
            _edge_forward(mt, ct, cflag, ut, tmp, tmp2, y, load, s, nw, n, r)
        if cflag:
            for r5 in range(max(n - 10, 0)):
                _inner_forward_damped(mt, ct, ut, tmp, tmp2, y, load, s, nw, r5)
        else:
            for r5 in range(max(n - 10, 0)):
                _inner_forward(mt, ut, tmp, y, load, s, nw, r5)
        for r5 in range(max(n - 10, 0)):   # the substitution of the inner rows' right-hand sides
            r = r5 + 5
            u0, u1, u2, u3, u4, d = ut[r, 0], ut[r, 1], ut[r, 2], ut[r, 3], ut[r, 4], ut[r, 5]
            o = r5 * W
            for q in range(nw):
                k = o + q               # the entry of row r - 5
                y[k + 5 * W] = (y[k + 5 * W] - u0 * y[k] - u1 * y[k + W] - u2 * y[k + 2 * W]
                                - u3 * y[k + 3 * W] - u4 * y[k + 4 * W]) * d
        for r in range(max(n - 5, 5), n):
            _edge_forward(mt, ct, cflag, ut, tmp, tmp2, y, load, s, nw, n, r)
        for i in range(n - 1, max(n - 6, -1), -1):
            _edge_backward(ut, y, nw, n, i)
        for i in range(n - 6, -1, -1):
            w1, w2, w3 = ut[i + 1, 4], ut[i + 2, 3], ut[i + 3, 2]
            w4, w5, d = ut[i + 4, 1], ut[i + 5, 0], ut[i, 5]
            o = i * W
            for q in range(nw):
                k = o + q
                y[k] = (y[k] - w1 * y[k + W] - w2 * y[k + 2 * W] - w3 * y[k + 3 * W]
                        - w4 * y[k + 4 * W] - w5 * y[k + 5 * W]) * d
        if inplace:                 # the same arrays in and out: no overlap checks
            _update(nm, u, v, a, y, u, v, a, s, nw, n)
        else:
            _update(nm, u, v, a, y, uo, vo, ao, s, nw, n)
        if check:
            for q in range(nw):
                ck[q] = 0.0
            for i in range(n):
                o = i * W
                for q in range(nw):
                    ck[q] += y[o + q] - y[o + q]
            for q in range(nw):
                chk[s + q] += ck[q]


@kernel(inline=True)
def _combine(nm, cflag, u, v, a, tmp, tmp2, s, nw, n):
    """``tmp = a0 u + a2 v + a3 a`` (and ``tmp2 = a1 u + a4 v + a5 a``) of a chunk."""
    a0, a1c, a2, a3, a4, a5 = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5]
    for i in range(n):
        o = i * W
        for q in range(nw):
            tmp[o + q] = a0 * u[i, s + q] + a2 * v[i, s + q] + a3 * a[i, s + q]
    if cflag:
        for i in range(n):
            o = i * W
            for q in range(nw):
                tmp2[o + q] = a1c * u[i, s + q] + a4 * v[i, s + q] + a5 * a[i, s + q]


@kernel(inline=True)
def _update(nm, u, v, a, y, uo, vo, ao, s, nw, n):
    """Update the states of a chunk from its new displacements ``y`` (``uo`` may be ``u``)."""
    a0, a2, a3, dt, gam = nm[0], nm[2], nm[3], nm[6], nm[7]
    for i in range(n):
        o = i * W
        for q in range(nw):
            b = s + q
            x = y[o + q]
            ai = a0 * (x - u[i, b]) - a2 * v[i, b] - a3 * a[i, b]
            vo[i, b] = v[i, b] + dt * ((1.0 - gam) * a[i, b] + gam * ai)
            ao[i, b] = ai
            uo[i, b] = x


@kernel(inline=True)
def _edge_forward(mt, ct, cflag, ut, x, w, y, load, s, nw, n, r):
    """
    Row ``r`` of the forward substitution of ``M x + C w + load`` (a row near an end).

    The terms are added one at a time in the order of the inner rows
    (:func:`_inner_forward`), each as one loop over the chunk's columns.
    """
    o = r * W
    if r >= 5:                      # the lower band, summed on its own, then the diagonal
        c = mt[r, 0]
        for q in range(nw):
            y[o + q] = c * x[(r - 5) * W + q]
        for i in range(1, 5):
            c = mt[r, i]
            for q in range(nw):
                y[o + q] += c * x[(r - 5 + i) * W + q]
        if cflag:
            for i in range(5):
                c = ct[r, i]
                for q in range(nw):
                    y[o + q] += c * w[(r - 5 + i) * W + q]
            c, e = mt[r, 5], ct[r, 5]
            for q in range(nw):
                y[o + q] = (c * x[o + q] + e * w[o + q]) + y[o + q]
        else:
            c = mt[r, 5]
            for q in range(nw):
                y[o + q] = c * x[o + q] + y[o + q]
    else:                           # the diagonal, then the lower band term by term
        c, e = mt[r, 5], ct[r, 5]
        for q in range(nw):
            y[o + q] = c * x[o + q] + e * w[o + q] if cflag else c * x[o + q]
        for i in range(0, r):
            c, e = mt[r, 5 + i - r], ct[r, 5 + i - r]
            for q in range(nw):
                if cflag:
                    y[o + q] += c * x[i * W + q] + e * w[i * W + q]
                else:
                    y[o + q] += c * x[i * W + q]
    for k in range(r + 1, min(r + 6, n)):      # the upper band
        c, e = mt[k, 5 + r - k], ct[k, 5 + r - k]
        for q in range(nw):
            if cflag:
                y[o + q] += c * x[k * W + q] + e * w[k * W + q]
            else:
                y[o + q] += c * x[k * W + q]
    for q in range(nw):
        y[o + q] = y[o + q] + load[r, s + q]
        load[r, s + q] = 0.0
    for i in range(max(r - 5, 0), r):
        c = ut[r, 5 + i - r]
        for q in range(nw):
            y[o + q] -= c * y[i * W + q]
    d = ut[r, 5]
    for q in range(nw):
        y[o + q] = y[o + q] * d


@kernel(inline=True)
def _edge_backward(ut, y, nw, n, i):
    """Row ``i`` of the backward substitution of ``y`` in place (a row near the end)."""
    o = i * W
    for j in range(i + 1, min(i + 6, n)):
        c = ut[j, 5 + i - j]
        for q in range(nw):
            y[o + q] -= c * y[j * W + q]
    d = ut[i, 5]
    for q in range(nw):
        y[o + q] = y[o + q] * d


@kernel(inline=True)
def _inner_forward(mt, ut, x, y, load, s, nw, r5):
    """Row ``r5 + 5`` of ``M x + load`` into ``y`` (an inner row, C = 0; load zeroed)."""
    r = r5 + 5
    m0, m1, m2, m3, m4, m5 = mt[r, 0], mt[r, 1], mt[r, 2], mt[r, 3], mt[r, 4], mt[r, 5]
    p1, p2, p3, p4, p5 = mt[r + 1, 4], mt[r + 2, 3], mt[r + 3, 2], mt[r + 4, 1], mt[r + 5, 0]
    o = r5 * W
    for q in range(nw):
        k = o + q                       # the entry of row r - 5
        acc = m5 * x[k + 5 * W] + (m0 * x[k] + m1 * x[k + W] + m2 * x[k + 2 * W]
                                   + m3 * x[k + 3 * W] + m4 * x[k + 4 * W])
        acc = ((((acc + p1 * x[k + 6 * W]) + p2 * x[k + 7 * W]) + p3 * x[k + 8 * W])
               + p4 * x[k + 9 * W]) + p5 * x[k + 10 * W]
        y[k + 5 * W] = acc + load[r, s + q]
        load[r, s + q] = 0.0


@kernel(inline=True)
def _inner_forward_damped(mt, ct, ut, x, w, y, load, s, nw, r5):
    """Row ``r5 + 5`` of ``M x + C w + load`` into ``y`` (an inner row; load zeroed)."""
    r = r5 + 5
    m0, m1, m2, m3, m4, m5 = mt[r, 0], mt[r, 1], mt[r, 2], mt[r, 3], mt[r, 4], mt[r, 5]
    p1, p2, p3, p4, p5 = mt[r + 1, 4], mt[r + 2, 3], mt[r + 3, 2], mt[r + 4, 1], mt[r + 5, 0]
    c0, c1, c2, c3, c4, c5 = ct[r, 0], ct[r, 1], ct[r, 2], ct[r, 3], ct[r, 4], ct[r, 5]
    e1, e2, e3, e4, e5 = ct[r + 1, 4], ct[r + 2, 3], ct[r + 3, 2], ct[r + 4, 1], ct[r + 5, 0]
    o = r5 * W
    for q in range(nw):
        k = o + q                       # the entry of row r - 5
        acc = ((m5 * x[k + 5 * W] + c5 * w[k + 5 * W])
               + (m0 * x[k] + m1 * x[k + W] + m2 * x[k + 2 * W] + m3 * x[k + 3 * W]
                  + m4 * x[k + 4 * W] + c0 * w[k] + c1 * w[k + W] + c2 * w[k + 2 * W]
                  + c3 * w[k + 3 * W] + c4 * w[k + 4 * W]))
        acc = ((((acc + (p1 * x[k + 6 * W] + e1 * w[k + 6 * W]))
                 + (p2 * x[k + 7 * W] + e2 * w[k + 7 * W]))
                + (p3 * x[k + 8 * W] + e3 * w[k + 8 * W]))
               + (p4 * x[k + 9 * W] + e4 * w[k + 9 * W]))
        y[k + 5 * W] = (acc + (p5 * x[k + 10 * W] + e5 * w[k + 10 * W])) + load[r, s + q]
        load[r, s + q] = 0.0
