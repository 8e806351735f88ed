"""
The coupled loops with tensionless slabs: block (staggered = one step per block) and iterated.

The loops of :mod:`vbi_twin.core.kernels.coupled_loops` with the structure step replaced by
:func:`~vbi_twin.core.kernels.tensionless.contact_step` (the contact set iterated within the
step) and the preloads of the points off the soil in the load.  Arrays ``tl``, ``st`` and the
scratch ``sc`` as in :mod:`vbi_twin.core.kernels.tensionless`.  Vehicles of every model
advance by :func:`~vbi_twin.core.kernels.contact.vehicle_step`.
"""

from __future__ import annotations

import math

import numpy as np

from vbi_twin.core.jit import kernel
from vbi_twin.core.kernels.banded import predict, structure_step
from vbi_twin.core.kernels.contact import kinematics, surface, vehicle_step_in
from vbi_twin.core.kernels.block_loop import _record, _store_step, block_kinematics
from vbi_twin.core.kernels.coupled_loops import _vehicle_block
from vbi_twin.core.kernels.operators import scatter
from vbi_twin.core.kernels.tyre import tyred
from vbi_twin.core.vehicle_models.kernel import work_size
from vbi_twin.core.kernels.tensionless import (
    contact_lengths, contact_load, contact_step, tl_scratch)


@kernel
def tl_predict_surfaces(geo, edofs, prof, amp, wn, ph, kinks, tl, st, nm, u, v, a, xs, xds,
                        xprev, f, out, sc):
    """
    :func:`~vbi_twin.core.kernels.predict_surfaces` with the current contact set held.

    ``sc`` is :func:`tl_scratch`; ``(u, v, a)`` are not changed.
    """
    mt, ct, ut, active = st[0], st[1], st[2], st[4]
    uc, vc, ac, up, vp, ap, u1, v1, a1, tmp, tmp2, load, load2, dofs, wts, buf, buf2 = sc
    n = u.shape[0]
    dt = nm[6]
    for i in range(n):
        uc[i], vc[i], ac[i] = u[i], v[i], a[i]
    for j in range(xs.shape[0]):
        predict(nm, uc, vc, ac, up, vp, ap)
        x_before = xprev if j == 0 else xs[j - 1]
        surface(geo, edofs, prof, amp, wn, ph, kinks, up, vp, ap, xs[j], xds[j], x_before,
                dt, out[j], dofs, wts, buf, buf2)
        if j + 1 < xs.shape[0]:
            for i in range(n):
                load[i] = 0.0
            scatter(geo, edofs, prof[4], xs[j], f, load, dofs, wts, buf, buf2)
            contact_load(tl, active, load, load2)
            structure_step(mt, ct, ut, nm, uc, vc, ac, load2, u1, v1, a1, tmp, tmp2)
            for i in range(n):
                uc[i], vc[i], ac[i] = u1[i], v1[i], a1[i]


@kernel
def tl_structure_steps(geo, edofs, patch, tl, st, nm, u, v, a, xs, fs, weights, out_u, out_v,
                       out_c, sc):
    """
    Take ``K`` structural steps in place with contact (:func:`contact_step` per step).

    Fills ``out_u``, ``out_v`` ``[K, n_free]`` with the displacements and velocities and
    ``out_c[K, S]`` with the contact lengths (m) of each step; ``sc`` is :func:`tl_scratch`.
    Returns the steps taken (fewer when a slab's effective matrix lost positive
    definiteness).
    """
    n = u.shape[0]
    u1, v1, a1, tmp, tmp2, load, load2, dofs, wts, buf, buf2 = sc[6:]
    for j in range(xs.shape[0]):
        for i in range(n):
            load[i] = 0.0
        scatter(geo, edofs, patch, xs[j], fs[j], load, dofs, wts, buf, buf2)
        ok = contact_step(tl, st, nm, u, v, a, load, u1, v1, a1, tmp, tmp2, load2)
        for i in range(n):
            u[i], v[i], a[i] = u1[i], v1[i], a1[i]
            out_u[j, i] = u1[i]
            out_v[j, i] = v1[i]
        contact_lengths(tl, weights, st[4], out_c[j])
        if not ok:
            return j + 1
    return xs.shape[0]


