"""Coupled runs: closed-form vehicle dynamics, convergence, coupling schemes, safety checks."""

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from vbi_twin.core import validation
from vbi_twin.core.config import (AxleConfig, ProfileConfig, SlabConfig, SolverConfig, VbiConfig,
                                  VehicleConfig)
from vbi_twin.core.errors import DivergenceError
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.stepper import BridgeStepper, FleetStepper
from vbi_twin.core.vehicles import HL93_AXLES


def _case(**solver):
    return VbiConfig(solver=SolverConfig(**solver))


def test_hl93_preset_is_paper_table3():
    assert [a.offset for a in HL93_AXLES] == [0.0, 4.3, 8.6]
    assert [a.body_mass for a in HL93_AXLES] == [2612.0, 28077.0 / 2, 28077.0 / 2]
    assert [a.wheel_mass for a in HL93_AXLES] == [490.0, 808.0, 653.0]
    assert [a.damping for a in HL93_AXLES] == [2190.0, 7882.0, 7182.0]
    assert [a.stiffness for a in HL93_AXLES] == [242604.0, 1903172.0, 1969034.0]


def test_truck_at_rest_stays_at_rest():
    cfg = dataclasses.replace(_case(duration=0.5), vehicles=(VehicleConfig(entry_time=1e6),))
    res = simulate(cfg)
    assert np.all(res.deck_mid == 0.0) and np.all(res.slab1_mid == 0.0)
    assert np.all(res.body == 0.0)
    weights = np.array([a.mass * 9.81 for a in HL93_AXLES])
    assert np.allclose(res.contact_force, weights, rtol=1e-12)


def test_runaway_run_is_refused():
    from vbi_twin.core.errors import ConfigError
    cfg = dataclasses.replace(_case(), vehicles=(VehicleConfig(entry_time=1e6),))
    with pytest.raises(ConfigError, match='solver.duration'):
        build_model(cfg)


def test_crawl_speed_is_quasi_static():
    veh = VehicleConfig(preset='moving_force', speed=0.5, start_gap=0.0,
                        axles=(validation.YANG_AXLE,))
    cfg = dataclasses.replace(validation.yang_config('moving_force', free_vibration=0.0),
                              vehicles=(veh,))
    res = simulate(cfg)
    assert abs(res.impact_factor - 1.0) < 0.01
    ei = cfg.deck.modulus * cfg.deck.inertia
    static = 1200 * 9.81 * 25.0 ** 3 / (48 * ei)
    assert abs(np.min(res.deck_mid_static) + static) / static < 1e-9


@pytest.mark.parametrize('zeta', [0.0, 0.05])
def test_sprung_mass_after_a_bump_rings_at_its_natural_frequency(zeta):
    mv, kv = 1000.0, 4.0e5
    cv = 2 * zeta * math.sqrt(kv * mv)
    axle = AxleConfig(body_mass=mv, wheel_mass=0.0, stiffness=kv, damping=cv)
    veh = VehicleConfig(preset='sprung_mass', speed=10.0, start_gap=20.0, axles=(axle,))
    cfg = dataclasses.replace(
        validation.yang_config(free_vibration=0.0), vehicles=(veh,),
        profile=ProfileConfig(kind='bump', position=-19.0, length=1.0, height=0.01))
    res = simulate(cfg)
    t0 = 0.2  # the bump is behind the wheel after 0.2 s; the deck is reached at 2.0 s
    sel = (res.t > t0) & (res.t < 1.95)
    z, t = res.body[sel, 0], res.t[sel]
    up = np.where((z[:-1] < 0) & (z[1:] >= 0))[0]
    tc = t[up] - z[up] * (t[up + 1] - t[up]) / (z[up + 1] - z[up])
    period = np.mean(np.diff(tc))
    fd = math.sqrt(kv / mv) / (2 * math.pi) * math.sqrt(1 - zeta ** 2)
    assert abs(1 / period - fd) / fd < 2e-3
    if zeta > 0:
        peaks = [np.max(z[(t >= a) & (t < b)]) for a, b in zip(tc[:-1], tc[1:])]
        decrement = np.log(peaks[0] / peaks[1])
        assert abs(decrement - 2 * math.pi * zeta / math.sqrt(1 - zeta ** 2)) < 0.02


