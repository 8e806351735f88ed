"""
The wheel-road contact of one scenario of a batch, with the operators of an axle computed once.

:func:`~.contact.surface` and :func:`~.operators.scatter` locate every axle anew for each
operator they need (the displacement, slope and curvature operators under the wheel, and the
load's).  In the batched loop an axle's position at a step is known when the step's block
starts, so :func:`axle_weights` locates it once and fills the three operators;
:func:`axle_surfaces` evaluates the surface state from them on the predicted structural state
of the scenario's column, and :func:`scatter_weights` distributes the contact forces with the
order-0 weights kept for the step.  The arithmetic is that of :func:`~.contact.surface` and
:func:`~.operators.scatter`, operation for operation, so that the numbers are the same bit for
bit.

The batched loop calls these kernels on :func:`~.borrow.borrow`-ed views of its arrays.
"""

from __future__ import annotations

from vbi_twin.core.jit import kernel
from vbi_twin.core.kernels.contact import profile
from vbi_twin.core.kernels.operators import locate, operator, shape


@kernel
def axle_weights(geo, edofs, x, patch, dofs, wts, cnt, buf, buf2):
    """
    Fill the surface operators of orders 0, 1, 2 at ``x`` (m) as :func:`~.operators.operator`.

    Fills ``dofs[o]``, ``wts[o]`` (int/float[3, MAXW]) and ``cnt[o]`` (int[3]) for the
    displacement (``o = 0``), slope (1) and curvature (2) operators seen by a wheel; a point
    contact (``patch <= 0``) is located once for the three.
    """
    if patch > 0.0:
        for o in range(3):
            cnt[o] = operator(geo, edofs, x, patch, 1, o, dofs[o], wts[o], buf, buf2)
        return
    s, e, xi = locate(geo, x, 1)
    for o in range(3):
        cnt[o] = 0
    if s < 0:
        return
    for o in range(3):
        shape(xi, geo[s, 1], geo[s, 3], o, buf)
        n = 0
        for i in range(4):
            d = edofs[s, e, i]
            if d >= 0:
                dofs[o, n] = d
                wts[o, n] = 1.0 * buf[i]
                n += 1
        cnt[o] = n


@kernel(inline=True)
def _predicted(u, v, a, d, b, dt):
    """Return the explicit predictor (:func:`~.banded.predict`) of DOF ``d`` of column ``b``."""
    return (u[d, b] + dt * v[d, b] + 0.5 * dt * dt * a[d, b], v[d, b] + dt * a[d, b],
            a[d, b])


@kernel
def axle_surfaces(geo, edofs, prof, amp, wn, ph, kinks, u, v, a, b, x, xdot, xprev, dt, out,
                  dofs0, wts0, cnt0, ops_d, ops_w, cnt, ds, ws, buf, buf2):
    """
    :func:`~.contact.surface` of every axle on the predicted state of column ``b``.

    Notes
    -----
    u, v, a : float[n_free, B]
        The structural states the prediction starts from (:func:`~.banded.predict` of column
        ``b`` is taken at the DOFs the operators need).
    x, xdot, xprev, dt, out
        As :func:`~.contact.surface` (``n_axles`` entries each).
    dofs0, wts0, cnt0 : int[n_axles, MAXW], float[n_axles, MAXW], int[n_axles]
        Filled with the order-0 operator of every axle (the load's, :func:`scatter_weights`).
    ops_d, ops_w, cnt, ds, ws, buf, buf2
        Scratch: int/float[3, MAXW], int[3], int/float[MAXW], float[4] twice.

    """
    patch = prof[4]
    for j in range(x.shape[0]):
        xj = x[j]
        vj = xdot[j]
        axle_weights(geo, edofs, xj, patch, ops_d, ops_w, cnt, buf, buf2)
        w0 = 0.0
        v0 = 0.0
        acc0 = 0.0
        for i in range(cnt[0]):
            d = ops_d[0, i]
            dofs0[j, i] = d
            wts0[j, i] = ops_w[0, i]
            up, vp, ap = _predicted(u, v, a, d, b, dt)
            w0 += ops_w[0, i] * up
            v0 += ops_w[0, i] * vp
            acc0 += ops_w[0, i] * ap
        cnt0[j] = cnt[0]
        w1 = 0.0
        v1 = 0.0
        for i in range(cnt[1]):
            up, vp, ap = _predicted(u, v, a, ops_d[1, i], b, dt)
            w1 += ops_w[1, i] * up
            v1 += ops_w[1, i] * vp
        w2 = 0.0
        for i in range(cnt[2]):
            up, vp, ap = _predicted(u, v, a, ops_d[2, i], b, dt)
            w2 += ops_w[2, i] * up
        r0, r1, r2 = profile(prof, amp, wn, ph, xj)
        slope = w1 + r1
        sdd = acc0 + 2.0 * vj * v1 + vj * vj * (w2 + r2)
        xo = xprev[j]
        for k in range(kinks.shape[0]):
            xk = kinks[k, 0]
            if (xo < xk <= xj) or (xj <= xk < xo):
                jump = kinks[k, 1]
                if kinks[k, 2] > 0.0:
                    right = 0.0
                    for i in range(operator(geo, edofs, xk, 0.0, 1, 1, ds, ws, buf, buf2)):
                        right += ws[i] * _predicted(u, v, a, ds[i], b, dt)[0]
                    left = 0.0
                    for i in range(operator(geo, edofs, xk, 0.0, -1, 1, ds, ws, buf, buf2)):
                        left += ws[i] * _predicted(u, v, a, ds[i], b, dt)[0]
                    jump += right - left
                sdd += abs(vj) * jump / dt
        out[j, 0] = w0 + r0
        out[j, 1] = v0 + vj * slope
        out[j, 2] = sdd
        out[j, 3] = slope


@kernel
def scatter_weights(dofs0, wts0, cnt0, f, load, b):
    """:func:`~.operators.scatter` of the forces ``f`` (N) into column ``b`` of ``load``."""
    for j in range(f.shape[0]):
        fj = f[j]
        for i in range(cnt0[j]):
            load[dofs0[j, i], b] -= fj * wts0[j, i]
