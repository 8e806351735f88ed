"""
The Newmark step of a rigid-body vehicle, on the axle rows of the kernels' ``veh`` array.

A rigid-body vehicle (:mod:`vbi_twin.core.vehicle_models.bodies`) is a group of consecutive
axle rows of ``veh``; columns 0-7 keep their sprung-mass meaning (``M_v`` is the axle's share
of the body mass, the static body load over ``g``; ``W`` the static axle load), and the
columns from :data:`GROUP` on hold the vehicle, row ``r`` of ``n`` axles with ``nf`` free
coordinates::

    GROUP: 1 (a rigid-body row)   GROUP + 1: r   GROUP + 2: n   GROUP + 3: nf
    A_COL .. A_COL + NF_MAX: row r of the axle map A (y = A q)
    P_COL ..: column r of P, a left inverse of A (q = P y)
    M_COL ..: row r of the mass matrix M (rows r < nf)
    BEAM ..: the walking beams (:mod:`vbi_twin.core.vehicle_models.beam_kernel`)

The vehicle state stays per axle: ``z[j, 0:3]`` are the displacement, velocity and
acceleration of the body above axle ``j`` (``y = A q``), ``z[j, 3:6]`` the wheel, on the
surface.  The step recovers ``q = P y``, solves ``(a0 M + A^T (K_s + a1 C_s) A) q_1 = rhs`` by
Gaussian elimination (``nf <= NF_MAX``, at most a few dozen flops) and writes ``y_1 = A q_1``
and the contact forces back on the axle rows.  The Newmark relations are linear, so the step
in ``q`` is the step in ``y`` whenever ``A`` is invertible: a vehicle equivalent to
independent sprung masses gives the sprung-mass step up to round-off.

A walking beam's two rows add no suspension of their own: the beam, condensed onto the body
point above its pivot (``y_p = a_p q``), adds ``a_p^T k_e a_p`` and ``a_p^T load`` to the
system at its front row, as an axle's suspension (over a wheel on a tyre, or on the road) adds
``A_r^T k_e A_r`` and ``A_r^T load`` at its row.
"""

from __future__ import annotations

from vbi_twin.core.jit import kernel
from vbi_twin.core.vehicle_models import beam_kernel
from vbi_twin.core.vehicle_models.beam_kernel import AP_COL, BEAM

#: First column of the rigid-body part of ``veh``.
GROUP = 8
#: Largest number of free coordinates of one vehicle.
NF_MAX = 6
A_COL = GROUP + 4
P_COL = A_COL + NF_MAX
M_COL = P_COL + NF_MAX
assert BEAM == M_COL + NF_MAX
#: Columns of ``veh`` with rigid-body vehicles.
WIDE_COLUMNS = AP_COL + NF_MAX


@kernel
def work_size(veh):
    """
    Return the scratch entries :func:`group_step` needs for the rigid-body vehicles of ``veh``.

    The largest vehicle's (0 without one): per vehicle of ``n`` axle rows and ``nf`` free
    coordinates ``6 nf + nf (nf + 1) + 5 n``.
    """
    size = 0
    if veh.shape[1] > GROUP:
        for j in range(veh.shape[0]):
            if veh[j, GROUP] > 0.0 and veh[j, GROUP + 1] == 0.0:
                n = int(veh[j, GROUP + 2])
                nf = int(veh[j, GROUP + 3])
                size = max(size, 6 * nf + nf * (nf + 1) + 5 * n)
    return size


