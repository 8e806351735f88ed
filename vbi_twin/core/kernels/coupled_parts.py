"""
The parts of the coupled loops on one structural state, with each axle located once per step.

:func:`~.contact.surface` and :func:`~.operators.scatter` locate every axle anew for each
operator they need (the displacement, slope and curvature operators under the wheel, and the
load's).  Within a block the axles' positions are known when it starts, so
:func:`predict_pass` fills the three operators of each axle and step once
(:func:`~.batched_contact.axle_surfaces`), takes the explicit predictor only at the DOFs they
read, and keeps the order-0 weights for the loads of the block (:func:`load_step`).  The
structure steps with :func:`~.newmark_rows.solve_update`, two independent steps (a block's
prediction and its structural step) with :func:`~.newmark_rows.solve_update_pair`
(:func:`load_step_pair`), and the right-hand side of a state (:func:`~.newmark_rows.rhs_of`)
is summed once for the steps that start from it.  The
arithmetic is that of :func:`~.contact.surface`, :func:`~.operators.scatter` and
:func:`~.banded.structure_step` operation for operation, so the numbers are the same bit for
bit.

The kernels work on :func:`~.borrow.borrow`-ed views of their arguments (no reference counts
in the calls of every step) and on scratch their callers allocate once per run.
"""

from __future__ import annotations

from vbi_twin.core.jit import kernel

from vbi_twin.core.kernels.batched_contact import axle_surfaces, scatter_weights
from vbi_twin.core.kernels.borrow import borrow
from vbi_twin.core.kernels.newmark_rows import rhs_of, solve_update, solve_update_pair
from vbi_twin.core.kernels.operators import operator


@kernel
def order0_weights(geo, edofs, patch, x, d0, w0, c0, buf, buf2):
    """Fill the load operators (order 0, :func:`~.operators.scatter`) of the axles at ``x``."""
    for j in range(x.shape[0]):
        c0[j] = operator(geo, edofs, x[j], patch, 1, 0, d0[j], w0[j], buf, buf2)


@kernel
def load_step(mb, cb, cflag, ut, nm, u, v, a, rin, d0, w0, c0, f, load, uo, vo, ao, rout, y,
              tmp, tmp2, carry):
    """
    One structural step from ``(u, v, a)`` to ``(uo, vo, ao)`` with the forces ``f`` (N).

    The load is scattered with the order-0 weights ``d0``, ``w0``, ``c0`` of the axles
    (:func:`~.batched_contact.scatter_weights`) into ``load`` (all zero, and zero again on
    return).  ``mb``, ``cb`` are ``M`` and ``C`` by diagonals and ``rin`` the right-hand side
    without load of ``(u, v, a)`` (:func:`~.newmark_rows.rhs_of`); with ``carry`` that of
    the new state is summed into ``rout`` (which may be ``rin``).  The outputs may be the
    inputs (a step in place).
    """
    d0, w0, c0, f, load = borrow(d0), borrow(w0), borrow(c0), borrow(f), borrow(load)
    n = u.shape[0]
    scatter_weights(d0, w0, c0, f, load.reshape((n, 1)), 0)
    solve_update(ut, nm, u, v, a, rin, load, uo, vo, ao, y)
    for j in range(c0.shape[0]):
        for i in range(c0[j]):
            load[d0[j, i]] = 0.0
    if carry:
        rhs_of(mb, cb, cflag, nm, uo, vo, ao, rout, tmp, tmp2)


