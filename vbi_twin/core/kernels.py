"""
Per-step numerical kernels: surface sampling, load scatter, Newmark steps, the coupled loop.

These functions are the single implementation of the time stepping.  They take plain numpy
arrays so that :mod:`vbi_twin.core.jit` can compile them with numba; with ``VBI_TWIN_NO_JIT=1``
they run as pure Python (the reference path).  :mod:`vbi_twin.core.stepper` wraps them in
objects with a ``step()`` method (used by the ROS nodes); :func:`run_steps` loops over the
same functions for the in-process driver.

Array conventions
-----------------
geo : float[n_struct, 4]
    Per structure: ``x0`` (road coordinate of its first node, m), element length ``le`` (m),
    number of elements ``ne`` and the Timoshenko shear parameter ``phi`` (0: Euler-Bernoulli).
edofs : int[n_struct, ne_max, 4]
    Free-DOF index of ``(w_i, theta_i, w_j, theta_j)`` of every element, -1 where constrained.
prof : float[5]
    Profile ``(kind, position, height, length, patch)``; kinds 0 flat, 1 step, 2 ramp,
    3 cosine bump, 4 ISO 8608 (harmonics ``amp``, ``wn`` rad/m, ``ph`` rad, already filtered).
nm : float[8]
    Newmark constants ``(a0, a1, a2, a3, a4, a5, dt, gamma)``.
Banded matrices are stored in LAPACK upper form with 6 rows (half bandwidth 5).

"""

from __future__ import annotations

import math

import numpy as np

from vbi_twin.core.jit import kernel

BAND = 5
MAXW = 24


@kernel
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


@kernel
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


@kernel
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
def sample(geo, edofs, vec, x, patch, side, order, dofs, wts, buf, buf2):
    """Evaluate the surface operator of ``order`` at ``x`` on the DOF vector ``vec``."""
    n = operator(geo, edofs, x, patch, side, order, dofs, wts, buf, buf2)
    acc = 0.0
    for i in range(n):
        acc += wts[i] * vec[dofs[i]]
    return acc


@kernel
def _raw_profile(prof, x, deriv):
    kind = int(prof[0])
    p = prof[1]
    h = prof[2]
    ln = prof[3]
    if kind == 1:  # step
        if deriv == -1:
            return h * max(x - p, 0.0)
        if deriv == 0:
            return h if x >= p else 0.0
        return 0.0
    if kind == 2:  # ramp
        r = (x - p) / ln
        if deriv == -1:
            if r <= 0.0:
                return 0.0
            if r <= 1.0:
                return h * ln * r * r / 2.0
            return h * (ln / 2.0 + (x - p - ln))
        if deriv == 0:
            return h * min(max(r, 0.0), 1.0)
        if deriv == 1:
            return h / ln if 0.0 <= r < 1.0 else 0.0
        return 0.0
    if kind == 3:  # cosine bump
        r = (x - p) / ln
        k = 2.0 * math.pi / ln
        if deriv == -1:
            if r <= 0.0:
                return 0.0
            if r <= 1.0:
                return 0.5 * h * ((x - p) - math.sin(k * (x - p)) / k)
            return 0.5 * h * ln
        if r < 0.0 or r > 1.0:
            return 0.0
        if deriv == 0:
            return 0.5 * h * (1.0 - math.cos(k * (x - p)))
        if deriv == 1:
            return 0.5 * h * k * math.sin(k * (x - p))
        return 0.5 * h * k * k * math.cos(k * (x - p))
    return 0.0


@kernel
def profile(prof, amp, wn, ph, x):
    """
    Return ``(r, dr/dx, d2r/dx2)`` of the profile seen by the wheel at ``x`` (m).

    With a tyre patch ``prof[4] > 0`` these are the moving averages over the patch.
    """
    a = prof[4]
    if int(prof[0]) == 4:
        r0 = 0.0
        r1 = 0.0
        r2 = 0.0
        for i in range(amp.shape[0]):
            arg = wn[i] * x + ph[i]
            c = math.cos(arg)
            sn = math.sin(arg)
            r0 += amp[i] * c
            r1 -= amp[i] * wn[i] * sn
            r2 -= amp[i] * wn[i] * wn[i] * c
        return r0, r1, r2
    if int(prof[0]) == 0:
        return 0.0, 0.0, 0.0
    if a <= 0.0:
        return _raw_profile(prof, x, 0), _raw_profile(prof, x, 1), _raw_profile(prof, x, 2)
    h = 0.5 * a
    r0 = (_raw_profile(prof, x + h, -1) - _raw_profile(prof, x - h, -1)) / a
    r1 = (_raw_profile(prof, x + h, 0) - _raw_profile(prof, x - h, 0)) / a
    r2 = (_raw_profile(prof, x + h, 1) - _raw_profile(prof, x - h, 1)) / a
    return r0, r1, r2


