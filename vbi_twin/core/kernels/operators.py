"""
Sparse surface operators on the structures' DOF vector: shape functions, point and patch weights.

:func:`operator` gives the weights of the displacement (order 0), slope (1) or curvature (2)
seen at a road coordinate; :func:`scatter` distributes axle forces with the order-0 weights,
:func:`record_operators` builds the operators of recorded responses and
:func:`influence_series` sums a quasi-static response history from an influence vector.
Array conventions of :mod:`vbi_twin.core.kernels`.
"""

from __future__ import annotations

import math

import numpy as np

from vbi_twin.core.jit import kernel
from vbi_twin.core.kernels.borrow import borrow

#: Most sparse weights of one operator (two patch ends on two structures, 4 DOFs each, ...).
MAXW = 24


@kernel(inline=True)
def shape(xi, le, phi, deriv, out):
    """
    Fill ``out[4]`` with the ``deriv``-th x-derivative (0, 1, 2) of the w shape functions.

    Interdependent-interpolation Timoshenko shape functions; ``phi = 0`` is cubic Hermite.
    """
    d = 1.0 + phi
    if deriv == 0:
        x2 = xi * xi
        x3 = x2 * xi
        out[0] = (2 * x3 - 3 * x2 - phi * xi + 1 + phi) / d
        out[1] = le * (x3 - (2 + phi / 2) * x2 + (1 + phi / 2) * xi) / d
        out[2] = -(2 * x3 - 3 * x2 - phi * xi) / d
        out[3] = le * (x3 - (1 - phi / 2) * x2 - (phi / 2) * xi) / d
    elif deriv == 1:
        x2 = xi * xi
        out[0] = (6 * x2 - 6 * xi - phi) / (d * le)
        out[1] = (3 * x2 - (4 + phi) * xi + (1 + phi / 2)) / d
        out[2] = -(6 * x2 - 6 * xi - phi) / (d * le)
        out[3] = (3 * x2 - (2 - phi) * xi - phi / 2) / d
    elif deriv == 2:
        out[0] = (12 * xi - 6) / (d * le * le)
        out[1] = (6 * xi - (4 + phi)) / (d * le)
        out[2] = -(12 * xi - 6) / (d * le * le)
        out[3] = (6 * xi - (2 - phi)) / (d * le)
    else:  # integral from 0 to xi, times le
        x2 = xi * xi
        x3 = x2 * xi
        x4 = x3 * xi
        out[0] = le * (x4 / 2 - x3 - phi * x2 / 2 + (1 + phi) * xi) / d
        out[1] = le * le * (x4 / 4 - (2 + phi / 2) * x3 / 3 + (1 + phi / 2) * x2 / 2) / d
        out[2] = -le * (x4 / 2 - x3 - phi * x2 / 2) / d
        out[3] = le * le * (x4 / 4 - (1 - phi / 2) * x3 / 3 - (phi / 4) * x2) / d


@kernel(inline=True)
def locate(geo, x, side):
    """
    Return ``(structure, element, xi)`` at road coordinate ``x``; structure -1 on ground.

    ``side`` >= 0 takes the structure to the right of a shared end point, < 0 the left one.
    """
    for s in range(geo.shape[0]):
        x0 = geo[s, 0]
        le = geo[s, 1]
        ne = int(geo[s, 2])
        x1 = x0 + ne * le
        inside = (x0 <= x < x1) if side >= 0 else (x0 < x <= x1)
        if inside:
            r = (x - x0) / le
            e = int(math.floor(r))
            if e > ne - 1:
                e = ne - 1
            if e < 0:
                e = 0
            xi = r - e
            if side < 0 and xi <= 0.0 and e > 0:
                e -= 1
                xi = 1.0
            return s, e, xi
    return -1, 0, 0.0


@kernel(inline=True)
def _point(geo, edofs, x, side, deriv, scale, dofs, wts, n, buf):
    s, e, xi = locate(geo, x, side)
    if s < 0:
        return n
    shape(xi, geo[s, 1], geo[s, 3], deriv, buf)
    for i in range(4):
        d = edofs[s, e, i]
        if d >= 0:
            dofs[n] = d
            wts[n] = scale * buf[i]
            n += 1
    return n


@kernel
def _window(geo, edofs, xa, xb, scale, dofs, wts, n, buf, buf2):
    for s in range(geo.shape[0]):
        x0 = geo[s, 0]
        le = geo[s, 1]
        ne = int(geo[s, 2])
        lo = max(xa, x0)
        hi = min(xb, x0 + ne * le)
        if hi <= lo:
            continue
        e0 = min(max(int(math.floor((lo - x0) / le)), 0), ne - 1)
        e1 = min(max(int(math.floor((hi - x0) / le)), 0), ne - 1)
        for e in range(e0, e1 + 1):
            xe = x0 + e * le
            pa = max(lo, xe)
            pb = min(hi, xe + le)
            if pb <= pa:
                continue
            shape((pa - xe) / le, le, geo[s, 3], 3, buf)
            shape((pb - xe) / le, le, geo[s, 3], 3, buf2)
            for i in range(4):
                d = edofs[s, e, i]
                if d >= 0 and n < dofs.shape[0]:
                    dofs[n] = d
                    wts[n] = scale * (buf2[i] - buf[i])
                    n += 1
    return n