@kernel
def group_step(veh, z, surf, nm, f, z_out, j0, work):
    """
    Advance the rigid-body vehicle whose first axle row is ``j0`` one Newmark step.

    Arguments as :func:`vbi_twin.core.kernels.contact.vehicle_step`; rows ``j0`` to
    ``j0 + n - 1`` of ``f`` and ``z_out`` are filled (module docstring).  Axles on a tyre
    (``k_t > 0``) have their wheel as a degree of freedom with unilateral contact, condensed
    onto the bodies (:func:`_wheel_terms`); the contact set is found by trying the wheels'
    contact states until they agree with their tyre forces.  ``work`` is scratch of at least
    :func:`work_size` entries, allocated once by the caller for its steps
    (:func:`~vbi_twin.core.kernels.contact.vehicle_step_in` passes ``borrow``-ed views, on
    which the calls and views of the step update no reference counts).
    """
    a0, a1, a2, a3, a4, a5, dt, gam = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5], nm[6], nm[7]
    n = int(veh[j0, GROUP + 2])
    nf = int(veh[j0, GROUP + 3])
    has_tyres = veh.shape[1] > 6
    # q, q1 (3, nf), the augmented matrix (nf, nf + 1), per axle the velocity history, the
    # contact state, the condensed stiffness and load, y1
    o = 6 * nf + nf * (nf + 1)
    if work.shape[0] < o + 5 * n:
        raise ValueError('group_step: the scratch is shorter than work_size(veh)')
    q = work[:3 * nf].reshape((3, nf))
    q1 = work[3 * nf:6 * nf].reshape((3, nf))
    mat = work[6 * nf:o].reshape((nf, nf + 1))
    qy = work[o:o + n]
    on = work[o + n:o + 2 * n]
    ke = work[o + 2 * n:o + 3 * n]
    load = work[o + 3 * n:o + 4 * n]
    y1 = work[o + 4 * n:o + 5 * n]
    for i in range(3 * nf):     # the sums start from zero
        work[i] = 0.0
    for r in range(n):
        qy[r] = 0.0
    for r in range(n):
        on[r] = 1.0
    for r in range(n):
        for i in range(nf):
            p = veh[j0 + r, P_COL + i]
            for c in range(3):
                q[c, i] += p * z[j0 + r, c]
    beams = veh.shape[1] > BEAM
    for r in range(n):
        col = A_COL
        if beams and veh[j0 + r, BEAM] > 0.0:
            if veh[j0 + r, BEAM + 1] > 0.0:
                continue
            col = AP_COL
            if veh[j0 + r, 6] > 0.0 and z.shape[1] < 6:
                raise ValueError('an axle on a tyre needs the wheel state: z of 6 columns')
        for k in range(nf):
            qy[r] += veh[j0 + r, col + k] * (a1 * q[0, k] + a4 * q[1, k] + a5 * q[2, k])
    for _ in range(2 * n + 2):
        for i in range(nf):
            for k in range(nf):
                m = veh[j0 + i, M_COL + k]
                mat[i, k] = a0 * m
            mat[i, nf] = 0.0
            for k in range(nf):
                mat[i, nf] += veh[j0 + i, M_COL + k] * (a0 * q[0, k] + a2 * q[1, k]
                                                        + a3 * q[2, k])
        for r in range(n):
            jr = j0 + r
            col = A_COL
            if beams and veh[jr, BEAM] > 0.0:
                if veh[jr, BEAM + 1] > 0.0:
                    continue
                col = AP_COL
                ke[r], load[r] = beam_kernel.terms(veh, z, surf, nm, jr, qy[r], on[r],
                                                   on[r + 1])
            elif has_tyres and veh[jr, 6] > 0.0:
                ke[r], load[r] = _wheel_terms(veh, z, surf, nm, jr, qy[r], on[r])
            else:
                ke[r] = veh[jr, 2] + a1 * veh[jr, 3]
                load[r] = (veh[jr, 2] * surf[jr, 0] + veh[jr, 3] * surf[jr, 1]
                           + veh[jr, 3] * qy[r])
            for i in range(nf):
                ai = veh[jr, col + i]
                mat[i, nf] += ai * load[r]
                for k in range(nf):
                    mat[i, k] += ai * ke[r] * veh[jr, col + k]
        _solve(mat, nf, q1)
        changed = False
        for r in range(n):
            jr = j0 + r
            if beams and veh[jr, BEAM] > 0.0:
                if veh[jr, BEAM + 1] == 0.0 and veh[jr, 6] > 0.0:
                    changed = _beam_contact(veh, z, surf, nm, jr, qy[r], on, r, q1, nf) \
                        or changed
                continue
            y1[r] = 0.0
            for k in range(nf):
                y1[r] += veh[jr, A_COL + k] * q1[0, k]
            if has_tyres and veh[jr, 6] > 0.0:
                ft = _tyre_force(veh, z, surf, nm, jr, qy[r], on[r], y1[r])
                if (on[r] > 0.0 and ft < 0.0) or (on[r] == 0.0 and ft > 0.0):
                    on[r] = 1.0 - on[r]
                    changed = True
        if not changed:
            break
    for i in range(nf):
        q1[2, i] = a0 * (q1[0, i] - q[0, i]) - a2 * q[1, i] - a3 * q[2, i]
        q1[1, i] = q[1, i] + dt * ((1.0 - gam) * q[2, i] + gam * q1[2, i])
    wide = z_out.shape[1] >= 6
    for r in range(n):
        jr = j0 + r
        for c in range(3):
            y = 0.0
            for k in range(nf):
                y += veh[jr, A_COL + k] * q1[c, k]
            z_out[jr, c] = y
        if beams and veh[jr, BEAM] > 0.0:
            if veh[jr, BEAM + 1] == 0.0:
                yp = 0.0
                ypd = 0.0
                for k in range(nf):
                    yp += veh[jr, AP_COL + k] * q1[0, k]
                    ypd += veh[jr, AP_COL + k] * q1[1, k]
                beam_kernel.finish(veh, z, surf, nm, f, z_out, jr, qy[r], on[r], on[r + 1],
                                   yp, ypd)
            continue
        if has_tyres and veh[jr, 6] > 0.0:
            if not wide or z.shape[1] < 6:
                raise ValueError('an axle on a tyre needs the wheel state: z of 6 columns')
            ft = _tyre_force(veh, z, surf, nm, jr, qy[r], on[r], z_out[jr, 0])
            w1 = _wheel(veh, z, surf, nm, jr, qy[r], on[r], z_out[jr, 0])
            acc = a0 * (w1 - z[jr, 3]) - a2 * z[jr, 4] - a3 * z[jr, 5]
            z_out[jr, 4] = z[jr, 4] + dt * ((1.0 - gam) * z[jr, 5] + gam * acc)
            z_out[jr, 3] = w1
            z_out[jr, 5] = acc
            f[jr] = ft if on[r] > 0.0 else 0.0
            continue
        f[jr] = (veh[jr, 5] + veh[jr, 1] * surf[jr, 2]
                 + veh[jr, 2] * (surf[jr, 0] - z_out[jr, 0])
                 + veh[jr, 3] * (surf[jr, 1] - z_out[jr, 1]))
        if wide:
            z_out[jr, 3] = surf[jr, 0]
            z_out[jr, 4] = surf[jr, 1]
            z_out[jr, 5] = surf[jr, 2]