def test_case_study_converges_in_dt_and_mesh():
    base = simulate(_case()).impact_factor
    half_dt = simulate(_case(dt=5e-4)).impact_factor
    fine = simulate(dataclasses.replace(
        _case(), deck=dataclasses.replace(VbiConfig().deck, n_elements=80),
        slab=dataclasses.replace(VbiConfig().slab, n_elements=24))).impact_factor
    assert 1.0 < base < 1.33
    assert abs(half_dt - base) / base < 1e-3
    assert abs(fine - base) / base < 1e-3


def test_stepper_reproduces_compiled_driver_and_iterated_scheme_agrees():
    cfg = dataclasses.replace(_case(free_vibration=0.3), slab=SlabConfig(length=4.0))
    cfg = dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver, coupling='staggered'))
    model = build_model(cfg)
    res = simulate(cfg, model)
    br = BridgeStepper(model.structure, model.profile)
    fl = FleetStepper(model.fleet, model.structure.nm, model.profile)
    w, x_prev = [0.0], fl.kinematics(0.0)[0]
    for k in range(1, model.n_steps + 1):   # the staggered step of the nodes
        x, xd = fl.kinematics(k * model.dt)
        br.step(x, fl.step(br.surface(x, xd, x_prev)))
        w.append(br.displacement_at(model.deck_mid))
        x_prev = x
    assert np.max(np.abs(np.array(w) - res.deck_mid)) <= 1e-12 * np.max(np.abs(res.deck_mid))
    it = simulate(dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver,
                                                                      coupling='iterated')))
    assert it.iterations > res.iterations
    assert abs(it.impact_factor - res.impact_factor) / res.impact_factor < 5e-3


def test_block_coupling_k1_is_staggered_and_stays_close_to_the_iterated_scheme():
    cfg = dataclasses.replace(_case(free_vibration=0.3, coupling='staggered'),
                              slab=SlabConfig(length=4.0))
    stag = simulate(cfg)
    solver = cfg.solver
    one = simulate(dataclasses.replace(cfg, solver=dataclasses.replace(
        solver, coupling='block', block_steps=1)))
    assert np.array_equal(one.deck_mid, stag.deck_mid) and one.iterations == stag.iterations
    it = simulate(dataclasses.replace(cfg, solver=dataclasses.replace(solver,
                                                                      coupling='iterated')))
    for k in (10, 20, 50):
        blk = simulate(dataclasses.replace(cfg, solver=dataclasses.replace(
            solver, coupling='block', block_steps=k)))
        assert blk.iterations == -(-(len(blk.t) - 1) // k)
        assert 0.0 < abs(blk.impact_factor / it.impact_factor - 1.0) < 5e-3, k
        assert abs(blk.impact_factor_moment / it.impact_factor_moment - 1.0) < 5e-3, k


def test_block_steppers_reproduce_the_compiled_block_driver():
    """The nodes' path (predict, vehicle block, structure block) is the in-process one."""
    cfg = dataclasses.replace(_case(free_vibration=0.2, coupling='block', block_steps=7),
                              slab=SlabConfig(length=4.0))
    model = build_model(cfg)
    res = simulate(cfg, model)
    br = BridgeStepper(model.structure, model.profile)
    fl = FleetStepper(model.fleet, model.structure.nm, model.profile)
    x_prev, f_hold = fl.kinematics(0.0)[0], model.fleet.static_loads.copy()
    w, k = [0.0], 0
    while k < model.n_steps:
        kin = [fl.kinematics((k + j) * model.dt)
               for j in range(1, min(7, model.n_steps - k) + 1)]
        xs, xds = np.array([a for a, _ in kin]), np.array([b for _, b in kin])
        surf = br.predict_surfaces(xs, xds, x_prev, f_hold)
        assert np.array_equal(surf[0], br.surface(xs[0], xds[0], x_prev))
        fs = fl.step_block(surf)
        us, _ = br.step_block(xs, fs)
        for u in us:            # the deck midspan at each step of the block
            here = br.u
            br.u = u
            w.append(br.displacement_at(model.deck_mid))
            br.u = here
        x_prev, f_hold, k = xs[-1], fs[-1], k + len(kin)
    assert np.max(np.abs(np.array(w) - res.deck_mid)) <= 1e-12 * np.max(np.abs(res.deck_mid))


def test_pure_python_kernels_match_compiled():
    code = (
        'import json, numpy as np\n'
        'from vbi_twin.core import jit, validation\n'
        'assert not jit.ENABLED\n'
        'from vbi_twin.core.simulate import simulate\n'
        "r = simulate(validation.yang_config('sprung_mass', free_vibration=0.0))\n"
        'from vbi_twin.core.config import with_overrides\n'
        "b = simulate(with_overrides(validation.yang_config('sprung_mass', free_vibration=0.0),"
        " {'solver.coupling': 'block', 'solver.block_steps': 20}))\n"
        'print(json.dumps([r.deck_mid[::50].tolist(), b.deck_mid[::50].tolist()]))\n')
    env = dict(os.environ, VBI_TWIN_NO_JIT='1')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=600, check=True)
    pure, pure_block = (np.array(a) for a in json.loads(out.stdout))
    cfg = validation.yang_config('sprung_mass', free_vibration=0.0)
    jit = simulate(cfg).deck_mid[::50]
    assert np.max(np.abs(pure - jit)) <= 1e-12 * np.max(np.abs(jit))
    jit_block = simulate(dataclasses.replace(cfg, solver=dataclasses.replace(
        cfg.solver, coupling='block', block_steps=20))).deck_mid[::50]
    assert np.max(np.abs(pure_block - jit_block)) <= 1e-12 * np.max(np.abs(jit_block))
    assert not np.array_equal(jit_block, jit)