@kernel
def surface(geo, edofs, prof, amp, wn, ph, kinks, u, v, a, x, xdot, xprev, dt, out,
            dofs, wts, buf, buf2):
    """
    Surface state under each axle at the structural state ``(u, v, a)``.

    Notes
    -----
    Array conventions of the module docstring; besides:

    kinks : float[n_kinks, 3]
        ``(x, profile slope jump, structural flag)`` of points where the surface slope seen
        by the wheel jumps; crossing one adds the impulsive wheel acceleration
        ``|xdot| * jump / dt`` (no-jump contact over a kink).
    x, xdot, xprev : float[n_axles]
        Axle positions (m) and velocities (m/s) at the new time, positions at the old time.
    out : float[n_axles, 4]
        Filled with ``(s, ds/dt, d2s/dt2, ds/dx)``: displacement (m, up +), total velocity
        (m/s), total acceleration (m/s^2) and slope of the surface (structure + profile).

    """
    patch = prof[4]
    for j in range(x.shape[0]):
        xj = x[j]
        vj = xdot[j]
        n = operator(geo, edofs, xj, patch, 1, 0, dofs, wts, buf, buf2)
        w0 = 0.0
        v0 = 0.0
        a0 = 0.0
        for i in range(n):
            w0 += wts[i] * u[dofs[i]]
            v0 += wts[i] * v[dofs[i]]
            a0 += wts[i] * a[dofs[i]]
        n = operator(geo, edofs, xj, patch, 1, 1, dofs, wts, buf, buf2)
        w1 = 0.0
        v1 = 0.0
        for i in range(n):
            w1 += wts[i] * u[dofs[i]]
            v1 += wts[i] * v[dofs[i]]
        w2 = sample(geo, edofs, u, xj, patch, 1, 2, dofs, wts, buf, buf2)
        r0, r1, r2 = profile(prof, amp, wn, ph, xj)
        slope = w1 + r1
        sdd = a0 + 2.0 * vj * v1 + vj * vj * (w2 + r2)
        xo = xprev[j]
        for k in range(kinks.shape[0]):
            xk = kinks[k, 0]
            if (xo < xk <= xj) or (xj <= xk < xo):
                jump = kinks[k, 1]
                if kinks[k, 2] > 0.0:
                    jump += (sample(geo, edofs, u, xk, 0.0, 1, 1, dofs, wts, buf, buf2)
                             - sample(geo, edofs, u, xk, 0.0, -1, 1, dofs, wts, buf, buf2))
                sdd += abs(vj) * jump / dt
        out[j, 0] = w0 + r0
        out[j, 1] = v0 + vj * slope
        out[j, 2] = sdd
        out[j, 3] = slope


