"""
The compiled coupled loops against the same algorithm written plainly here, bit for bit.

The loops of ``kernels.coupled_loops`` take the structure's step in passes over the rows
(``kernels.newmark_rows``), locate each axle once per step and keep its weights for the loads.
The reference below steps the structure with the banded product and the Cholesky solve of
``kernels.banded`` (``band_matvec2``, ``band_cho_solve``) and numpy for the rest, samples the
surface with ``kernels.surface`` on the explicit predictor of the whole state and scatters the
loads with ``kernels.scatter``, one call per step, as the block and staggered schemes are
defined (docs/coupling.md).  Equal arrays, not close ones: the studies' CSVs print every digit.
"""

import numpy as np
from scipy.linalg import cholesky_banded
import pytest

from vbi_twin.core import kernels
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.drive import initial_state, kernel_args
from vbi_twin.core.kernels.banded import (band_cho_solve, band_for_kernels, band_matvec2,
                                          factor_for_kernels, structure_step)
from vbi_twin.core.kernels.newmark_rows import (band_columns, damped, newmark_step, rhs_of,
                                                solve_update, solve_update_pair)
from vbi_twin.core.kernels.operators import operator_scratch
from vbi_twin.core.kernels.tyre import tyred
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import run_probes


def plain_step(mt, ct, ut, nm, u, v, a, load):
    """Return the Newmark step of ``(u, v, a)`` with ``load`` (the textbook sequence)."""
    a0, a1, a2, a3, a4, a5, dt, gam = (float(c) for c in nm)
    y = np.zeros_like(u)
    band_matvec2(mt, ct, a0 * u + a2 * v + a3 * a, a1 * u + a4 * v + a5 * a, y)
    y = y + load
    band_cho_solve(ut, y)
    acc = a0 * (y - u) - a2 * v - a3 * a
    return y, v + dt * ((1.0 - gam) * a + gam * acc), acc


def _random_structure(n, rng, with_c):
    """Banded SPD ``M``, ``C`` (or zero) and the factor of ``K + a0 M + a1 C``, kernels' layout."""
    def spd_band():
        ab = rng.uniform(-1.0, 1.0, (6, n))
        ab[5] = 12.0 + rng.uniform(0.0, 1.0, n)       # diagonally dominant
        for k in range(5):
            ab[k, :5 - k] = 0.0
        return ab
    m_ab, k_ab = spd_band(), spd_band()
    c_ab = spd_band() * 0.01 if with_c else np.zeros((6, n))
    nm = np.array([40.0, 2.0, 6.0, 0.3, 1.1, 0.01, 1e-3, 0.505])
    eff = cholesky_banded(k_ab + nm[0] * m_ab + nm[1] * c_ab)
    return band_for_kernels(m_ab), band_for_kernels(c_ab), factor_for_kernels(eff), nm


@pytest.mark.parametrize('n', [6, 9, 11, 12, 40])
@pytest.mark.parametrize('with_c', [False, True])
def test_newmark_step_equals_the_plain_step(n, with_c):
    rng = np.random.default_rng(n)
    mt, ct, ut, nm = _random_structure(n, rng, with_c)
    assert damped(ct) == with_c
    u, v, a, load = (rng.standard_normal(n) for _ in range(4))
    ref = plain_step(mt, ct, ut, nm, u, v, a, load)
    mb, cb = np.empty((6, n)), np.empty((6, n))
    band_columns(mt, mb)
    band_columns(ct, cb)
    for cflag in {True, with_c}:          # the C products taken, or skipped when C = 0
        outs = [np.full(n, np.nan) for _ in range(3)]
        newmark_step(mb, cb, cflag, ut, nm, u, v, a, load, *outs, *(np.zeros(n) for _ in range(3)))
        for got, want in zip(outs, ref):
            assert np.array_equal(got, want)
        state = [u.copy(), v.copy(), a.copy()]      # in place
        newmark_step(mb, cb, cflag, ut, nm, *state, load, *state,
                     *(np.zeros(n) for _ in range(3)))
        for got, want in zip(state, ref):
            assert np.array_equal(got, want)
    outs = [np.zeros(n) for _ in range(5)]
    structure_step(mt, ct, ut, nm, u, v, a, load, *outs)
    for got, want in zip(outs, ref):
        assert np.array_equal(got, want)


