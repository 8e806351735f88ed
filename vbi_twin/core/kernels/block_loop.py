"""
The loop of the block coupling, and the recording of a step's outputs.

:func:`block_loop` runs :func:`~.coupled_loops.run_block_steps` on its scratch.  Per block the
structure predicts the surfaces of the ``K`` steps with the forces held, the vehicles take the
``K`` steps on them and the structure takes the ``K`` steps with their contact forces (the
three parts the bridge and truck nodes run across processes).  The prediction of step
``j + 1`` and the structure's step ``j`` do not depend on each other (step ``j`` needs the
vehicles' forces of step ``j``, on the surface of the prediction of step ``j``), so the loop
takes them together in one interleaved solve (:func:`~.coupled_parts.load_step_pair`), with
the vehicles' step ``j`` before them: each of the two runs the operations of its part in turn,
so the numbers are those of the parts run one after the other.  The arrays are
:func:`~.borrow.borrow`-ed inside.
"""

from __future__ import annotations

import math

from vbi_twin.core.jit import kernel

from vbi_twin.core.kernels.batched_contact import axle_surfaces
from vbi_twin.core.kernels.borrow import borrow
from vbi_twin.core.kernels.contact import kinematics, vehicle_step_in
from vbi_twin.core.kernels.coupled_parts import load_step, load_step_pair
from vbi_twin.core.kernels.newmark_rows import rhs_of
from vbi_twin.core.kernels.tyre import tyred


@kernel
def _record(rec_n, rec_d, rec_w, u, out):
    """Fill ``out[n_rec]`` with the recorded responses (:func:`record_operators`) of ``u``."""
    for p in range(rec_n.shape[0]):
        acc = 0.0
        for i in range(rec_n[p]):
            acc += rec_w[p, i] * u[rec_d[p, i]]
        out[p] = acc


@kernel
def _store_step(row, u, x, f, z, w, out_x, out_f, out_z, out_s, rec_n, rec_d, rec_w, out_rec):
    """
    Copy one step of a block to the outputs' ``row``; return whether it is finite.

    ``u`` the structure's displacements, ``x``, ``f``, ``z``, ``w`` the axles' positions,
    contact forces, vehicle states and surfaces of the step.
    """
    finite = True
    for i in range(u.shape[0]):
        if not math.isfinite(u[i]):
            finite = False
    for i in range(x.shape[0]):
        out_x[row, i] = x[i]
        out_f[row, i] = f[i]
        out_z[row, i] = z[i]
        out_s[row, i] = w[i]
        if not math.isfinite(f[i]):
            finite = False
    _record(rec_n, rec_d, rec_w, u, out_rec[row])
    return finite


@kernel(inline=True)
def block_kinematics(kin, k, m, dt, xs, xds):
    """Fill ``xs[j]``, ``xds[j]`` with the axle positions and velocities at steps ``k + j + 1``."""
    for j in range(m):
        kinematics(kin, (k + j + 1) * dt, xs[j], xds[j])


@kernel(inline=True)
def vehicle_advance(veh, z, surf, nm, f, z1, work, out_z, out_w):
    """
    Take one vehicle step from ``z`` (updated in place) on ``surf``, the forces into ``f``.

    :func:`~vbi_twin.core.kernels.contact.vehicle_step_in` into the scratch ``z1``, then
    ``out_z``, ``out_w`` (float[n_axles]) get the body displacements and the wheels (the
    surface for an axle without a tyre), m.
    """
    vehicle_step_in(veh, z, surf, nm, f, z1, work)
    for i in range(veh.shape[0]):
        for c in range(z.shape[1]):
            z[i, c] = z1[i, c]
        out_z[i] = z1[i, 0]
        out_w[i] = z1[i, 3] if tyred(veh, i) else surf[i, 0]