@kernel
def vehicle_step(veh, z, surf, nm, f, z_out):
    """
    Advance the sprung masses one step and return the contact forces.

    Notes
    -----
    nm : float[8]
        Newmark constants.
    veh : float[n_axles, 6]
        ``(M_v, m_w, k_v, c_v, interaction flag, static load W)`` per axle (kg, kg, N/m,
        N s/m, -, N).
    z : float[n_axles, 3]
        Body displacement (m, up +, from static equilibrium), velocity and acceleration.
    surf : float[n_axles, 4]
        Surface state under the wheels at the new time (see :func:`surface`).
    f : float[n_axles]
        Output: contact force (N, compression positive) ``W + M_v z_v'' + m_w z_w''``.
    z_out : float[n_axles, 3]
        Output: body state at the new time.

    """
    a0, a1, a2, a3, a4, a5, dt, gam = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5], nm[6], nm[7]
    for j in range(veh.shape[0]):
        mv = veh[j, 0]
        mw = veh[j, 1]
        kv = veh[j, 2]
        cv = veh[j, 3]
        if veh[j, 4] <= 0.0:
            f[j] = veh[j, 5]
            z_out[j, 0] = z[j, 0]
            z_out[j, 1] = z[j, 1]
            z_out[j, 2] = z[j, 2]
            continue
        zj = z[j, 0]
        vj = z[j, 1]
        aj = z[j, 2]
        keff = kv + a0 * mv + a1 * cv
        rhs = (kv * surf[j, 0] + cv * surf[j, 1] + mv * (a0 * zj + a2 * vj + a3 * aj)
               + cv * (a1 * zj + a4 * vj + a5 * aj))
        z1 = rhs / keff
        acc1 = a0 * (z1 - zj) - a2 * vj - a3 * aj
        vel1 = vj + dt * ((1.0 - gam) * aj + gam * acc1)
        z_out[j, 0] = z1
        z_out[j, 1] = vel1
        z_out[j, 2] = acc1
        f[j] = veh[j, 5] + mv * acc1 + mw * surf[j, 2]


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
def scatter(geo, edofs, patch, x, f, load, dofs, wts, buf, buf2):
    """Add the consistent load vector of downward contact forces ``f`` (N) at ``x``."""
    for j in range(x.shape[0]):
        n = operator(geo, edofs, x[j], patch, 1, 0, dofs, wts, buf, buf2)
        for i in range(n):
            load[dofs[i]] -= f[j] * wts[i]


@kernel
def structure_step(mt, ct, ut, nm, u, v, a, load, u1, v1, a1, tmp, tmp2):
    """
    One Newmark step of ``M u'' + C u' + K u = load`` from ``(u, v, a)`` to ``(u1, v1, a1)``.

    ``mt``, ``ct`` are M and C in the kernels' banded layout, ``ut`` the factor of
    ``K + a0 M + a1 C`` (:func:`factor_for_kernels`); ``load`` is the load at the new time.
    """
    a0, a1c, a2, a3, a4, a5, dt, gam = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5], nm[6], nm[7]
    n = u.shape[0]
    for i in range(n):
        tmp[i] = a0 * u[i] + a2 * v[i] + a3 * a[i]
        tmp2[i] = a1c * u[i] + a4 * v[i] + a5 * a[i]
    band_matvec2(mt, ct, tmp, tmp2, u1)
    for i in range(n):
        u1[i] += load[i]
    band_cho_solve(ut, u1)
    for i in range(n):
        a1[i] = a0 * (u1[i] - u[i]) - a2 * v[i] - a3 * a[i]
        v1[i] = v[i] + dt * ((1.0 - gam) * a[i] + gam * a1[i])


@kernel
def predict(nm, u, v, a, up, vp, ap):
    """Explicit predictor of the structural state one step ahead (constant acceleration)."""
    dt = nm[6]
    for i in range(u.shape[0]):
        up[i] = u[i] + dt * v[i] + 0.5 * dt * dt * a[i]
        vp[i] = v[i] + dt * a[i]
        ap[i] = a[i]


@kernel
def kinematics(kin, t, x, xdot):
    """
    Axle positions (m) and velocities (m/s) at time ``t`` (s).

    ``kin[j] = (x_entry, direction, speed, entry_time)``: the axle stands at ``x_entry``
    until ``entry_time`` and then moves at constant ``speed`` in ``direction``.
    """
    for j in range(kin.shape[0]):
        dtj = t - kin[j, 3]
        if dtj >= 0.0:
            x[j] = kin[j, 0] + kin[j, 1] * kin[j, 2] * dtj
            xdot[j] = kin[j, 1] * kin[j, 2]
        else:
            x[j] = kin[j, 0]
            xdot[j] = 0.0