@pytest.mark.parametrize('n', [4, 6, 11, 40])
@pytest.mark.parametrize('shared', [False, True])
def test_the_paired_solve_equals_two_solves(n, shared):
    """Two interleaved steps, the second in place, each equal to its own solve_update."""
    rng = np.random.default_rng(100 + n)
    mt, ct, ut, nm = _random_structure(n, rng, True)
    mb, cb = np.empty((6, n)), np.empty((6, n))
    band_columns(mt, mb)
    band_columns(ct, cb)
    first = [rng.standard_normal(n) for _ in range(3)]
    second = [s.copy() for s in first] if shared else [rng.standard_normal(n) for _ in range(3)]
    loads = rng.standard_normal(n), rng.standard_normal(n)
    rins = []
    for state in (first, second):
        rins.append(np.zeros(n))
        rhs_of(mb, cb, True, nm, *state, rins[-1], np.zeros(n), np.zeros(n))
    want = []
    for state, rin, load in zip((first, second), rins, loads):
        outs = [np.zeros(n) for _ in range(3)]
        solve_update(ut, nm, *state, rin, load, *outs, np.zeros(n))
        want.append(outs)
    outs = [np.full(n, np.nan) for _ in range(3)]
    if shared:      # the second step reads the first's inputs and overwrites them
        second, rins[1] = first, rins[0]
    solve_update_pair(ut, nm, *first, rins[0], loads[0], *outs, np.zeros(n), *second, rins[1],
                      loads[1], *second, np.zeros(n))
    for got, ref in zip(outs + second, want[0] + want[1]):
        assert np.array_equal(got, ref)


def _setup(sets):
    model = build_model(with_overrides(VbiConfig(), sets))
    st = initial_state(model)
    state = tuple(np.array(s, dtype=float) for s in (st.u, st.v, st.a, st.z))
    common = kernel_args(model.structure, model.profile, model.fleet, state)
    rec = kernels.record_operators(model.structure.asm.geo, model.structure.asm.edofs,
                                   run_probes(model))
    return model, common, np.array(st.f, dtype=float), rec


def _record_plain(rec, u):
    rec_n, rec_d, rec_w = rec
    out = np.zeros(rec_n.shape[0])
    for p in range(rec_n.shape[0]):
        acc = 0.0
        for i in range(rec_n[p]):
            acc += rec_w[p, i] * u[rec_d[p, i]]
        out[p] = acc
    return out


def _plain_block(common, f_hold, n_steps, block, rec):
    """Run the block scheme step by step (``block = 1``: the staggered scheme)."""
    geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, veh, kin, u, v, a, z = (
        c.copy() for c in common)
    nax, dt = veh.shape[0], float(nm[6])
    sc = operator_scratch()
    rows = {key: [] for key in ('x', 'f', 'z', 's', 'rec')}
    xprev = np.zeros(nax)
    kernels.kinematics(kin, 0.0, xprev, np.zeros(nax))
    k = 0
    while k < n_steps:
        m = min(block, n_steps - k)
        xs, xds = np.zeros((m, nax)), np.zeros((m, nax))
        for j in range(m):
            kernels.kinematics(kin, (k + j + 1) * dt, xs[j], xds[j])
        surfs = np.zeros((m, nax, 4))
        uc, vc, ac = u.copy(), v.copy(), a.copy()
        for j in range(m):                  # the surfaces, forces held
            up, vp, ap = (np.zeros_like(u) for _ in range(3))
            kernels.predict(nm, uc, vc, ac, up, vp, ap)
            kernels.surface(geo, edofs, prof, amp, wn, ph, kinks, up, vp, ap, xs[j], xds[j],
                            xprev if j == 0 else xs[j - 1], dt, surfs[j], *sc)
            if j + 1 < m:
                load = np.zeros_like(u)
                kernels.scatter(geo, edofs, prof[4], xs[j], f_hold, load, *sc)
                uc, vc, ac = plain_step(mt, ct, ut, nm, uc, vc, ac, load)
        fs = np.zeros((m, nax))
        for j in range(m):                  # the vehicles
            z1 = np.zeros_like(z)
            kernels.vehicle_step(veh, z, surfs[j], nm, fs[j], z1)
            z = z1
            rows['z'].append(z1[:, 0].copy())
            rows['s'].append(np.array([z1[i, 3] if tyred(veh, i) else surfs[j, i, 0]
                                       for i in range(nax)]))
        for j in range(m):                  # the structure with the contact forces
            load = np.zeros_like(u)
            kernels.scatter(geo, edofs, prof[4], xs[j], fs[j], load, *sc)
            u, v, a = plain_step(mt, ct, ut, nm, u, v, a, load)
            rows['x'].append(xs[j].copy())
            rows['f'].append(fs[j].copy())
            rows['rec'].append(_record_plain(rec, u))
        xprev, f_hold = xs[m - 1].copy(), fs[m - 1].copy()
        k += m
    return {key: np.array(val) for key, val in rows.items()}, (u, v, a, z, f_hold)


CASES = {
    'case study': {},
    'articulated HL93': {'vehicles.0.model': 'tractor_semitrailer'},
    'damped, tyre patch, bump': {'solver.damping_ratios': [0.02, 0.02],
                                 'solver.patch_length': 0.2, 'profile.kind': 'bump',
                                 'profile.height': 0.01, 'profile.position': 30.0},
    'settled slab, tyres': {'soil1.settlement': 0.05, 'solver.tyres': True},
}


