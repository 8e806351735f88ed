"""
The walking beams in the group step: a beam condensed onto the body point above its pivot.

Layout of a beam's two axle rows ``j1``, ``j2 = j1 + 1`` of the kernels' ``veh`` (columns
from :data:`BEAM`)::

    BEAM: 1 (an axle on a beam)   BEAM + 1: 0 (front axle) or 1 (rear)   BEAM + 2: d_i = x_i - x_p
    front row only: BEAM + 3: k_g   BEAM + 4: c_g   BEAM + 5 .. 7: M_B (zz, z phi, phi phi)
                    AP_COL .. AP_COL + NF_MAX: the body map at the pivot (y_p = a_p q)

The state of a beam axle's wheel (``z[j, 3:6]``) is the beam point ``u_i = z_B + phi d_i``; the
beam's coordinates follow from the two rows: ``phi = (u_2 - u_1) / (d_2 - d_1)``,
``z_B = (u_1 d_2 - u_2 d_1) / (d_2 - d_1)``.

No-jump wheels: ``u_i = s_i``, so the beam moves with the road and the group suspension acts as
an axle's on the imposed pivot motion ``z_B``; the contact forces follow from the beam's
equations ``sum_i (1, d_i) (f_i - W_i) = M_B b'' + (F_g, 0)``, ``F_g = k_g (z_B - y_p) + c_g
(z_B' - y_p')`` the group suspension's force on the body.

Tyres: with the Newmark relations and a contact state assumed, the beam's equations
``M_B b'' + (F_g, 0) = sum_i (1, d_i) (f_t,i - W_i)`` (the tyre force
``f_t,i = k_t (s_i - u_i) + c_t (s_i' - u_i') + W_i`` in contact, 0 off it) are
``D b_1 = E + (k_ge y_p1, 0)``, ``k_ge = k_g + a1 c_g``, so that ``F_g`` is affine in ``y_p1``:
``F_g = load - k_e y_p1`` with ``k_e = k_ge (1 - k_ge (D^-1)_00)``.
"""

from __future__ import annotations

from vbi_twin.core.jit import kernel

#: First column of the walking-beam part of ``veh`` (after the rigid-body columns).
BEAM = 30
#: First column of the body map at the pivot (front rows of a beam).
AP_COL = BEAM + 8


@kernel
def imposed(veh, src, j1, c0, c):
    """Return ``(z_B, phi)`` of component ``c`` from the beam points in ``src[j, c0 + c]``."""
    d1 = veh[j1, BEAM + 2]
    d2 = veh[j1 + 1, BEAM + 2]
    u1 = src[j1, c0 + c]
    u2 = src[j1 + 1, c0 + c]
    return (u1 * d2 - u2 * d1) / (d2 - d1), (u2 - u1) / (d2 - d1)


@kernel
def tyred_parts(veh, z, surf, nm, j1, qyp, on1, on2):
    """
    Return the beam's Newmark system ``D b_1 = E + (k_ge y_p1, 0)`` in a contact state.

    ``on1, on2`` are the tyres' contact states.  Returns ``(D00, D01, D11, E0, E1, k_ge, qB)``
    with ``qB = a1 z_B + a4 z_B' + a5 z_B''``
    (module docstring); ``qyp`` is the same history of the body point above the pivot.
    """
    a0, a1, a2, a3, a4, a5 = nm[0], nm[1], nm[2], nm[3], nm[4], nm[5]
    zb, ph = imposed(veh, z, j1, 3, 0)
    vb, vp = imposed(veh, z, j1, 3, 1)
    ab, ap = imposed(veh, z, j1, 3, 2)
    pb = a0 * zb + a2 * vb + a3 * ab
    pp = a0 * ph + a2 * vp + a3 * ap
    qb = a1 * zb + a4 * vb + a5 * ab
    mzz, mzp, mpp = veh[j1, BEAM + 5], veh[j1, BEAM + 6], veh[j1, BEAM + 7]
    kg, cg = veh[j1, BEAM + 3], veh[j1, BEAM + 4]
    kge = kg + a1 * cg
    d00 = a0 * mzz + kge
    d01 = a0 * mzp
    d11 = a0 * mpp
    e0 = mzz * pb + mzp * pp + cg * (qb - qyp)
    e1 = mzp * pb + mpp * pp
    for r in range(2):
        j = j1 + r
        on = on1 if r == 0 else on2
        d = veh[j, BEAM + 2]
        if on > 0.0:
            kte = veh[j, 6] + a1 * veh[j, 7]
            qw = a1 * z[j, 3] + a4 * z[j, 4] + a5 * z[j, 5]
            g = veh[j, 6] * surf[j, 0] + veh[j, 7] * (surf[j, 1] + qw)
            d00 += kte
            d01 += kte * d
            d11 += kte * d * d
            e0 += g
            e1 += g * d
        else:
            e0 -= veh[j, 5]
            e1 -= veh[j, 5] * d
    return d00, d01, d11, e0, e1, kge, qb