def test_joint_kinks_make_point_contact_forces_step_dependent_and_patch_fixes_it():
    def fmin(dt, patch):
        return simulate(_case(dt=dt, patch_length=patch, free_vibration=0.0)).summary()[
            'contact_force_min_N']
    point = [fmin(1e-3, 0.0), fmin(2.5e-4, 0.0)]
    patch = [fmin(1e-3, 0.24), fmin(2.5e-4, 0.24)]
    assert point[1] < point[0] - 5e3  # the impulse at the joints grows as 1/dt
    assert abs(patch[1] - patch[0]) / patch[0] < 1e-3


def test_lift_off_is_flagged():
    cfg = dataclasses.replace(
        _case(free_vibration=0.0, patch_length=0.24),
        profile=ProfileConfig(kind='step', position=6.0, height=0.04),
        vehicles=(VehicleConfig(speed=33.0),))
    s = simulate(cfg).summary()
    assert s['lift_off'] and s['contact_force_min_N'] < 0.0


def test_non_finite_state_raises():
    cfg = validation.yang_config(free_vibration=0.0)
    model = build_model(cfg)
    veh = model.fleet.veh.copy()
    veh[0, 5] = np.inf
    bad = dataclasses.replace(model, fleet=dataclasses.replace(model.fleet, veh=veh))
    with pytest.raises(DivergenceError, match='non-finite'):
        simulate(cfg, bad)


def test_iso8608_profile_variance_matches_psd():
    from vbi_twin.core.profiles import iso8608_harmonics, ISO_GD0
    amp, wn, ph = iso8608_harmonics('C', 4000, 7)
    variance = float(np.sum(amp ** 2) / 2)
    n1, n2, n0 = 0.01, 4.0, 0.1
    closed = ISO_GD0['C'] * n0 ** 2 * (1 / n1 - 1 / n2)
    assert abs(variance - closed) / closed < 0.01
    assert ISO_GD0['A'] == pytest.approx(16e-6) and ISO_GD0['D'] == pytest.approx(1024e-6)
    again = iso8608_harmonics('C', 4000, 7)
    assert np.array_equal(again[2], ph)