@pytest.mark.parametrize('coupling', ['block 20', 'block 7', 'staggered'])
@pytest.mark.parametrize('case', list(CASES))
def test_coupled_loops_equal_the_plain_scheme(case, coupling):
    model, common, f0, rec = _setup(CASES[case])
    n_steps = 700                           # the truck on the approach and the deck
    block = 1 if coupling == 'staggered' else int(coupling.split()[1])
    ref, (u, v, a, z, f_end) = _plain_block(common, f0.copy(), n_steps, block, rec)
    nax = model.fleet.n_axles
    outs = [np.zeros((n_steps, nax)) for _ in range(4)] + [np.zeros((n_steps, rec[0].size))]
    args = [c.copy() for c in common]
    f_hold = f0.copy()
    if coupling == 'staggered':
        done, _ = kernels.run_steps(*args, 0, n_steps, False, 1e-10, 50, *rec, *outs)
        f_hold = outs[1][-1]
    else:
        done, _ = kernels.run_block_steps(*args, f_hold, 0, n_steps, block, *rec, *outs)
    assert done == n_steps
    assert np.abs(ref['f']).max() > 1e4 and np.abs(ref['rec'][:, 0]).max() > 1e-5
    for key, got in zip(('x', 'f', 'z', 's', 'rec'), outs):
        assert np.array_equal(got, ref[key]), key
    for got, want in zip(args[13:17] + [f_hold], (u, v, a, z, f_end)):
        assert np.array_equal(got, want)


def test_node_kernels_equal_the_block_loop():
    """predict_surfaces, vehicle_steps and structure_steps (the nodes') give the loop's steps."""
    model, common, f0, rec = _setup({'vehicles.0.model': 'tractor_semitrailer'})
    geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, veh, kin, u, v, a, z = (
        c.copy() for c in common)
    n_steps, block, nax, dt = 400, 20, veh.shape[0], float(nm[6])
    ref, final = _plain_block(common, f0.copy(), n_steps, block, rec)
    xprev, f_hold = np.zeros(nax), f0.copy()
    kernels.kinematics(kin, 0.0, xprev, np.zeros(nax))
    forces = []
    for k in range(0, n_steps, block):
        xs, xds = np.zeros((block, nax)), np.zeros((block, nax))
        for j in range(block):
            kernels.kinematics(kin, (k + j + 1) * dt, xs[j], xds[j])
        surfs = np.zeros((block, nax, 4))
        kernels.predict_surfaces(geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, u, v, a,
                                 xs, xds, xprev, f_hold, surfs)
        fs, zs = np.zeros((block, nax)), np.zeros((block, nax))
        kernels.vehicle_steps(veh, z, surfs, nm, fs, zs)
        us, vs = np.zeros((block, u.size)), np.zeros((block, u.size))
        kernels.structure_steps(geo, edofs, prof[4], mt, ct, ut, nm, u, v, a, xs, fs, us, vs)
        assert np.array_equal(us[-1], u)
        forces.append(fs)
        xprev, f_hold = xs[-1].copy(), fs[-1].copy()
    assert np.array_equal(np.vstack(forces), ref['f'])
    for got, want in zip((u, v, a, z, f_hold), final):
        assert np.array_equal(got, want)


def test_the_vehicle_step_on_scratch_equals_the_allocating_one():
    """vehicle_step_in (scratch once per run) gives vehicle_step's numbers; short scratch fails."""
    from vbi_twin.core.kernels.contact import vehicle_step_in
    from vbi_twin.core.vehicle_models.kernel import work_size
    from vbi_twin.io.config_files import load_config
    beams = ['vehicles.0.model=rigid_truck', 'vehicles.0.beam_axles=[1,2]',
             'vehicles.0.beam_masses=[800]', 'vehicles.0.beam_inertias=[300]', 'solver.tyres=true']
    for case in (beams, ['vehicles.0.model=tractor_semitrailer'], []):
        model = build_model(load_config(None, case))
        common = kernel_args(model.structure, model.profile, model.fleet, ())
        veh, nm = common[11], common[10]
        rng = np.random.default_rng(7)
        z = rng.standard_normal((veh.shape[0], 6)) * 1e-3
        work = np.full(work_size(veh), np.nan)          # leftovers must not leak in
        assert (work.size > 0) == bool(case)
        for _ in range(3):
            surf = rng.standard_normal((veh.shape[0], 4)) * 1e-3
            f, z1 = np.zeros(veh.shape[0]), np.zeros_like(z)
            f2, z2 = np.zeros(veh.shape[0]), np.zeros_like(z)
            kernels.vehicle_step(veh, z, surf, nm, f, z1)
            vehicle_step_in(veh, z, surf, nm, f2, z2, work)
            assert np.array_equal(f, f2) and np.array_equal(z1, z2)
            z = z1
        if work.size:
            with pytest.raises(ValueError, match='scratch'):
                vehicle_step_in(veh, z, surf, nm, f2, z2, work[:-1].copy())