@kernel
def _beam_contact(veh, z, surf, nm, jr, qyp, on, r, q1, nf):
    """Switch the contact states ``on[r], on[r + 1]`` of a beam's tyres that disagree."""
    yp = 0.0
    for k in range(nf):
        yp += veh[jr, AP_COL + k] * q1[0, k]
    u1, u2 = beam_kernel.tyred_points(veh, z, surf, nm, jr, qyp, on[r], on[r + 1], yp)
    changed = False
    for i in range(2):
        ft = beam_kernel.tyre_force(veh, z, surf, nm, jr + i, u1 if i == 0 else u2)
        if (on[r + i] > 0.0 and ft < 0.0) or (on[r + i] == 0.0 and ft > 0.0):
            on[r + i] = 1.0 - on[r + i]
            changed = True
    return changed


@kernel
def _solve(mat, nf, q1):
    """Solve the augmented ``mat`` (nf, nf + 1) (symmetric positive definite) into q1[0]."""
    for i in range(nf):
        piv = mat[i, i]
        for r in range(i + 1, nf):
            fac = mat[r, i] / piv
            if fac != 0.0:
                for c in range(i, nf + 1):
                    mat[r, c] -= fac * mat[i, c]
    for i in range(nf - 1, -1, -1):
        acc = mat[i, nf]
        for k in range(i + 1, nf):
            acc -= mat[i, k] * q1[0, k]
        q1[0, i] = acc / mat[i, i]


@kernel
def _wheel_parts(veh, z, surf, nm, jr, qy, on):
    """
    Wheel ``jr`` at the new time as ``w_1 = (k_ve y_1 + E) / D`` and its tyre law.

    Returns ``(k_ve, D, E, g, k_te)``: with the Newmark relations the wheel's equation
    ``m_w w'' + k_v (w - y) + c_v (w' - y') = f_t - W`` and, in contact (``on``), the tyre force
    ``f_t = g - k_te w_1`` give ``D w_1 = k_ve y_1 + E``; ``qy`` is the body velocity history
    ``a1 y + a4 y' + a5 y''`` above the axle.
    """
    a0, a1, a2, a3, a4, a5 = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5]
    mw = veh[jr, 1]
    kv = veh[jr, 2]
    cv = veh[jr, 3]
    pw = a0 * z[jr, 3] + a2 * z[jr, 4] + a3 * z[jr, 5]
    qw = a1 * z[jr, 3] + a4 * z[jr, 4] + a5 * z[jr, 5]
    kve = kv + a1 * cv
    kte = veh[jr, 6] + a1 * veh[jr, 7]
    g = veh[jr, 6] * surf[jr, 0] + veh[jr, 7] * (surf[jr, 1] + qw) + veh[jr, 5]
    d = mw * a0 + kve + on * kte
    e = mw * pw - cv * (qy - qw) - veh[jr, 5] + on * g
    return kve, d, e, g, kte


@kernel
def _wheel_terms(veh, z, surf, nm, jr, qy, on):
    """Condensed stiffness and load of a wheel on a tyre on the body point ``y_1`` above it."""
    kve, d, e, g, kte = _wheel_parts(veh, z, surf, nm, jr, qy, on)
    qw = nm[1] * z[jr, 3] + nm[4] * z[jr, 4] + nm[5] * z[jr, 5]
    # suspension force on the body: k_ve (w_1 - y_1) + c_v (qy - qw), w_1 from the wheel
    return kve * (1.0 - kve / d), kve * e / d + veh[jr, 3] * (qy - qw)


@kernel
def _wheel(veh, z, surf, nm, jr, qy, on, y1):
    """Return the wheel displacement at the new time under the body point ``y1``."""
    kve, d, e, g, kte = _wheel_parts(veh, z, surf, nm, jr, qy, on)
    return (kve * y1 + e) / d


@kernel
def _tyre_force(veh, z, surf, nm, jr, qy, on, y1):
    """Return the tyre law ``g - k_te w_1`` at the wheel position of contact state ``on``."""
    kve, d, e, g, kte = _wheel_parts(veh, z, surf, nm, jr, qy, on)
    return g - kte * (kve * y1 + e) / d