@kernel
def block_loop(geo, edofs, prof, amp, wn, ph, kinks, mb, cb, cflag, ut, nm, veh, kin, u, v, a,
               z, f_hold, k0, n_steps, block, rec_n, rec_d, rec_w, out_x, out_f, out_z, out_s,
               out_rec, xs, xds, surfs, fs, zs, ws, xprev, xdot, z1, d0, w0, c0, uc, vc, ac,
               load, y, tmp, tmp2, rc, ru, ops_d, ops_w, cnt, ds, dw, buf, buf2, load2, y2,
               work):
    """
    Run the loop of :func:`~.coupled_loops.run_block_steps` on its scratch (module notes).

    Scratch as :func:`~.coupled_loops.run_block_steps` allocates it; ``load2``, ``y2`` of
    ``n_free`` entries for the second step of a pair, ``work`` the vehicles'
    (:func:`~vbi_twin.core.kernels.contact.vehicle_step_in`).
    """
    geo, edofs, prof, amp, wn, ph = (borrow(geo), borrow(edofs), borrow(prof), borrow(amp),
                                     borrow(wn), borrow(ph))
    kinks, u, v, a, xs, xds = (borrow(kinks), borrow(u), borrow(v), borrow(a), borrow(xs),
                               borrow(xds))
    xprev, surfs, fs, d0, w0, c0 = (borrow(xprev), borrow(surfs), borrow(fs), borrow(d0),
                                    borrow(w0), borrow(c0))
    uc, vc, ac, rc, ru = borrow(uc), borrow(vc), borrow(ac), borrow(rc), borrow(ru)
    veh, z, z1, f_hold = borrow(veh), borrow(z), borrow(z1), borrow(f_hold)
    mb, cb, ut, nm, kin = borrow(mb), borrow(cb), borrow(ut), borrow(nm), borrow(kin)
    rec_n, rec_d, rec_w, out_rec = borrow(rec_n), borrow(rec_d), borrow(rec_w), borrow(out_rec)
    out_x, out_f, out_z, out_s = borrow(out_x), borrow(out_f), borrow(out_z), borrow(out_s)
    zs, ws, xdot, load, y = borrow(zs), borrow(ws), borrow(xdot), borrow(load), borrow(y)
    tmp, tmp2, load2, y2, work = borrow(tmp), borrow(tmp2), borrow(load2), borrow(y2), borrow(work)
    ops_d, ops_w, cnt, ds, dw = (borrow(ops_d), borrow(ops_w), borrow(cnt), borrow(ds),
                                 borrow(dw))
    buf, buf2 = borrow(buf), borrow(buf2)
    nax = veh.shape[0]
    n = u.shape[0]
    dt = nm[6]
    exchanges = 0
    rhs_of(mb, cb, cflag, nm, u, v, a, ru, tmp, tmp2)
    kinematics(kin, k0 * dt, xprev, xdot)
    k = 0
    while k < n_steps:
        m = min(block, n_steps - k)
        block_kinematics(kin, k0 + k, m, dt, xs, xds)
        exchanges += 1
        su, sv, sa, rs = u, v, a, ru        # the predicted state of step j
        bad = -1                            # the first step found non-finite
        for j in range(m):
            xp = xprev if j == 0 else xs[j - 1]
            axle_surfaces(geo, edofs, prof, amp, wn, ph, kinks, su.reshape((n, 1)),
                          sv.reshape((n, 1)), sa.reshape((n, 1)), 0, xs[j], xds[j], xp, dt,
                          surfs[j], d0[j], w0[j], c0[j], ops_d, ops_w, cnt, ds, dw, buf, buf2)
            vehicle_advance(veh, z, surfs[j], nm, fs[j], z1, work, zs[j], ws[j])
            if bad >= 0:        # the vehicles finish the block, as the nodes' parts do
                if j + 1 < m:
                    load_step(mb, cb, cflag, ut, nm, su, sv, sa, rs, d0[j], w0[j], c0[j],
                              f_hold, load, uc, vc, ac, rc, y, tmp, tmp2, j + 2 < m)
                    su, sv, sa, rs = uc, vc, ac, rc
                continue
            if j + 1 < m:
                load_step_pair(mb, cb, cflag, ut, nm, d0[j], w0[j], c0[j], tmp, tmp2,
                               su, sv, sa, rs, f_hold, load, uc, vc, ac, rc, y, j + 2 < m,
                               u, v, a, ru, fs[j], load2, u, v, a, ru, y2, True)
                su, sv, sa, rs = uc, vc, ac, rc
            else:
                load_step(mb, cb, cflag, ut, nm, u, v, a, ru, d0[j], w0[j], c0[j], fs[j], load,
                          u, v, a, ru, y, tmp, tmp2, True)
            if not _store_step(k + j, u, xs[j], fs[j], zs[j], ws[j], out_x, out_f, out_z,
                               out_s, rec_n, rec_d, rec_w, out_rec):
                bad = k + j
        if bad >= 0:
            return bad + 1, exchanges
        for i in range(nax):
            xprev[i] = xs[m - 1, i]
            f_hold[i] = fs[m - 1, i]
        k += m
    return n_steps, exchanges
