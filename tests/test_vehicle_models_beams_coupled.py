"""
A walking-beam truck on tyres on the Yang et al. (2004) beam: the monolithic coupled solution.

The beam of ``tests/test_vehicle_models_monolithic.py`` and the truck of
``tests/test_vehicle_models_beams.py`` (one body on a steer axle and a walking beam, every
wheel on a tyre, undamped) as one dense linear system in (beam DOFs, ``z, theta, w_0, z_B,
phi``) whose stiffness changes with the axle positions, integrated with the average-
acceleration rule, against the twin's iterated, staggered and block couplings
(``solver.newmark_gamma: 0.5``).
"""

import dataclasses

import numpy as np

from vbi_twin.core.simulate import simulate
from vbi_twin.core.validation import yang_config

from tests.test_vehicle_models_beams import _dense, _lever_loads, _truck, KT, X0, X1, X2
from tests.test_vehicle_models_monolithic import _beam, _row

V = 10.0


def _monolithic(dt, steps):
    """Midspan deflection (m) and contact forces (N) of the coupled system, steps 0..n."""
    kb, mb, free = _beam()
    m_v, _, k_v, b = _dense(True, damped=False)
    loads = _lever_loads()
    offsets = (X0, X1, X2)
    nb, nq = kb.shape[0], m_v.shape[0]
    n = nb + nq
    mass = np.zeros((n, n))
    mass[:nb, :nb], mass[nb:, nb:] = mb, m_v

    def system(t):
        k = np.zeros((n, n))
        f = np.zeros(n)
        k[:nb, :nb] = kb
        k[nb:, nb:] = k_v
        for i, off in enumerate(offsets):       # tyre i between the road and its wheel point
            r = _row(V * t - off, free)
            e = np.concatenate([-r, b[i]])
            k += KT[i] * np.outer(e, e)
            f[:nb] -= r * loads[i]
        return k, f

    d, v = np.zeros(n), np.zeros(n)
    k0, f0 = system(0.0)
    a = np.linalg.solve(mass, f0 - k0 @ d)
    mid = free.index(2 * (10 // 2))
    w, forces = [0.0], [loads.copy()]
    c0, c1 = 4.0 / dt ** 2, 4.0 / dt
    for step in range(1, steps + 1):
        t = step * dt
        k, f = system(t)
        d1 = np.linalg.solve(k + c0 * mass, f + mass @ (c0 * d + c1 * v + a))
        a1 = c0 * (d1 - d) - c1 * v - a
        v, d, a = v + dt / 2 * (a + a1), d1, a1
        w.append(d[mid])
        forces.append(np.array([loads[i] + KT[i] * (_row(V * t - off, free) @ d[:nb]
                                                    - b[i] @ d[nb:])
                                for i, off in enumerate(offsets)]))
    return np.array(w), np.array(forces)


#: (coupling, solver keys, bound on the relative error of midspan and contact forces)
COUPLINGS = [('iterated', {}, 1e-9), ('staggered', {}, 3e-6), ('block', {'block_steps': 20}, 3e-4)]


def test_walking_beam_truck_against_the_monolithic_solution():
    veh = dataclasses.replace(_truck(tyres=True, damped=False), speed=V, start_gap=0.0)
    ref, errors = None, {}
    for coupling, keys, bound in COUPLINGS:
        cfg = yang_config('sprung_mass', coupling=coupling, free_vibration=0.5)
        cfg = dataclasses.replace(cfg, vehicles=(veh,), solver=dataclasses.replace(
            cfg.solver, newmark_gamma=0.5, **keys))
        res = simulate(cfg)
        if ref is None:
            ref = _monolithic(cfg.solver.dt, len(res.t) - 1)
        w, f = ref
        assert np.all(f > 0.0)                                  # the tyres stay on the road
        err_w = np.max(np.abs(res.deck_mid - w)) / np.max(np.abs(w))
        err_f = np.max(np.abs(res.contact_force - f)) / np.max(np.abs(f))
        errors[coupling] = (err_w, err_f)
        assert max(err_w, err_f) <= bound, (coupling, err_w, err_f)
    assert errors['iterated'][1] < errors['staggered'][1]
