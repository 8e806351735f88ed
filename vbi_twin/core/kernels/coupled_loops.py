"""
The coupled time-step loops: the staggered/iterated scheme and the block scheme.

:func:`run_steps` runs the staggered (or iterated) coupling in one compiled loop;
:func:`run_block_steps` the block coupling from its three parts, which the bridge and the
truck nodes run across processes: :func:`predict_surfaces`, :func:`vehicle_steps` and
:func:`structure_steps` (its loop: :func:`~.block_loop.block_loop`).  Array conventions of
:mod:`vbi_twin.core.kernels`.  The vehicle step
(:func:`~vbi_twin.core.kernels.contact.vehicle_step`) advances the sprung-mass axles and the
rigid-body vehicles (:mod:`vbi_twin.core.vehicle_models.kernel`) alike; the loops call it on
scratch allocated once per run (:func:`~vbi_twin.core.kernels.contact.vehicle_step_in`).
"""

from __future__ import annotations

import math

import numpy as np

from vbi_twin.core.jit import kernel

from vbi_twin.core.kernels.block_loop import _record, block_loop, vehicle_advance
from vbi_twin.core.kernels.contact import kinematics, surface, vehicle_step_in
from vbi_twin.core.kernels.coupled_parts import load_step, order0_weights, predict_pass
from vbi_twin.core.kernels.newmark_rows import band_columns, damped, rhs_of
from vbi_twin.core.kernels.operators import MAXW
from vbi_twin.core.kernels.tyre import tyred
from vbi_twin.core.vehicle_models.kernel import work_size


@kernel
def _bands(mt, ct):
    """Return ``M`` and ``C`` by diagonals (:func:`~.newmark_rows.band_columns`)."""
    mb = np.empty((6, mt.shape[0]))
    cb = np.empty((6, ct.shape[0]))
    band_columns(mt, mb)
    band_columns(ct, cb)
    return mb, cb