@kernel
def terms(veh, z, surf, nm, j1, qyp, on1, on2):
    """Return the condensed stiffness and load of the beam on the body point above its pivot."""
    a1 = nm[1]
    kg, cg = veh[j1, BEAM + 3], veh[j1, BEAM + 4]
    if veh[j1, 6] > 0.0:
        d00, d01, d11, e0, e1, kge, qb = tyred_parts(veh, z, surf, nm, j1, qyp, on1, on2)
        det = d00 * d11 - d01 * d01
        h = d11 / det
        ee = (d11 * e0 - d01 * e1) / det
        return kge * (1.0 - h * kge), kge * ee + cg * (qyp - qb)
    zb, _ = imposed(veh, surf, j1, 0, 0)
    vb, _ = imposed(veh, surf, j1, 0, 1)
    return kg + a1 * cg, kg * zb + cg * vb + cg * qyp


@kernel
def tyred_points(veh, z, surf, nm, j1, qyp, on1, on2, yp1):
    """Return the beam points ``(u_1, u_2)`` at the new time under the body point ``yp1``."""
    d00, d01, d11, e0, e1, kge, qb = tyred_parts(veh, z, surf, nm, j1, qyp, on1, on2)
    det = d00 * d11 - d01 * d01
    r0 = e0 + kge * yp1
    zb = (d11 * r0 - d01 * e1) / det
    ph = (d00 * e1 - d01 * r0) / det
    return zb + ph * veh[j1, BEAM + 2], zb + ph * veh[j1 + 1, BEAM + 2]


@kernel
def tyre_force(veh, z, surf, nm, j, u1):
    """Return the tyre law ``k_t (s - u) + c_t (s' - u') + W`` of row ``j`` at ``u1``."""
    a1, a4, a5 = nm[1], nm[4], nm[5]
    qw = a1 * z[j, 3] + a4 * z[j, 4] + a5 * z[j, 5]
    return (veh[j, 6] * (surf[j, 0] - u1) + veh[j, 7] * (surf[j, 1] + qw - a1 * u1)
            + veh[j, 5])


@kernel
def finish(veh, z, surf, nm, f, z_out, j1, qyp, on1, on2, yp, ypd):
    """
    Write the wheel states and contact forces of the beam at rows ``j1``, ``j1 + 1``.

    ``yp``, ``ypd``: displacement and velocity of the body point above the pivot at the new
    time; ``on1``, ``on2``: the contact states found (tyres).
    """
    a0, a2, a3, dt, gam = nm[0], nm[2], nm[3], nm[6], nm[7]
    if veh[j1, 6] > 0.0:
        u1, u2 = tyred_points(veh, z, surf, nm, j1, qyp, on1, on2, yp)
        for r in range(2):
            j = j1 + r
            u = u1 if r == 0 else u2
            on = on1 if r == 0 else on2
            ft = tyre_force(veh, z, surf, nm, j, u)
            acc = a0 * (u - z[j, 3]) - a2 * z[j, 4] - a3 * z[j, 5]
            z_out[j, 4] = z[j, 4] + dt * ((1.0 - gam) * z[j, 5] + gam * acc)
            z_out[j, 3] = u
            z_out[j, 5] = acc
            f[j] = ft if on > 0.0 else 0.0
        return
    zb, _ = imposed(veh, surf, j1, 0, 0)
    vb, _ = imposed(veh, surf, j1, 0, 1)
    ab, pa = imposed(veh, surf, j1, 0, 2)
    fg = veh[j1, BEAM + 3] * (zb - yp) + veh[j1, BEAM + 4] * (vb - ypd)
    r0 = veh[j1, BEAM + 5] * ab + veh[j1, BEAM + 6] * pa + fg
    r1 = veh[j1, BEAM + 6] * ab + veh[j1, BEAM + 7] * pa
    d1 = veh[j1, BEAM + 2]
    d2 = veh[j1 + 1, BEAM + 2]
    f[j1] = veh[j1, 5] + (r0 * d2 - r1) / (d2 - d1)
    f[j1 + 1] = veh[j1 + 1, 5] + (r1 - r0 * d1) / (d2 - d1)
    if z_out.shape[1] >= 6:
        for r in range(2):
            for c in range(3):
                z_out[j1 + r, 3 + c] = surf[j1 + r, c]
