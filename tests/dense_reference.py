"""
A dense reference for the coupled tests: the Yang et al. (2004) beam and a vehicle on springs.

The beam (25 m, 10 cubic Hermite elements, consistent mass, pinned ends) and a vehicle in its
own coordinates ``q`` are one linear system in (beam DOFs, ``q``) whose stiffness changes with
the axle positions.  Each axle ``i`` is a spring ``k_i`` between the beam under it (the
Hermite row ``r_i`` at ``x = V t - offset_i``, zero off the beam) and the vehicle point
``e_i . q``: its force (N, compression +) is ``W_i + k_i (r_i . d - e_i . q)`` with ``W_i``
the static load, which the beam carries as the load ``-W_i r_i``.  The system is integrated
with the average-acceleration Newmark rule (``gamma = 1/2``, ``beta = 1/4``), dense matrices
and ``numpy.linalg.solve``: written apart from the twin's kernels, as a reference for them.
"""

from __future__ import annotations

import numpy as np

#: Beam: span (m), elements, bending stiffness EI (N m^2), mass per length (kg/m).
L, NE, EI, RHO_A = 25.0, 10, 27.5e9 * 0.12, 2400.0 * 2.0


def yang_beam():
    """Dense stiffness and mass of the pinned beam (free DOFs) and the free DOF indices."""
    le = L / NE
    k = EI / le ** 3 * np.array([[12, 6 * le, -12, 6 * le],
                                 [6 * le, 4 * le ** 2, -6 * le, 2 * le ** 2],
                                 [-12, -6 * le, 12, -6 * le],
                                 [6 * le, 2 * le ** 2, -6 * le, 4 * le ** 2]])
    m = RHO_A * le / 420 * np.array([[156, 22 * le, 54, -13 * le],
                                     [22 * le, 4 * le ** 2, 13 * le, -3 * le ** 2],
                                     [54, 13 * le, 156, -22 * le],
                                     [-13 * le, -3 * le ** 2, -22 * le, 4 * le ** 2]])
    n = 2 * (NE + 1)
    kk, mm = np.zeros((n, n)), np.zeros((n, n))
    for e in range(NE):
        s = slice(2 * e, 2 * e + 4)
        kk[s, s] += k
        mm[s, s] += m
    free = [i for i in range(n) if i not in (0, 2 * NE)]
    return kk[np.ix_(free, free)], mm[np.ix_(free, free)], free


def beam_row(x, free):
    """Hermite interpolation row of the beam's deflection at ``x`` (zero off the beam)."""
    row = np.zeros(2 * (NE + 1))
    if 0.0 <= x <= L:
        le = L / NE
        e = min(int(x / le), NE - 1)
        s = (x - e * le) / le
        row[2 * e:2 * e + 4] = [1 - 3 * s ** 2 + 2 * s ** 3, le * (s - 2 * s ** 2 + s ** 3),
                                3 * s ** 2 - 2 * s ** 3, le * (s ** 3 - s ** 2)]
    return row[free]


def monolithic(m_v, k_v, points, springs, offsets, loads, speed, dt, steps):
    """
    Midspan deflection (m) and axle forces (N) of the coupled system at steps 0..``steps``.

    Parameters
    ----------
    m_v, k_v : ndarray (n_q, n_q)
        Mass and stiffness of the vehicle in its coordinates, without the axles' springs.
    points : ndarray (n_axles, n_q)
        Row ``e_i`` of each axle: the vehicle point on its spring (m per unit of ``q``).
    springs, offsets, loads : sequence (n_axles,)
        Spring stiffness (N/m), offset behind the front axle (m) and static load (N) per axle.
    speed, dt : float
        Vehicle speed (m/s; the front axle at x = 0 at t = 0) and time step (s).
    steps : int
        Steps to take.

    """
    kb, mb, free = yang_beam()
    points = np.asarray(points, dtype=float)
    loads = np.asarray(loads, dtype=float)
    nb, nq = kb.shape[0], m_v.shape[0]
    n = nb + nq
    mass = np.zeros((n, n))
    mass[:nb, :nb], mass[nb:, nb:] = mb, m_v

    def system(t):
        k = np.zeros((n, n))
        f = np.zeros(n)
        k[:nb, :nb] = kb
        k[nb:, nb:] = k_v
        for i, off in enumerate(offsets):
            r = beam_row(speed * t - off, free)
            e = np.concatenate([r, -points[i]])
            k += springs[i] * np.outer(e, e)
            f[:nb] -= r * loads[i]
        return k, f

    d, v = np.zeros(n), np.zeros(n)
    k0, f0 = system(0.0)
    a = np.linalg.solve(mass, f0 - k0 @ d)
    mid = free.index(2 * (NE // 2))             # w of the midspan node
    w, forces = [0.0], [loads.copy()]
    c0, c1 = 4.0 / dt ** 2, 4.0 / dt
    for step in range(1, steps + 1):
        t = step * dt
        k, f = system(t)
        d1 = np.linalg.solve(k + c0 * mass, f + mass @ (c0 * d + c1 * v + a))
        a1 = c0 * (d1 - d) - c1 * v - a
        v, d, a = v + dt / 2 * (a + a1), d1, a1
        w.append(d[mid])
        forces.append(np.array([loads[i] + springs[i] * (beam_row(speed * t - off, free)
                                                         @ d[:nb] - points[i] @ d[nb:])
                                for i, off in enumerate(offsets)]))
    return np.array(w), np.array(forces)