def record_operators(geo: np.ndarray, edofs: np.ndarray, probes: np.ndarray) -> tuple:
    """
    Sparse operators of recorded responses, for :func:`run_steps`.

    Parameters
    ----------
    geo, edofs : ndarray
        Structure arrays (module docstring).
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
def run_steps(geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, veh, kin, u, v, a, z,
              k0, n_steps, iterate, tol, max_iter, rec_n, rec_d, rec_w,
              out_x, out_f, out_z, out_s, out_rec):
    """
    Run ``n_steps`` coupled steps in place from the state ``(u, v, a, z)`` at step ``k0``.

    Each step: axle kinematics at ``t = (k0 + k + 1) dt`` (the global step index, so that a
    run split into segments gives the same numbers as one run), surface under the axles from
    the predicted (or, when ``iterate``, the latest) structural state, vehicle step, structure
    step; with ``iterate`` the exchange repeats until the contact forces change by less than
    ``tol`` relative.  Array conventions of the module docstring and of :func:`surface`,
    :func:`vehicle_step`, :func:`structure_step` and :func:`kinematics`.

    Notes
    -----
    rec_n, rec_d, rec_w
        Recorded responses (:func:`record_operators`).
    out_x, out_f, out_z, out_s : float[n_steps, n_axles]
        Filled with axle positions (m), contact forces (N), body and wheel displacements (m)
        of steps ``k0 + 1 ..``.
    out_rec : float[n_steps, n_rec]
        Filled with the recorded responses.

    Returns
    -------
    (steps_done, iterations) : tuple of int
        ``steps_done < n_steps`` when the state became non-finite.

    """
    n = u.shape[0]
    nax = veh.shape[0]
    dofs = np.zeros(MAXW, dtype=np.int64)
    wts = np.zeros(MAXW)
    buf = np.zeros(4)
    buf2 = np.zeros(4)
    up = np.zeros(n)
    vp = np.zeros(n)
    ap = np.zeros(n)
    u1 = np.zeros(n)
    v1 = np.zeros(n)
    a1 = np.zeros(n)
    tmp = np.zeros(n)
    tmp2 = np.zeros(n)
    load = np.zeros(n)
    x = np.zeros(nax)
    xdot = np.zeros(nax)
    xprev = np.zeros(nax)
    surf = np.zeros((nax, 4))
    f = np.zeros(nax)
    fold = np.zeros(nax)
    z1 = np.zeros((nax, 3))
    dt = nm[6]
    total_iter = 0
    kinematics(kin, k0 * dt, xprev, xdot)
    for k in range(n_steps):
        t1 = (k0 + k + 1) * dt
        kinematics(kin, t1, x, xdot)
        predict(nm, u, v, a, up, vp, ap)
        n_it = max_iter if iterate else 1
        for it in range(n_it):
            if it == 0:
                surface(geo, edofs, prof, amp, wn, ph, kinks, up, vp, ap, x, xdot, xprev, dt,
                        surf, dofs, wts, buf, buf2)
            else:
                surface(geo, edofs, prof, amp, wn, ph, kinks, u1, v1, a1, x, xdot, xprev, dt,
                        surf, dofs, wts, buf, buf2)
            vehicle_step(veh, z, surf, nm, f, z1)
            for i in range(n):
                load[i] = 0.0
            scatter(geo, edofs, prof[4], x, f, load, dofs, wts, buf, buf2)
            structure_step(mt, ct, ut, nm, u, v, a, load, u1, v1, a1, tmp, tmp2)
            total_iter += 1
            if iterate:
                dmax = 0.0
                fmax = 1.0
                for j in range(nax):
                    dmax = max(dmax, abs(f[j] - fold[j]))
                    fmax = max(fmax, abs(f[j]))
                    fold[j] = f[j]
                if it > 0 and dmax <= tol * fmax:
                    break
        finite = True
        for i in range(n):
            u[i] = u1[i]
            v[i] = v1[i]
            a[i] = a1[i]
            if not math.isfinite(u1[i]):
                finite = False
        for j in range(nax):
            z[j, 0] = z1[j, 0]
            z[j, 1] = z1[j, 1]
            z[j, 2] = z1[j, 2]
            xprev[j] = x[j]
            out_x[k, j] = x[j]
            out_f[k, j] = f[j]
            out_z[k, j] = z1[j, 0]
            out_s[k, j] = surf[j, 0]
            if not math.isfinite(f[j]):
                finite = False
        for p in range(rec_n.shape[0]):
            acc = 0.0
            for i in range(rec_n[p]):
                acc += rec_w[p, i] * u[rec_d[p, i]]
            out_rec[k, p] = acc
        if not finite:
            return k + 1, total_iter
    return n_steps, total_iter


@kernel
def _step_in_place(geo, edofs, patch, mt, ct, ut, nm, u, v, a, x, f, load, u1, v1, a1, tmp,
                   tmp2, dofs, wts, buf, buf2):
    """One structural step of ``(u, v, a)`` in place with forces ``f`` at ``x`` (scratch given)."""
    for i in range(u.shape[0]):
        load[i] = 0.0
    scatter(geo, edofs, patch, x, f, load, dofs, wts, buf, buf2)
    structure_step(mt, ct, ut, nm, u, v, a, load, u1, v1, a1, tmp, tmp2)
    for i in range(u.shape[0]):
        u[i] = u1[i]
        v[i] = v1[i]
        a[i] = a1[i]


@kernel
def predict_surfaces(geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, u, v, a, xs, xds,
                     xprev, f, out):
    """
    Surface states under the axles for the ``K`` steps after ``(u, v, a)``, forces held.

    The first step of the block coupling: the structure is stepped on scratch state with the
    contact forces ``f`` held constant, and the surface of each step comes from the explicit
    predictor of the state before it (as in :func:`run_steps`), so that ``K = 1`` is exactly
    the staggered surface.  ``(u, v, a)`` are not changed.

    Notes
    -----
    xs, xds : float[K, n_axles]
        Axle positions (m) and velocities (m/s) at the steps ``1 .. K`` of the block.
    xprev : float[n_axles]
        Positions at the current step (impulsive term at slope kinks).
    f : float[n_axles]
        Contact forces (N, compression +) held over the block.
    out : float[K, n_axles, 4]
        Filled with ``(s, ds/dt, d2s/dt2, ds/dx)`` of every axle at every step.

    """
    n = u.shape[0]
    dofs = np.zeros(MAXW, dtype=np.int64)
    wts = np.zeros(MAXW)
    buf = np.zeros(4)
    buf2 = np.zeros(4)
    uc = u.copy()
    vc = v.copy()
    ac = a.copy()
    up = np.zeros(n)
    vp = np.zeros(n)
    ap = np.zeros(n)
    u1 = np.zeros(n)
    v1 = np.zeros(n)
    a1 = np.zeros(n)
    tmp = np.zeros(n)
    tmp2 = np.zeros(n)
    load = np.zeros(n)
    dt = nm[6]
    n_block = xs.shape[0]
    for j in range(n_block):
        predict(nm, uc, vc, ac, up, vp, ap)
        if j == 0:
            surface(geo, edofs, prof, amp, wn, ph, kinks, up, vp, ap, xs[j], xds[j], xprev,
                    dt, out[j], dofs, wts, buf, buf2)
        else:
            surface(geo, edofs, prof, amp, wn, ph, kinks, up, vp, ap, xs[j], xds[j],
                    xs[j - 1], dt, out[j], dofs, wts, buf, buf2)
        if j + 1 < n_block:
            _step_in_place(geo, edofs, prof[4], mt, ct, ut, nm, uc, vc, ac, xs[j], f, load,
                           u1, v1, a1, tmp, tmp2, dofs, wts, buf, buf2)


@kernel
def structure_steps(geo, edofs, patch, mt, ct, ut, nm, u, v, a, xs, fs, out_u, out_v):
    """
    Take ``K`` structural steps in place with the contact forces ``fs`` at ``xs``.

    The step of the bridge's block: :func:`scatter` and :func:`structure_step` per step.

    Notes
    -----
    xs, fs : float[K, n_axles]
        Axle positions (m) and contact forces (N, compression +) of the steps.
    out_u, out_v : float[K, n_free]
        Filled with the displacements and velocities reached at each step.

    """
    n = u.shape[0]
    dofs = np.zeros(MAXW, dtype=np.int64)
    wts = np.zeros(MAXW)
    buf = np.zeros(4)
    buf2 = np.zeros(4)
    u1 = np.zeros(n)
    v1 = np.zeros(n)
    a1 = np.zeros(n)
    tmp = np.zeros(n)
    tmp2 = np.zeros(n)
    load = np.zeros(n)
    for j in range(xs.shape[0]):
        _step_in_place(geo, edofs, patch, mt, ct, ut, nm, u, v, a, xs[j], fs[j], load, u1, v1,
                       a1, tmp, tmp2, dofs, wts, buf, buf2)
        for i in range(n):
            out_u[j, i] = u[i]
            out_v[j, i] = v[i]


@kernel
def vehicle_steps(veh, z, surfs, nm, fs, out_z):
    """
    Take ``K`` vehicle steps in place on the surfaces ``surfs`` (float[K, n_axles, 4]).

    Fills ``fs`` (float[K, n_axles]) with the contact forces (N) and ``out_z``
    (float[K, n_axles]) with the body displacements (m) of each step.
    """
    nax = veh.shape[0]
    z1 = np.zeros((nax, 3))
    for j in range(surfs.shape[0]):
        vehicle_step(veh, z, surfs[j], nm, fs[j], z1)
        for i in range(nax):
            z[i, 0] = z1[i, 0]
            z[i, 1] = z1[i, 1]
            z[i, 2] = z1[i, 2]
            out_z[j, i] = z1[i, 0]


@kernel
def run_block_steps(geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, veh, kin, u, v, a,
                    z, f_hold, k0, n_steps, block, rec_n, rec_d, rec_w,
                    out_x, out_f, out_z, out_s, out_rec):
    """
    Run ``n_steps`` steps of the block coupling in place (one exchange per ``block`` steps).

    Per block of ``K = block`` steps (fewer at the end): the structure predicts the surfaces
    of the ``K`` steps with the forces ``f_hold`` (:func:`predict_surfaces`), the vehicles
    take the ``K`` steps on them (:func:`vehicle_steps`), then the structure takes the ``K``
    steps with the vehicles' contact forces (:func:`structure_steps`); ``f_hold`` becomes the
    forces of the block's last step.  This is the sequence the bridge and truck nodes run
    across processes with one round trip per block.  ``block = 1`` is the staggered scheme of
    :func:`run_steps`.  Arguments as :func:`run_steps`; ``f_hold`` (N, updated in place)
    starts as the static axle loads.

    Returns
    -------
    (steps_done, exchanges) : tuple of int
        ``steps_done < n_steps`` when the state became non-finite.

    """
    n = u.shape[0]
    nax = veh.shape[0]
    xs = np.zeros((block, nax))
    xds = np.zeros((block, nax))
    surfs = np.zeros((block, nax, 4))
    fs = np.zeros((block, nax))
    zs = np.zeros((block, nax))
    us = np.zeros((block, n))
    vs = np.zeros((block, n))
    xprev = np.zeros(nax)
    xdot = np.zeros(nax)
    dt = nm[6]
    exchanges = 0
    kinematics(kin, k0 * dt, xprev, xdot)
    k = 0
    while k < n_steps:
        m = min(block, n_steps - k)
        for j in range(m):
            kinematics(kin, (k0 + k + j + 1) * dt, xs[j], xds[j])
        predict_surfaces(geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, u, v, a,
                         xs[:m], xds[:m], xprev, f_hold, surfs[:m])
        exchanges += 1
        vehicle_steps(veh, z, surfs[:m], nm, fs[:m], zs[:m])
        structure_steps(geo, edofs, prof[4], mt, ct, ut, nm, u, v, a, xs[:m], fs[:m],
                        us[:m], vs[:m])
        for j in range(m):
            finite = True
            for i in range(n):
                if not math.isfinite(us[j, i]):
                    finite = False
            for i in range(nax):
                out_x[k + j, i] = xs[j, i]
                out_f[k + j, i] = fs[j, i]
                out_z[k + j, i] = zs[j, i]
                out_s[k + j, i] = surfs[j, i, 0]
                if not math.isfinite(fs[j, i]):
                    finite = False
            for p in range(rec_n.shape[0]):
                acc = 0.0
                for i in range(rec_n[p]):
                    acc += rec_w[p, i] * us[j, rec_d[p, i]]
                out_rec[k + j, p] = acc
            if not finite:
                return k + j + 1, exchanges
        for i in range(nax):
            xprev[i] = xs[m - 1, i]
            f_hold[i] = fs[m - 1, i]
        k += m
    return n_steps, exchanges


@kernel
def influence_series(geo, edofs, patch, g, xs, loads):
    """
    Quasi-static response history ``-sum_j W_j G(x_j(t))`` from an influence vector ``g``.

    ``g = K^-1 q^T`` for a response ``q u`` (reciprocity), so that the response to downward
    loads ``W_j`` (N) at the axle positions ``xs[t, j]`` (m) is ``-sum_j W_j (P(x_j) g)``.
    """
    dofs = np.zeros(MAXW, dtype=np.int64)
    wts = np.zeros(MAXW)
    buf = np.zeros(4)
    buf2 = np.zeros(4)
    out = np.zeros(xs.shape[0])
    for t in range(xs.shape[0]):
        acc = 0.0
        for j in range(xs.shape[1]):
            acc -= loads[j] * sample(geo, edofs, g, xs[t, j], patch, 1, 0, dofs, wts, buf, buf2)
        out[t] = acc
    return out