@kernel
def operator(geo, edofs, x, patch, side, order, dofs, wts, buf, buf2):
    """
    Fill sparse weights of the surface operator of ``order`` at ``x``; return their count.

    Order 0 is the surface displacement seen by the wheel (point value, or the moving average
    over the tyre patch), order 1 its x-derivative and order 2 its second x-derivative.  The
    load of an axle is distributed with the order-0 weights (virtual work).
    """
    n = 0
    if patch <= 0.0:
        return _point(geo, edofs, x, side, order, 1.0, dofs, wts, n, buf)
    h = 0.5 * patch
    if order == 0:
        return _window(geo, edofs, x - h, x + h, 1.0 / patch, dofs, wts, n, buf, buf2)
    n = _point(geo, edofs, x + h, -1, order - 1, 1.0 / patch, dofs, wts, n, buf)
    return _point(geo, edofs, x - h, 1, order - 1, -1.0 / patch, dofs, wts, n, buf)


@kernel
def operator_scratch():
    """Scratch arrays of :func:`operator`: DOF indices, weights and two shape buffers."""
    return np.zeros(MAXW, dtype=np.int64), np.zeros(MAXW), np.zeros(4), np.zeros(4)


@kernel
def sample(geo, edofs, vec, x, patch, side, order, dofs, wts, buf, buf2):
    """Evaluate the surface operator of ``order`` at ``x`` on the DOF vector ``vec``."""
    n = operator(geo, edofs, x, patch, side, order, dofs, wts, buf, buf2)
    acc = 0.0
    for i in range(n):
        acc += wts[i] * vec[dofs[i]]
    return acc


@kernel
def scatter(geo, edofs, patch, x, f, load, dofs, wts, buf, buf2):
    """Add the consistent load vector of downward contact forces ``f`` (N) at ``x``."""
    for j in range(x.shape[0]):
        n = operator(geo, edofs, x[j], patch, 1, 0, dofs, wts, buf, buf2)
        for i in range(n):
            load[dofs[i]] -= f[j] * wts[i]


def record_operators(geo: np.ndarray, edofs: np.ndarray, probes: np.ndarray) -> tuple:
    """
    Sparse operators of recorded responses, for :func:`run_steps`.

    Parameters
    ----------
    geo, edofs : ndarray
        Structure arrays (:mod:`vbi_twin.core.kernels`).
    probes : float[n_rec, 3]
        ``(x, side, order)`` per recorded response: displacement (order 0) or curvature
        (order 2) at road coordinate ``x`` (m), from the structure on ``side``.

    Returns
    -------
    (rec_n, rec_d, rec_w) : tuple of ndarray
        Counts, DOF indices and weights, ``int[n_rec]``, ``int[n_rec, MAXW]``,
        ``float[n_rec, MAXW]``.

    """
    n_rec = probes.shape[0]
    rec_n = np.zeros(n_rec, dtype=np.int64)
    rec_d = np.zeros((n_rec, MAXW), dtype=np.int64)
    rec_w = np.zeros((n_rec, MAXW))
    buf, buf2 = np.zeros(4), np.zeros(4)
    for p in range(n_rec):
        rec_n[p] = operator(geo, edofs, float(probes[p, 0]), 0.0, int(probes[p, 1]),
                            int(probes[p, 2]), rec_d[p], rec_w[p], buf, buf2)
    return rec_n, rec_d, rec_w


@kernel
def influence_series(geo, edofs, patch, g, xs, loads):
    """
    Quasi-static response history ``-sum_j W_j G(x_j(t))`` from an influence vector ``g``.

    ``g = K^-1 q^T`` for a response ``q u`` (reciprocity), so that the response to downward
    loads ``W_j`` (N) at the axle positions ``xs[t, j]`` (m) is ``-sum_j W_j (P(x_j) g)``.
    """
    dofs, wts, buf, buf2 = operator_scratch()
    out = np.zeros(xs.shape[0])
    _influence_into(geo, edofs, patch, g, xs, loads, out, dofs, wts, buf, buf2)
    return out


@kernel
def _influence_into(geo, edofs, patch, g, xs, loads, out, dofs, wts, buf, buf2):
    """Fill ``out`` as :func:`influence_series` on borrowed views (:mod:`.borrow`)."""
    geo, edofs, g, xs, loads = borrow(geo), borrow(edofs), borrow(g), borrow(xs), borrow(loads)
    out, dofs, wts, buf, buf2 = borrow(out), borrow(dofs), borrow(wts), borrow(buf), borrow(buf2)
    for t in range(xs.shape[0]):
        acc = 0.0
        for j in range(xs.shape[1]):
            if patch > 0.0:
                val = sample(geo, edofs, g, xs[t, j], patch, 1, 0, dofs, wts, buf, buf2)
            else:               # sample() of a point contact, written out (no calls)
                val = 0.0
                s, e, xi = locate(geo, xs[t, j], 1)
                if s >= 0:
                    shape(xi, geo[s, 1], geo[s, 3], 0, buf)
                    for i in range(4):
                        d = edofs[s, e, i]
                        if d >= 0:
                            val += (1.0 * buf[i]) * g[d]
            acc -= loads[j] * val
        out[t] = acc