@kernel
def load_step_pair(mb, cb, cflag, ut, nm, d0, w0, c0, tmp, tmp2, u, v, a, rin, f, load, uo, vo,
                   ao, rout, y, carry, u2, v2, a2, rin2, f2, load2, uo2, vo2, ao2, rout2, y2,
                   carry2):
    """
    Two :func:`load_step` with the same axle weights at once, the same numbers.

    The first from ``(u, v, a)`` with the forces ``f``, the second from ``(u2, v2, a2)`` with
    ``f2``, each with its own ``load``, ``y`` and ``carry`` and the arguments of
    :func:`load_step`; the substitutions of the two run interleaved
    (:func:`~.newmark_rows.solve_update_pair`, which says which arrays may be shared).
    ``tmp``, ``tmp2`` are scratch of ``n_free`` entries.
    """
    d0, w0, c0, f, load = borrow(d0), borrow(w0), borrow(c0), borrow(f), borrow(load)
    f2, load2 = borrow(f2), borrow(load2)
    n = u.shape[0]
    scatter_weights(d0, w0, c0, f, load.reshape((n, 1)), 0)
    scatter_weights(d0, w0, c0, f2, load2.reshape((n, 1)), 0)
    solve_update_pair(ut, nm, u, v, a, rin, load, uo, vo, ao, y, u2, v2, a2, rin2, load2, uo2,
                      vo2, ao2, y2)
    for j in range(c0.shape[0]):
        for i in range(c0[j]):
            load[d0[j, i]] = 0.0
            load2[d0[j, i]] = 0.0
    if carry:
        rhs_of(mb, cb, cflag, nm, uo, vo, ao, rout, tmp, tmp2)
    if carry2:
        rhs_of(mb, cb, cflag, nm, uo2, vo2, ao2, rout2, tmp, tmp2)


@kernel
def predict_pass(geo, edofs, prof, amp, wn, ph, kinks, mb, cb, cflag, ut, nm, u, v, a, ru, xs,
                 xds, xprev, f, out, d0, w0, c0, uc, vc, ac, load, y, tmp, tmp2, rc, ops_d, ops_w,
                 cnt, ds, dw, buf, buf2):
    """
    Surface states under the axles for the ``K`` steps after ``(u, v, a)``, forces held.

    :func:`~.coupled_loops.predict_surfaces` (arguments up to ``out``), also filling the
    order-0 weights of the axles at every step of the block: ``d0``, ``w0``
    (int/float[K, n_axles, MAXW]) and ``c0`` (int[K, n_axles]).  ``ru`` is the right-hand
    side without load of ``(u, v, a)`` (:func:`~.newmark_rows.rhs_of`), ``mb``, ``cb``
    the bands of ``M`` and ``C`` by diagonals.  ``uc``, ``vc``,
    ``ac``, ``y``, ``tmp``, ``tmp2``, ``rc`` are scratch of ``n_free`` entries, ``load`` too
    (all zero);
    ``ops_d``, ``ops_w``, ``cnt``, ``ds``, ``dw``, ``buf``, ``buf2`` the scratch of
    :func:`~.batched_contact.axle_surfaces`.  ``(u, v, a)`` are not changed.
    """
    geo, edofs, prof, amp, wn, ph = (borrow(geo), borrow(edofs), borrow(prof), borrow(amp),
                                     borrow(wn), borrow(ph))
    kinks, u, v, a, xs, xds = (borrow(kinks), borrow(u), borrow(v), borrow(a), borrow(xs),
                               borrow(xds))
    xprev, f, out, d0, w0, c0 = (borrow(xprev), borrow(f), borrow(out), borrow(d0),
                                 borrow(w0), borrow(c0))
    uc, vc, ac = borrow(uc), borrow(vc), borrow(ac)
    ops_d, ops_w, cnt, ds, dw = (borrow(ops_d), borrow(ops_w), borrow(cnt), borrow(ds),
                                 borrow(dw))
    buf, buf2 = borrow(buf), borrow(buf2)
    n = u.shape[0]
    dt = nm[6]
    m = xs.shape[0]
    su, sv, sa, rs = u, v, a, ru
    for j in range(m):
        xp = xprev if j == 0 else xs[j - 1]
        axle_surfaces(geo, edofs, prof, amp, wn, ph, kinks, su.reshape((n, 1)),
                      sv.reshape((n, 1)), sa.reshape((n, 1)), 0, xs[j], xds[j], xp, dt, out[j],
                      d0[j], w0[j], c0[j], ops_d, ops_w, cnt, ds, dw, buf, buf2)
        if j + 1 < m:
            load_step(mb, cb, cflag, ut, nm, su, sv, sa, rs, d0[j], w0[j], c0[j], f, load, uc,
                      vc, ac, rc, y, tmp, tmp2, j + 2 < m)
            su, sv, sa, rs = uc, vc, ac, rc
