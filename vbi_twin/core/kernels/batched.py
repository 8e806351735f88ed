"""
The coupled block loop for ``B`` scenarios that share one structural model.

The scenarios differ in their vehicles, profiles and run lengths; they share the mesh, the
banded ``M``, ``C`` and the factor of the effective stiffness (:mod:`.banded`) and the time
step.  The structural state of the batch is held as ``(n_free, B)`` arrays (a column per
scenario), so that one banded multi-right-hand-side solve per step serves all of them; the
axle and profile arrays are padded to the largest size of the batch and each scenario's
kernels see only its own slice (``[:n_axles[b]]``, no inactive axles).  Each column goes
through the operations of :func:`~.banded.structure_step` in their order
(:func:`~.batched_newmark.step_columns`, vectorized over the columns), and each
scenario through those of :func:`~.coupled_loops.run_block_steps`, so that a scenario's
numbers are those of its one-by-one run (``block = 1``: the staggered scheme).

The scenarios are ordered by decreasing run length: the columns of the scenarios that have
finished are the last ones and drop out of the structural steps.  The per-scenario work
(:mod:`.batched_contact`) locates each axle once per step and takes the explicit predictor
only at the DOFs the surface operators read.
"""

from __future__ import annotations

import math

import numpy as np

from vbi_twin.core.jit import kernel

from vbi_twin.core.kernels.batched_contact import axle_surfaces, scatter_weights
from vbi_twin.core.kernels.batched_newmark import chunk_scratch_size, step_columns, W
from vbi_twin.core.kernels.borrow import borrow
from vbi_twin.core.kernels.contact import kinematics, vehicle_step
from vbi_twin.core.kernels.coupled_loops import _record
from vbi_twin.core.kernels.newmark_rows import damped
from vbi_twin.core.kernels.operators import MAXW


@kernel
def _columns(mbs, j):
    """Return the columns to step at step ``j`` of a block: up to the last with ``mbs > j``."""
    for b in range(mbs.shape[0] - 1, -1, -1):
        if mbs[b] > j:
            return b + 1
    return 0


@kernel
def run_batch(geo, edofs, mt, ct, ut, nm, prof, n_prof, amp, wn, ph, n_harm, kinks, n_kinks,
              veh, kin, n_axles, u, v, a, z, f_hold, n_steps, block, rec_n, rec_d, rec_w,
              out_x, out_f, out_z, out_s, out_rec, done):
    """
    Run the block coupling (``block`` steps per exchange) of ``B`` scenarios from step 0.

    Notes
    -----
    geo, edofs, mt, ct, ut, nm
        The shared structure (:func:`~.coupled_loops.run_block_steps`).
    prof, amp, wn, ph, kinks : float[B, ...]
        Each scenario's profile arrays, padded; ``n_prof``, ``n_harm``, ``n_kinks`` (int[B])
        their lengths.
    veh, kin, z, f_hold : float[B, n_axles_max, ...]
        Each scenario's axle arrays, body states (6 columns, updated in place) and the forces
        held by the first block (N, updated to those of the last step); ``n_axles`` (int[B]).
    u, v, a : float[n_free, B]
        Structural states at step 0, updated in place.
    n_steps : int[B]
        Steps of each scenario, in decreasing order (ValueError otherwise).
    rec_n, rec_d, rec_w
        Recorded responses (:func:`~.operators.record_operators`), shared.
    out_x, out_f, out_z, out_s : float[B, n_steps_max + 1, n_axles_max]
        Rows ``1 ..`` filled as :func:`~.coupled_loops.run_block_steps` fills its rows.
    out_rec : float[B, n_steps_max + 1, n_rec]
        Rows ``1 ..`` filled with the recorded responses.
    done : int[B]
        Filled with the steps each scenario took (fewer than ``n_steps`` when its state
        became non-finite).

    """
    n, nb = u.shape
    for b in range(1, nb):
        if n_steps[b] > n_steps[b - 1]:
            raise ValueError('run_batch: the scenarios must come in decreasing n_steps')
    nmax = veh.shape[1]
    steps = (np.zeros((block, nb, nmax)), np.zeros((block, nb, nmax)),
             np.zeros((block, nb, nmax, 4)), np.zeros((block, nb, nmax)),
             np.zeros((block, nb, nmax)), np.zeros((block, nb, nmax)))
    ops = (np.zeros((block, nb, nmax, MAXW), dtype=np.int64),
           np.zeros((block, nb, nmax, MAXW)), np.zeros((block, nb, nmax), dtype=np.int64))
    nc = chunk_scratch_size(n)
    states = (np.zeros((n, nb)), np.zeros((n, nb)), np.zeros((n, nb)), np.zeros((n, nb)),
              np.zeros((n, nb)), np.zeros((n, nb)), np.zeros(nc),
              np.zeros(nc), np.zeros(nc), np.zeros(W), np.zeros((n, nb)))
    small = (np.zeros((3, MAXW), dtype=np.int64), np.zeros((3, MAXW)),
             np.zeros(3, dtype=np.int64), np.zeros(MAXW, dtype=np.int64), np.zeros(MAXW),
             np.zeros(4), np.zeros(4))
    per_b = (np.zeros((nb, nmax)), np.zeros((nb, nmax)), np.zeros((nmax, z.shape[2])),
             np.zeros(nb, dtype=np.int64), np.ones(nb, dtype=np.bool_), np.zeros(nb))
    _run(geo, edofs, mt, ct, ut, nm, prof, n_prof, amp, wn, ph, n_harm, kinks, n_kinks, veh,
         kin, n_axles, u, v, a, z, f_hold, n_steps, block, rec_n, rec_d, rec_w, out_x, out_f,
         out_z, out_s, out_rec, done, *steps, *ops, *states, *small, *per_b)


