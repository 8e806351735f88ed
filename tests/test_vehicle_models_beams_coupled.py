"""
A walking-beam truck on tyres on the Yang et al. (2004) beam: the monolithic coupled solution.

The beam of ``tests/dense_reference.py`` and the truck of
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

from tests.dense_reference import monolithic
from tests.test_vehicle_models_beams import _dense, _lever_loads, _truck, KT, X0, X1, X2

V = 10.0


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
            m_v, _, k_v, b = _dense(True, damped=False)
            ref = monolithic(m_v, k_v, b, KT, (X0, X1, X2), _lever_loads(), V, cfg.solver.dt,
                             len(res.t) - 1)
        w, f = ref
        assert np.all(f > 0.0)                                  # the tyres stay on the road
        err_w = np.max(np.abs(res.deck_mid - w)) / np.max(np.abs(w))
        err_f = np.max(np.abs(res.contact_force - f)) / np.max(np.abs(f))
        errors[coupling] = (err_w, err_f)
        assert max(err_w, err_f) <= bound, (coupling, err_w, err_f)
    assert errors['iterated'][1] < errors['staggered'][1]
