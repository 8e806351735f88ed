"""
Rigid-body trucks on the Yang et al. (2004) beam: the monolithic coupled solution.

The beam (25 m, 10 cubic Hermite elements, consistent mass, pinned ends) and the truck (a
two-axle rigid body; a tractor-semitrailer on a hinge) as one dense linear system in (beam
DOFs, vehicle coordinates) whose stiffness changes with the axle positions
(:mod:`tests.dense_reference`), integrated with the average-acceleration Newmark rule at the
twin's time step, and compared with the twin's iterated, staggered and block couplings
(``solver.newmark_gamma: 0.5``, the same rule; the default 0.505 adds algorithmic damping on
purpose).
"""

import dataclasses

import numpy as np
import pytest

from vbi_twin.core.config import AxleConfig, VehicleConfig
from vbi_twin.core.simulate import simulate
from vbi_twin.core.validation import yang_config

from tests.dense_reference import monolithic

V, G = 10.0, 9.81


def _rigid():
    """Two-axle rigid body: (offsets, k_s, A, M, static loads, vehicle config)."""
    m, inertia, xc = 10000.0, 2.0e4, 2.0
    offs, k_s = np.array([0.0, 5.0]), np.array([4e5, 6e5])
    a_map = np.column_stack([np.ones(2), offs - xc])
    loads = m * G * np.array([(5.0 - xc) / 5.0, xc / 5.0])          # lever rule
    veh = VehicleConfig(preset='custom', model='custom', speed=V, start_gap=0.0, name='rig',
                        axles=tuple(AxleConfig(offset=o, wheel_mass=0.0, stiffness=k)
                                    for o, k in zip(offs, k_s)),
                        body_masses=(m,), body_inertias=(inertia,), body_positions=(xc,),
                        body_fronts=(-1.0,), body_rears=(6.0,), axle_bodies=(0, 0))
    return offs, k_s, a_map, np.diag([m, inertia]), loads, veh


def _articulated():
    """Tractor (steer, drive) and semitrailer (one axle) on a hinge, as in the custom tests."""
    mt, it, xt, ms, i_s, xs, xh = 6000.0, 9000.0, 1.5, 20000.0, 2.5e5, 8.0, 3.5
    offs, k_s = np.array([0.0, 4.0, 12.0]), np.array([5e5, 1.2e6, 1.0e6])
    ts = np.array([1.0, xh - xt, -(xh - xs)])       # trailer centre of mass (z_t, th_t, th_s)
    a_map = np.array([[1.0, -xt, 0.0], [1.0, 4.0 - xt, 0.0], [1.0, xh - xt, 12.0 - xh]])
    m_v = np.diag([mt, it, i_s]) + ms * np.outer(ts, ts)
    h = ms * G * (12.0 - xs) / (12.0 - xh)
    r2 = (mt * G * xt + h * xh) / 4.0
    loads = np.array([mt * G + h - r2, r2, ms * G - h])
    veh = VehicleConfig(preset='custom', model='custom', speed=V, start_gap=0.0, name='art',
                        axles=tuple(AxleConfig(offset=o, wheel_mass=0.0, stiffness=k)
                                    for o, k in zip(offs, k_s)),
                        body_masses=(mt, ms), body_inertias=(it, i_s), body_positions=(xt, xs),
                        body_fronts=(-1.2, 3.0), body_rears=(4.6, 13.5), hinges=(xh,),
                        axle_bodies=(0, 0, 1))
    return offs, k_s, a_map, m_v, loads, veh


#: (coupling, solver keys, bound on the relative error of midspan and contact forces)
COUPLINGS = [('iterated', {}, 1e-9), ('staggered', {}, 1e-6),
             ('block', {'block_steps': 20}, 1e-4)]


@pytest.mark.parametrize('truck', [_rigid, _articulated], ids=['rigid', 'articulated'])
def test_twin_couplings_against_the_monolithic_solution(truck):
    offs, k_s, a_map, m_v, loads, veh = truck()
    ref = None
    for coupling, keys, bound in COUPLINGS:
        cfg = yang_config('sprung_mass', coupling=coupling, free_vibration=0.5)
        cfg = dataclasses.replace(cfg, vehicles=(veh,), solver=dataclasses.replace(
            cfg.solver, newmark_gamma=0.5, **keys))
        res = simulate(cfg)
        if ref is None:
            ref = monolithic(m_v, np.zeros_like(m_v), a_map, k_s, offs, loads, V,
                             cfg.solver.dt, len(res.t) - 1)
        w, f = ref
        assert np.max(np.abs(res.contact_force[0] - loads) / loads) <= 1e-12
        err_w = np.max(np.abs(res.deck_mid - w)) / np.max(np.abs(w))
        err_f = np.max(np.abs(res.contact_force - f)) / np.max(np.abs(f))
        assert max(err_w, err_f) <= bound, (coupling, err_w, err_f)