@kernel
def _run(geo, edofs, mt, ct, ut, nm, prof, n_prof, amp, wn, ph, n_harm, kinks, n_kinks, veh,
         kin, n_axles, u, v, a, z, f_hold, n_steps, block, rec_n, rec_d, rec_w, out_x, out_f,
         out_z, out_s, out_rec, done, xs, xds, surfs, fs, zs, ws, d0, w0, c0, uc, vc, ac, u1,
         v1, a1, tmp,
         tmp2, y, ck, load, ops_d, ops_w, cnt, ds, dw, buf, buf2, xprev, xdot, z1, mbs,
         live, chk):
    """Run the loop of :func:`run_batch` on borrowed views of its arrays and scratch."""
    geo, edofs, mt, ct, ut, nm = (borrow(geo), borrow(edofs), borrow(mt), borrow(ct),
                                  borrow(ut), borrow(nm))
    prof, amp, wn, ph, kinks = borrow(prof), borrow(amp), borrow(wn), borrow(ph), borrow(kinks)
    veh, kin, z, f_hold = borrow(veh), borrow(kin), borrow(z), borrow(f_hold)
    u, v, a = borrow(u), borrow(v), borrow(a)
    rec_n, rec_d, rec_w = borrow(rec_n), borrow(rec_d), borrow(rec_w)
    out_x, out_f, out_z, out_s = borrow(out_x), borrow(out_f), borrow(out_z), borrow(out_s)
    out_rec = borrow(out_rec)
    xs, xds, surfs, fs = borrow(xs), borrow(xds), borrow(surfs), borrow(fs)
    zs, ws, d0, w0, c0 = borrow(zs), borrow(ws), borrow(d0), borrow(w0), borrow(c0)
    uc, vc, ac, u1, v1, a1 = borrow(uc), borrow(vc), borrow(ac), borrow(u1), borrow(v1), borrow(a1)
    tmp, tmp2 = borrow(tmp), borrow(tmp2)
    y, ck, load = borrow(y), borrow(ck), borrow(load)
    ops_d, ops_w, cnt, ds, dw = borrow(ops_d), borrow(ops_w), borrow(cnt), borrow(ds), borrow(dw)
    buf, buf2, xprev, xdot, z1 = borrow(buf), borrow(buf2), borrow(xprev), borrow(xdot), borrow(z1)
    n, nb = u.shape
    nz = z.shape[2]
    dt = nm[6]
    cflag = damped(ct)
    k_total = 0
    for b in range(nb):
        done[b] = n_steps[b]
        k_total = max(k_total, n_steps[b])
        na = n_axles[b]
        kinematics(kin[b, :na], 0.0, xprev[b, :na], xdot[b, :na])
    k = 0
    while k < k_total:
        m = min(block, k_total - k)
        for b in range(nb):
            mbs[b] = max(0, min(block, n_steps[b] - k)) if live[b] else 0
            na = n_axles[b]
            for j in range(mbs[b]):
                kinematics(kin[b, :na], (k + j + 1) * dt, xs[j, b, :na], xds[j, b, :na])
        su, sv, sa = u, v, a        # the surfaces of the block, forces held
        for j in range(m):
            for b in range(nb):
                if j >= mbs[b]:
                    continue
                na, nk = n_axles[b], n_kinks[b]
                pb = prof[b, :n_prof[b]]
                xp = xprev[b, :na] if j == 0 else xs[j - 1, b, :na]
                axle_surfaces(geo, edofs, pb, amp[b, :n_harm[b]], wn[b, :n_harm[b]],
                              ph[b, :n_harm[b]], kinks[b, :nk], su, sv, sa, b, xs[j, b, :na],
                              xds[j, b, :na], xp, dt, surfs[j, b, :na], d0[j, b], w0[j, b],
                              c0[j, b], ops_d, ops_w, cnt, ds, dw, buf, buf2)
                if j + 1 < mbs[b]:
                    scatter_weights(d0[j, b], w0[j, b], c0[j, b], f_hold[b, :na], load, b)
            ncol = _columns(mbs, j + 1)
            if j + 1 < m and ncol > 0:  # from (u, v, a), then between two scratch states
                if j % 2 == 0:
                    step_columns(mt, ct, cflag, ut, nm, su, sv, sa, load, u1, v1, a1, ncol, tmp,
                                 tmp2, y, ck, chk, False, False)
                    su, sv, sa = u1, v1, a1
                else:
                    step_columns(mt, ct, cflag, ut, nm, su, sv, sa, load, uc, vc, ac, ncol, tmp,
                                 tmp2, y, ck, chk, False, False)
                    su, sv, sa = uc, vc, ac
        for b in range(nb):         # the vehicles' steps
            na = n_axles[b]
            for j in range(mbs[b]):
                vehicle_step(veh[b, :na], z[b, :na], surfs[j, b, :na], nm, fs[j, b, :na],
                             z1[:na])
                for i in range(na):
                    for c in range(nz):
                        z[b, i, c] = z1[i, c]
                    zs[j, b, i] = z1[i, 0]
                    on_tyre = veh.shape[2] > 6 and veh[b, i, 6] > 0.0 and veh[b, i, 4] > 0.0
                    ws[j, b, i] = z1[i, 3] if on_tyre else surfs[j, b, i, 0]   # as tyred()
        for j in range(m):          # the structure's steps with the contact forces
            ncol = _columns(mbs, j)
            if ncol == 0:
                continue
            for b in range(ncol):
                if j < mbs[b]:
                    scatter_weights(d0[j, b], w0[j, b], c0[j, b], fs[j, b, :n_axles[b]],
                                    load, b)
            for b in range(ncol):
                chk[b] = 0.0
            step_columns(mt, ct, cflag, ut, nm, u, v, a, load, u, v, a, ncol, tmp, tmp2, y, ck,
                         chk, True, True)
            for b in range(ncol):
                if j >= mbs[b]:
                    continue
                finite = chk[b] == 0.0
                r = k + j + 1
                for i in range(n_axles[b]):
                    out_x[b, r, i] = xs[j, b, i]
                    out_f[b, r, i] = fs[j, b, i]
                    out_z[b, r, i] = zs[j, b, i]
                    out_s[b, r, i] = ws[j, b, i]
                    if not math.isfinite(fs[j, b, i]):
                        finite = False
                _record(rec_n, rec_d, rec_w, u[:, b], out_rec[b, r])
                if not finite:
                    done[b] = r
                    live[b] = False
                    mbs[b] = j + 1
        for b in range(nb):
            if mbs[b] > 0:
                for i in range(n_axles[b]):
                    xprev[b, i] = xs[mbs[b] - 1, b, i]
                    f_hold[b, i] = fs[mbs[b] - 1, b, i]
        k += m
