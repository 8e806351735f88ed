"""Batched scenarios: each result of ``simulate_batch`` equals its one-by-one ``simulate`` run."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from vbi_twin.core import batch
from vbi_twin.core.batch import batch_key, simulate_batch, simulate_group
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.kernels import batched
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.io.config_files import load_config

ROOT = Path(__file__).resolve().parents[1] / 'config'
CASE, TRUCKS = ROOT / 'la_son_tuy_loan.yaml', ROOT / 'trucks.yaml'

#: Mixed speeds, vehicles (HL93, a two-axle truck, both at once) and profiles.
SCENARIOS = (
    [],
    ['vehicles.0.speed=15.0', 'profile.kind=ramp', 'profile.height=0.01',
     'profile.length=2.0'],
    ['profile.kind=iso8608', 'profile.iso_class=C', 'profile.seed=3'],
    ['vehicles.0.speed=20.0', 'profile.kind=iso8608', 'profile.iso_class=C',
     'profile.seed=11'],
    ['vehicles.names=[two_axle_truck]', 'profile.kind=iso8608', 'profile.iso_class=B',
     'profile.seed=9'],
    ['vehicles.names=[two_axle_truck,platoon_2]'],
)


#: A coarser mesh than the case study's: a batch equals its one-by-one runs on any mesh.
COARSE = ('deck.n_elements=10', 'slab.n_elements=4')


def _configs(coupling, extra=()):
    return [load_config([CASE, TRUCKS], [*COARSE, f'solver.coupling={coupling}', *s, *extra])
            for s in SCENARIOS]


def _assert_same(res, ref):
    assert res.t.shape == ref.t.shape
    for name in ('deck_mid', 'contact_force', 'x', 'body', 'wheel', 'slab1_mid', 'deck_moment'):
        got, want = getattr(res, name), getattr(ref, name)
        assert got.shape == want.shape, name
        scale = max(1.0, float(np.max(np.abs(want))))
        assert np.max(np.abs(got - want)) <= 1e-12 * scale, name
    assert res.impact_factor == pytest.approx(ref.impact_factor, rel=0, abs=1e-12, nan_ok=True)
    assert res.iterations == ref.iterations


@pytest.mark.parametrize('coupling', ['staggered', 'block'])
def test_batch_equals_one_by_one(coupling):
    cfgs = _configs(coupling)
    models = [build_model(c) for c in cfgs]
    assert len({batch_key(m) for m in models}) == 1
    assert len({m.n_steps for m in models}) > 1              # run lengths differ
    assert len({m.fleet.n_axles for m in models}) > 1        # so do the axle counts
    got = simulate_batch(cfgs, models, min_batch=2)
    for res, cfg, model in zip(got, cfgs, models):
        _assert_same(res, simulate(cfg, model))
    assert all(np.isfinite(r.impact_factor) for r in got)
    assert len({round(r.impact_factor, 6) for r in got}) == len(got)   # the scenarios differ


@pytest.mark.parametrize('coupling', ['staggered', 'block'])
def test_batch_is_bit_identical(coupling):
    """The studies' CSVs stay byte for byte: every number equals the single run's exactly."""
    cfgs = _configs(coupling, ['solver.tyres=true'])
    models = [build_model(c) for c in cfgs]
    for res, cfg, model in zip(simulate_group(models), cfgs, models):
        ref = simulate(cfg, model)
        for name in ('deck_mid', 'deck_mid_static', 'contact_force', 'x', 'body', 'wheel',
                     'slab1_mid', 'slab2_mid', 'deck_moment'):
            assert np.array_equal(getattr(res, name), getattr(ref, name)), name
        assert res.impact_factor == ref.impact_factor


def test_another_soil_is_its_own_group():
    cfgs = _configs('block')[:3]
    soft = load_config([CASE, TRUCKS], [*COARSE, 'soil.modulus=20e6', *SCENARIOS[2]])
    mixed = [cfgs[0], soft, cfgs[1], cfgs[2]]
    models = [build_model(c) for c in mixed]
    assert len({batch_key(m) for m in models}) == 2
    got = simulate_batch(mixed, models, min_batch=2)
    for res, cfg, model in zip(got, mixed, models):
        _assert_same(res, simulate(cfg, model))
    assert abs(got[1].impact_factor - got[3].impact_factor) > 1e-6   # the soil counts
    with pytest.raises(ValueError, match='2 structural groups'):
        simulate_group(models)


def test_tyres_batch_too():
    cfgs = _configs('block', ['solver.tyres=true'])[:3]
    models = [build_model(c) for c in cfgs]
    assert models[0].fleet.tyred.any()
    for res, cfg, model in zip(simulate_batch(cfgs, models, min_batch=2), cfgs, models):
        _assert_same(res, simulate(cfg, model))


def test_iterated_falls_back_or_is_refused():
    cfgs = _configs('iterated')[:2]
    models = [dataclasses.replace(build_model(c), n_steps=40) for c in cfgs]
    assert batch.not_batched(models[0])
    got = simulate_batch(cfgs, models)
    for res, cfg, model in zip(got, cfgs, models):
        _assert_same(res, simulate(cfg, model))
    with pytest.raises(ConfigError, match='iterated'):
        simulate_batch(cfgs, models, fallback=False)


def test_pure_python_batch_kernel_matches_compiled(monkeypatch):
    if not hasattr(batched.run_batch, 'py_func'):
        pytest.skip('the kernels already run as pure Python')
    cfgs = _configs('block', ['solver.block_steps=4'])[:2]
    models = [dataclasses.replace(build_model(c), n_steps=n) for c, n in zip(cfgs, (30, 23))]
    compiled = simulate_batch(cfgs, models, min_batch=2)
    monkeypatch.setattr(batch, 'run_batch', batched.run_batch.py_func)
    reference = simulate_batch(cfgs, models, min_batch=2)
    for res, ref in zip(reference, compiled):
        _assert_same(res, ref)


def test_bench_batch_sizes_and_refusal():
    import argparse
    from vbi_twin.commands.bench_batch import batch_sizes, bench_batch
    assert batch_sizes(64) == [1, 8, 64]
    assert batch_sizes(10) == [1, 8, 10]
    assert batch_sizes(1) == [1]
    cfg = load_config(CASE)
    with pytest.raises(ConfigError, match='--batch'):
        bench_batch(argparse.Namespace(batch=-1, repeat=1, json=False), cfg)
    with pytest.raises(ConfigError, match='iterated'):
        bench_batch(argparse.Namespace(batch=2, repeat=1, json=False),
                    load_config(CASE, ['solver.coupling=iterated']))


def test_sensors_and_rigid_bodies_batch_too():
    """Sensors are recorded in a batch; sprung and articulated trucks share one."""
    sensors = ['sensors.names=[d_q, a_mid, s1]',
               'sensors.d_q={structure: deck, position: 8.0, quantity: displacement}',
               'sensors.a_mid={structure: deck, position: 16.5, quantity: acceleration}',
               'sensors.s1={structure: slab1, position: 3.0, quantity: rotation}']
    cfgs = _configs('block', sensors)[:3]
    cfgs.append(load_config([CASE, TRUCKS], [*COARSE, 'vehicles.hl93.model=tractor_semitrailer',
                                             'vehicles.hl93.pitch_radius=0.3', *sensors]))
    models = [build_model(c) for c in cfgs]
    assert len({m.fleet.veh.shape[1] for m in models}) == 2     # sprung and widened fleets
    for res, cfg, model in zip(simulate_group(models), cfgs, models):
        ref = simulate(cfg, model)
        _assert_same(res, ref)
        assert set(res.sensors) == {'d_q', 'a_mid', 's1'}
        for name, want in ref.sensors.items():
            assert np.array_equal(res.sensors[name], want), name


@pytest.mark.parametrize('coupling', ['staggered', 'block'])
def test_groups_too_small_to_pay_run_one_by_one(monkeypatch, coupling):
    """Below ``MIN_BATCH`` of the coupling a group runs as single runs, with the same rows."""
    cfg = _configs(coupling)[2]
    model = dataclasses.replace(build_model(cfg), n_steps=60)
    sizes = []
    real = batch.simulate_group
    monkeypatch.setattr(batch, 'simulate_group', lambda ms: sizes.append(len(ms)) or real(ms))
    smallest = batch.MIN_BATCH[coupling]
    assert smallest >= 2
    for n in (1, smallest - 1, smallest):
        got = simulate_batch([cfg] * n, [model] * n)
        ref = simulate(cfg, model)
        for res in got:
            assert np.array_equal(res.deck_mid, ref.deck_mid)
    assert sizes == [smallest]
    simulate_batch([cfg] * 2, [model] * 2, min_batch=2)
    assert sizes == [smallest, 2]
    assert batch.batch_pays([model] * 3, min_batch=1) and not batch.batch_pays([model], 1)