@kernel
def tl_run_block_steps(geo, edofs, prof, amp, wn, ph, kinks, tl, st, nm, veh, kin, u, v, a,
                       z, f_hold, k0, n_steps, block, weights, rec_n, rec_d, rec_w,
                       out_x, out_f, out_z, out_s, out_rec, out_c):
    """
    :func:`~vbi_twin.core.kernels.run_block_steps` on tensionless foundations.

    The same block sequence (predict the surfaces with the forces held and the contact set
    held, vehicle steps, structure steps with the contact iteration); ``block = 1`` is the
    staggered scheme.  ``out_c[n_steps, S]`` gets the contact lengths (m).
    """
    n = u.shape[0]
    nax = veh.shape[0]
    xs, xds = np.zeros((block, nax)), np.zeros((block, nax))
    surfs = np.zeros((block, nax, 4))
    fs, zs = np.zeros((block, nax)), np.zeros((block, nax))
    ws = np.zeros((block, nax))
    us, vs = np.zeros((block, n)), np.zeros((block, n))
    cs = np.zeros((block, out_c.shape[1]))
    xprev, xdot = np.zeros(nax), np.zeros(nax)
    sc = tl_scratch(n)
    dt = nm[6]
    exchanges = 0
    kinematics(kin, k0 * dt, xprev, xdot)
    k = 0
    while k < n_steps:
        m = min(block, n_steps - k)
        block_kinematics(kin, k0 + k, m, dt, xs, xds)
        tl_predict_surfaces(geo, edofs, prof, amp, wn, ph, kinks, tl, st, nm, u, v, a,
                            xs[:m], xds[:m], xprev, f_hold, surfs[:m], sc)
        exchanges += 1
        _vehicle_block(veh, z, surfs[:m], nm, fs[:m], zs[:m], ws[:m])
        done = tl_structure_steps(geo, edofs, prof[4], tl, st, nm, u, v, a, xs[:m], fs[:m],
                                  weights, us[:m], vs[:m], cs[:m], sc)
        for j in range(done):
            finite = _store_step(k + j, us[j], xs[j], fs[j], zs[j], ws[j], out_x, out_f, out_z,
                                 out_s, rec_n, rec_d, rec_w, out_rec)
            for s in range(cs.shape[1]):
                out_c[k + j, s] = cs[j, s]
            if not finite or (j + 1 == done and done < m):
                return k + j + 1, exchanges
        for i in range(nax):
            xprev[i] = xs[m - 1, i]
            f_hold[i] = fs[m - 1, i]
        k += m
    return n_steps, exchanges


@kernel
def tl_run_steps(geo, edofs, prof, amp, wn, ph, kinks, tl, st, nm, veh, kin, u, v, a, z, k0,
                 n_steps, tol, max_iter, weights, rec_n, rec_d, rec_w, out_x, out_f, out_z,
                 out_s, out_rec, out_c):
    """
    :func:`~vbi_twin.core.kernels.run_steps` of the iterated scheme on tensionless slabs.

    Each exchange takes the structural step with the contact iteration, from the contact set
    the previous exchange ended with; the exchanges repeat until the contact forces change
    by less than ``tol`` relative (at most ``max_iter``).  ``out_c[n_steps, S]`` gets the
    contact lengths (m).  Returns ``(steps_done, exchanges)``.
    """
    n = u.shape[0]
    nax = veh.shape[0]
    sc = tl_scratch(n)
    up, vp, ap = sc[0], sc[1], sc[2]
    u1, v1, a1, tmp, tmp2, load, load2, dofs, wts, buf, buf2 = sc[6:]
    x, xdot, xprev = np.zeros(nax), np.zeros(nax), np.zeros(nax)
    surf = np.zeros((nax, 4))
    f, fold = np.zeros(nax), np.zeros(nax)
    z1 = np.zeros((nax, z.shape[1]))
    work = np.zeros(work_size(veh))
    dt = nm[6]
    total = 0
    kinematics(kin, k0 * dt, xprev, xdot)
    for k in range(n_steps):
        kinematics(kin, (k0 + k + 1) * dt, x, xdot)
        predict(nm, u, v, a, up, vp, ap)
        ok = True
        for it in range(max_iter):
            if it == 0:
                surface(geo, edofs, prof, amp, wn, ph, kinks, up, vp, ap, x, xdot, xprev, dt,
                        surf, dofs, wts, buf, buf2)
            else:
                surface(geo, edofs, prof, amp, wn, ph, kinks, u1, v1, a1, x, xdot, xprev, dt,
                        surf, dofs, wts, buf, buf2)
            vehicle_step_in(veh, z, surf, nm, f, z1, work)
            for i in range(n):
                load[i] = 0.0
            scatter(geo, edofs, prof[4], x, f, load, dofs, wts, buf, buf2)
            ok = contact_step(tl, st, nm, u, v, a, load, u1, v1, a1, tmp, tmp2, load2)
            total += 1
            dmax, fmax = 0.0, 1.0
            for j in range(nax):
                dmax = max(dmax, abs(f[j] - fold[j]))
                fmax = max(fmax, abs(f[j]))
                fold[j] = f[j]
            if not ok or (it > 0 and dmax <= tol * fmax):
                break
        finite = ok
        for i in range(n):
            u[i], v[i], a[i] = u1[i], v1[i], a1[i]
            if not math.isfinite(u1[i]):
                finite = False
        for j in range(nax):
            for c in range(z.shape[1]):
                z[j, c] = z1[j, c]
            xprev[j] = x[j]
            out_x[k, j], out_f[k, j], out_z[k, j] = x[j], f[j], z1[j, 0]
            out_s[k, j] = z1[j, 3] if tyred(veh, j) else surf[j, 0]
            if not math.isfinite(f[j]):
                finite = False
        contact_lengths(tl, weights, st[4], out_c[k])
        _record(rec_n, rec_d, rec_w, u, out_rec[k])
        if not finite:
            return k + 1, total
    return n_steps, total