@kernel
def _pass_scratch(n, block, nax):
    """
    Scratch of :func:`~.coupled_parts.predict_pass` for blocks of ``block`` steps.

    ``(d0, w0, c0)`` the order-0 weights of a block, ``(uc, vc, ac, load, y, tmp, tmp2, rc,
    ru)`` of ``n`` entries, ``(ops_d, ops_w, cnt, ds, dw, buf, buf2)`` those of the axle
    operators.
    """
    weights = (np.zeros((block, nax, MAXW), dtype=np.int64), np.zeros((block, nax, MAXW)),
               np.zeros((block, nax), dtype=np.int64))
    vectors = (np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n),
               np.zeros(n), np.zeros(n), np.zeros(n))
    small = (np.zeros((3, MAXW), dtype=np.int64), np.zeros((3, MAXW)),
             np.zeros(3, dtype=np.int64), np.zeros(MAXW, dtype=np.int64), np.zeros(MAXW),
             np.zeros(4), np.zeros(4))
    return weights, vectors, small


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
    ``tol`` relative.  Array conventions of :mod:`vbi_twin.core.kernels` and of :func:`surface`,
    :func:`vehicle_step`, :func:`structure_step` and :func:`kinematics`.

    Notes
    -----
    rec_n, rec_d, rec_w
        Recorded responses (:func:`record_operators`).
    out_x, out_f, out_z, out_s : float[n_steps, n_axles]
        Filled with axle positions (m), contact forces (N), body and wheel displacements (m)
        of steps ``k0 + 1 ..`` (the wheel of an axle without a tyre is the surface).
    out_rec : float[n_steps, n_rec]
        Filled with the recorded responses.

    Returns
    -------
    (steps_done, iterations) : tuple of int
        ``steps_done < n_steps`` when the state became non-finite.

    """
    n = u.shape[0]
    nax = veh.shape[0]
    weights, vectors, small = _pass_scratch(n, 1, nax)
    x = np.zeros((1, nax))
    xdot = np.zeros((1, nax))
    mb, cb = _bands(mt, ct)
    return _steps(geo, edofs, prof, amp, wn, ph, kinks, mb, cb, damped(ct), ut, nm, veh, kin,
                  u, v, a, z, k0, n_steps, iterate, tol, max_iter, rec_n, rec_d, rec_w, out_x,
                  out_f, out_z, out_s, out_rec, x, xdot, np.zeros(nax), np.zeros((1, nax, 4)),
                  np.zeros(nax), np.zeros(nax), np.zeros((nax, z.shape[1])), *weights,
                  *vectors, *small, np.zeros(work_size(veh)))


@kernel
def _steps(geo, edofs, prof, amp, wn, ph, kinks, mb, cb, cflag, ut, nm, veh, kin, u, v, a, z,
           k0, n_steps, iterate, tol, max_iter, rec_n, rec_d, rec_w, out_x, out_f, out_z,
           out_s, out_rec, xs, xds, xprev, surfs, f, fold, z1, d0, w0, c0, u1, v1, a1, load,
           y, tmp, tmp2, rc, ru, ops_d, ops_w, cnt, ds, dw, buf, buf2, work):
    """Run the loop of :func:`run_steps` on its scratch (weights of one step)."""
    n = u.shape[0]
    nax = veh.shape[0]
    nz = z.shape[1]
    dt = nm[6]
    total_iter = 0
    x, xdot, surf = xs[0], xds[0], surfs[0]
    rhs_of(mb, cb, cflag, nm, u, v, a, ru, tmp, tmp2)
    kinematics(kin, k0 * dt, xprev, xdot)
    for k in range(n_steps):
        t1 = (k0 + k + 1) * dt
        kinematics(kin, t1, x, xdot)
        n_it = max_iter if iterate else 1
        for it in range(n_it):
            if it == 0:     # the surface of the predicted state; the axles' weights
                predict_pass(geo, edofs, prof, amp, wn, ph, kinks, mb, cb, cflag, ut, nm, u,
                             v, a, ru, xs, xds, xprev, f, surfs, d0, w0, c0, u1, v1, a1, load,
                             y, tmp, tmp2, rc, ops_d, ops_w, cnt, ds, dw, buf, buf2)
            else:
                surface(geo, edofs, prof, amp, wn, ph, kinks, u1, v1, a1, x, xdot, xprev, dt,
                        surf, ds, dw, buf, buf2)
            vehicle_step_in(veh, z, surf, nm, f, z1, work)
            if iterate:
                load_step(mb, cb, cflag, ut, nm, u, v, a, ru, d0[0], w0[0], c0[0], f, load, u1,
                          v1, a1, rc, y, tmp, tmp2, False)
            else:
                load_step(mb, cb, cflag, ut, nm, u, v, a, ru, d0[0], w0[0], c0[0], f, load, u,
                          v, a, ru, y, tmp, tmp2, True)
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
            if iterate:
                u[i] = u1[i]
                v[i] = v1[i]
                a[i] = a1[i]
            if not math.isfinite(u[i]):
                finite = False
        if iterate:
            rhs_of(mb, cb, cflag, nm, u, v, a, ru, tmp, tmp2)
        for j in range(nax):
            for c in range(nz):
                z[j, c] = z1[j, c]
            xprev[j] = x[j]
            out_x[k, j] = x[j]
            out_f[k, j] = f[j]
            out_z[k, j] = z1[j, 0]
            out_s[k, j] = z1[j, 3] if tyred(veh, j) else surf[j, 0]
            if not math.isfinite(f[j]):
                finite = False
        _record(rec_n, rec_d, rec_w, u, out_rec[k])
        if not finite:
            return k + 1, total_iter
    return n_steps, total_iter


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
    weights, vectors, small = _pass_scratch(u.shape[0], xs.shape[0], xs.shape[1])
    cflag = damped(ct)
    mb, cb = _bands(mt, ct)
    ru = vectors[8]
    rhs_of(mb, cb, cflag, nm, u, v, a, ru, vectors[5], vectors[6])
    predict_pass(geo, edofs, prof, amp, wn, ph, kinks, mb, cb, cflag, ut, nm, u, v, a, ru, xs,
                 xds, xprev, f, out, *weights, *vectors[:8], *small)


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
    cflag = damped(ct)
    mb, cb = _bands(mt, ct)
    (d0, w0, c0), (load, y, tmp, tmp2, ru, _, _, _, _), (_, _, _, _, _, buf, buf2) = \
        _pass_scratch(n, 1, xs.shape[1])
    rhs_of(mb, cb, cflag, nm, u, v, a, ru, tmp, tmp2)
    for j in range(xs.shape[0]):
        order0_weights(geo, edofs, patch, xs[j], d0[0], w0[0], c0[0], buf, buf2)
        load_step(mb, cb, cflag, ut, nm, u, v, a, ru, d0[0], w0[0], c0[0], fs[j], load, u, v,
                  a, ru, y, tmp, tmp2, j + 1 < xs.shape[0])
        for i in range(n):
            out_u[j, i] = u[i]
            out_v[j, i] = v[i]


@kernel
def _vehicle_block(veh, z, surfs, nm, fs, out_z, out_w):
    """:func:`vehicle_steps`, also filling ``out_w`` (K, n_axles) with the wheels (m)."""
    z1 = np.zeros((veh.shape[0], z.shape[1]))
    work = np.zeros(work_size(veh))
    for j in range(surfs.shape[0]):
        vehicle_advance(veh, z, surfs[j], nm, fs[j], z1, work, out_z[j], out_w[j])


@kernel
def vehicle_steps(veh, z, surfs, nm, fs, out_z):
    """
    Take ``K`` vehicle steps in place on the surfaces ``surfs`` (float[K, n_axles, 4]).

    Fills ``fs`` (float[K, n_axles]) with the contact forces (N) and ``out_z``
    (float[K, n_axles]) with the body displacements (m) of each step.  ``z`` is the state
    (:func:`~vbi_twin.core.kernels.contact.vehicle_step`: 3 columns, or 6 with the wheels).
    """
    _vehicle_block(veh, z, surfs, nm, fs, out_z, np.zeros(out_z.shape))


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
    starts as the static axle loads.  Returns ``(steps_done, exchanges)`` as
    :func:`run_steps` does, the exchanges being the blocks run.
    """
    n, nax = u.shape[0], veh.shape[0]
    weights, vectors, small = _pass_scratch(n, block, nax)
    steps = (np.zeros((block, nax)), np.zeros((block, nax)), np.zeros((block, nax, 4)),
             np.zeros((block, nax)), np.zeros((block, nax)), np.zeros((block, nax)))
    mb, cb = _bands(mt, ct)
    return block_loop(geo, edofs, prof, amp, wn, ph, kinks, mb, cb, damped(ct), ut, nm, veh,
                      kin, u, v, a, z, f_hold, k0, n_steps, block, rec_n, rec_d, rec_w, out_x,
                      out_f, out_z, out_s, out_rec, *steps, np.zeros(nax), np.zeros(nax),
                      np.zeros((nax, z.shape[1])), *weights, *vectors, *small, np.zeros(n),
                      np.zeros(n), np.zeros(work_size(veh)))
