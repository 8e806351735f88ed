"""
The wheel-road contact: road profile, surface state under the axles, vehicle step, kinematics.

Array conventions of :mod:`vbi_twin.core.kernels`.
"""

from __future__ import annotations

import math

import numpy as np

from vbi_twin.core.jit import kernel
from vbi_twin.core.kernels.borrow import borrow

from vbi_twin.core.kernels.operators import operator, sample
from vbi_twin.core.kernels.road import settled_road
from vbi_twin.core.kernels.tyre import tyre_axle_step
from vbi_twin.core.vehicle_models.kernel import GROUP, group_step, work_size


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


@kernel(inline=True)
def profile(prof, amp, wn, ph, x):
    """
    Return ``(r, dr/dx, d2r/dx2)`` of the profile seen by the wheel at ``x`` (m).

    With a tyre patch ``prof[4] > 0`` these are the moving averages over the patch.  The
    settled road in the tail of ``prof`` (:mod:`vbi_twin.core.kernels.road`) is added.
    """
    r0, r1, r2 = _base_profile(prof, amp, wn, ph, x)
    s0, s1, s2 = settled_road(prof, x)
    return r0 + s0, r1 + s1, r2 + s2


@kernel(inline=True)
def _base_profile(prof, amp, wn, ph, x):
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
    Array conventions of :mod:`vbi_twin.core.kernels`; besides:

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
    veh : float[n_axles, 6, 8 or more]
        ``(M_v, m_w, k_v, c_v, interaction flag, static load W, k_t, c_t)`` per axle (kg, kg,
        N/m, N s/m, -, N, N/m, N s/m); without the tyre columns, or with ``k_t = 0``, the
        wheel follows the surface (no-jump contact).  Rows of a rigid-body vehicle carry its
        matrices in the columns from 8 on and are advanced together
        (:mod:`vbi_twin.core.vehicle_models.kernel`).
    z : float[n_axles, 3 or 6]
        Body displacement (m, up +, from static equilibrium), velocity and acceleration; then
        the wheel's (6 columns, needed by axles on a tyre).
    surf : float[n_axles, 4]
        Surface state under the wheels at the new time (see :func:`surface`).
    f : float[n_axles]
        Output: contact force (N, compression positive): ``W + M_v z_v'' + m_w s''`` without
        a tyre (negative: the wheel would pull the road up), the tyre force
        (:func:`~vbi_twin.core.kernels.tyre.tyre_axle_step`, never negative) with one.  The
        tyre force uses ``s`` and ``ds/dt`` only, so the impulsive term of the slope kinks in
        ``d2s/dt2`` does not reach an axle on a tyre (the tyre spring smooths the kink).
    z_out : float[n_axles, 3 or 6]
        Output: state at the new time; with 6 columns the wheel of an axle without a tyre is
        the surface ``(s, ds/dt, d2s/dt2)``.

    """
    rigid = veh.shape[1] > GROUP
    for j in range(veh.shape[0]):
        if rigid and veh[j, GROUP] > 0.0:
            if veh[j, GROUP + 1] == 0.0:
                group_step(veh, z, surf, nm, f, z_out, j, np.zeros(work_size(veh)))
            continue
        _axle_step(veh, z, surf, nm, f, z_out, j)


@kernel
def vehicle_step_in(veh, z, surf, nm, f, z_out, work):
    """
    :func:`vehicle_step` on the scratch ``work`` of the rigid-body vehicles, the same numbers.

    ``work`` (float, at least :func:`~vbi_twin.core.vehicle_models.kernel.work_size` of
    ``veh`` entries) is allocated once for the steps of a run.
    """
    veh, z, surf, nm, f, z_out = (borrow(veh), borrow(z), borrow(surf), borrow(nm), borrow(f),
                                  borrow(z_out))
    work = borrow(work)
    rigid = veh.shape[1] > GROUP
    for j in range(veh.shape[0]):
        if rigid and veh[j, GROUP] > 0.0:
            if veh[j, GROUP + 1] == 0.0:
                group_step(veh, z, surf, nm, f, z_out, j, work)
            continue
        _axle_step(veh, z, surf, nm, f, z_out, j)


@kernel(inline=True)
def _axle_step(veh, z, surf, nm, f, z_out, j):
    """Advance the sprung mass of axle row ``j`` (:func:`vehicle_step`)."""
    a0, a1, a2, a3, a4, a5, dt, gam = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5], nm[6], nm[7]
    mv = veh[j, 0]
    mw = veh[j, 1]
    kv = veh[j, 2]
    cv = veh[j, 3]
    if veh[j, 4] <= 0.0:
        f[j] = veh[j, 5]
        for c in range(min(z.shape[1], z_out.shape[1])):
            z_out[j, c] = z[j, c]
        return
    if veh.shape[1] > 6 and veh[j, 6] > 0.0:
        if z.shape[1] < 6 or z_out.shape[1] < 6:
            raise ValueError('an axle on a tyre needs the wheel state: z of 6 columns')
        f[j] = tyre_axle_step(veh, z, j, surf[j, 0], surf[j, 1], nm, z_out)
        return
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
    if z_out.shape[1] >= 6:
        z_out[j, 3] = surf[j, 0]
        z_out[j, 4] = surf[j, 1]
        z_out[j, 5] = surf[j, 2]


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
