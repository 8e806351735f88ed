"""
The estimator's forward runs through the batched engine equal the one-by-one runs.

The reference is :func:`~vbi_twin.core.updating.forward.predict`: one :func:`simulate` per
configuration and :func:`sensors.sample`.  The batched path groups the runs by structural
model and runs each group through :func:`~vbi_twin.core.batch.simulate_batch`.
"""

from pathlib import Path

import numpy as np
import pytest

from vbi_twin.core import sensors
from vbi_twin.core.errors import DivergenceError
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.updating import batching, estimate
from vbi_twin.core.updating.forward import predict, Runner
from vbi_twin.io.config_files import load_config

TRUCKS = Path(__file__).resolve().parents[1] / 'config' / 'trucks.yaml'
E0 = 32.98e9
K0 = 5e7
SMALL = ['deck.span=20', 'deck.n_elements=10', 'slab.length=4', 'slab.n_elements=4',
         'solver.free_vibration=0.3', 'soil.mapping=direct', f'soil.winkler={K0}',
         'solver.damping_ratios=[0.02, 0.02]',
         'sensors.names=[d_mid, s1_mid, s1_acc]',
         'sensors.d_mid={structure: deck, position: 10.0, quantity: displacement}',
         'sensors.s1_mid={structure: slab1, position: 2.0, quantity: displacement}',
         'sensors.s1_acc={structure: slab1, position: 1.0, quantity: acceleration}']

#: Mixed crossings of one structure: two vehicles, two speeds, a rough profile.
CROSSINGS = (
    ['vehicles.hl93.speed=30'],
    ['vehicles.hl93.speed=20'],
    ['vehicles.names=[two_axle_truck]', 'profile.kind=iso8608', 'profile.iso_class=B',
     'profile.seed=4'],
)


def _cfg(extra=None, base=()):
    extra = CROSSINGS[0] if extra is None else extra
    return load_config([TRUCKS], SMALL + list(base) + list(extra))


def _t(cfg):
    res = simulate(cfg)
    return res.t[3::7]                       # the logger's times: not the steps


def _assert_close(got, want):
    assert set(got) == set(want)
    for name, w in want.items():
        scale = float(np.max(np.abs(w)))
        assert scale > 0.0, name
        assert np.max(np.abs(np.asarray(got[name]) - w)) <= 1e-12 * scale, name


def test_units_group_runs_by_structure_and_split_for_a_pool():
    cfgs = [_cfg(c) for c in CROSSINGS]
    stiff = [_cfg(c, ['deck.modulus=3.3e10']) for c in CROSSINGS]
    jobs = [(c, np.zeros(1), ('d_mid',)) for c in cfgs + stiff]
    assert sorted(map(sorted, batching.units(jobs))) == [[0, 1, 2], [3, 4, 5]]
    assert sorted(map(len, batching.units(jobs[:3], workers=2))) == [1, 2]
    assert batching.units(jobs[:1], workers=4) == [[0]]


def test_batched_predictions_equal_one_by_one_over_mixed_crossings():
    # the trial point's crossings share a model; a structural perturbation is its own unit,
    # a perturbed speed joins the unit of its structure; the runs last as long as their
    # records (solver.duration, as the estimator sets it)
    specs = [(c, []) for c in CROSSINGS] + [
        (CROSSINGS[1], ['deck.modulus=3.3e10']), (CROSSINGS[2], ['soil1.winkler=5.005e7']),
        (['vehicles.hl93.speed=30.03'], [])]
    jobs = []
    for k, (c, base) in enumerate(specs):
        cfg = _cfg(c + [f'solver.duration={1.3 + 0.1 * k}'], base)
        jobs.append((cfg, _t(cfg), ('d_mid', 's1_mid', 's1_acc')))
    assert len({len(t) for _, t, _ in jobs}) == len(jobs)     # the run lengths differ
    assert len(batching.units(jobs)) == 3
    with Runner(1, batched=True) as runner:
        got = runner.map(jobs)
    for job, g in zip(jobs, got):
        _assert_close(g, predict(*job))
    n = min(len(got[0]['d_mid']), len(got[1]['d_mid']))
    peak = float(np.max(np.abs(got[0]['d_mid'])))
    assert np.max(np.abs(got[0]['d_mid'][:n] - got[1]['d_mid'][:n])) > 0.01 * peak
    # a unit builds its structure once: a crossing's model on another's structure
    a, b = jobs[0][0], jobs[1][0]
    shared = batching._model(b, a.solver)
    assert shared.structure is build_model(a).structure
    assert shared.config is b
    assert shared.n_steps == build_model(b).n_steps != build_model(a).n_steps


def test_a_unit_with_a_refused_or_diverging_run_fails_only_that_run(monkeypatch):
    good = _cfg()
    bad = _cfg(['vehicles.names=[two_axle_truck]',          # the model build refuses it:
                'vehicles.two_axle_truck.axles.stiffness=[1e12, 9e5]'])   # dt > period / 20
    t = _t(good)
    jobs = [(good, t, ('d_mid',)), (bad, t, ('d_mid',)), (_cfg(CROSSINGS[1]), t, ('d_mid',))]
    got = batching.run_unit(jobs)
    assert got[1] is None
    _assert_close(got[0], predict(*jobs[0]))

    def diverges(cfgs, models):
        raise DivergenceError('scenario 1 of the batch: the state became non-finite')
    monkeypatch.setattr('vbi_twin.core.batch.simulate_batch', diverges)
    again = batching.run_unit(jobs)          # one by one after a failed batch: same numbers
    assert again[1] is None
    _assert_close(again[0], got[0])
    _assert_close(again[2], got[2])


def _measure(truth_cfgs, seed):
    rng = np.random.default_rng(seed)
    out = []
    for i, cfg in enumerate(truth_cfgs):
        res = simulate(cfg)
        t = res.t[::2]
        vals = {k: v + 0.02 * np.max(np.abs(v)) * rng.standard_normal(len(v))
                for k, v in sensors.sample(res, t, ('d_mid', 's1_mid')).items()}
        out.append(sensors.Measurements(t, vals, f'crossing {i}'))
    return out


@pytest.fixture
def batches(monkeypatch):
    """Record the sizes of the batches the forward runs send to ``simulate_batch``."""
    from vbi_twin.core import batch
    sizes = []
    real = batch.simulate_batch

    def spy(cfgs, models=None, **kw):
        sizes.append(len(cfgs))
        return real(cfgs, models, **kw)
    monkeypatch.setattr(batch, 'simulate_batch', spy)
    return sizes


def _estimates_agree(starts, meas, params, **kw):
    a = estimate(starts, meas, params, batched=True, **kw)
    b = estimate(starts, meas, params, batched=False, **kw)
    assert a.runs == b.runs and a.iterations == b.iterations
    for n in params:
        assert a.values[n] == pytest.approx(b.values[n], rel=1e-9, abs=0)
        assert a.std[n] == pytest.approx(b.std[n], rel=1e-9, abs=0)
    return a


#: Two crossings (two vehicles, two speeds).
TWO = [[], ['vehicles.names=[two_axle_truck]']]


def _two_crossings(base, seed=1):
    truth = [_cfg(c, base + [f'deck.modulus={0.9 * E0!r}', f'soil1.winkler={K0 / 3!r}'])
             for c in TWO]
    starts = [_cfg(c + ['sensors.names=[d_mid, s1_mid]'], base) for c in TWO]
    return starts, _measure(truth, seed)


def test_a_full_update_gives_the_same_estimates_both_ways(batches):
    # a deck 10 % softer and a slab-1 foundation 3x softer than the start
    starts, meas = _two_crossings([])
    est = _estimates_agree(starts, meas, ['deck.modulus', 'soil1.winkler'], workers=1,
                           max_iterations=6, rescue=False)
    assert est.values['deck.modulus'] == pytest.approx(0.9 * E0, rel=0.03)
    assert batches and max(batches) == 2          # the two crossings of each point together


@pytest.mark.parametrize('extra', [['soil.tensionless=true'], ['solver.coupling=iterated']],
                         ids=['tensionless', 'iterated'])
def test_runs_the_batched_kernel_does_not_cover_fall_back_to_one_by_one(extra, batches):
    starts, meas = _two_crossings(extra)
    est = _estimates_agree(starts, meas, ['deck.modulus'], workers=1, max_iterations=3,
                           smooth_s=0.0, rescue=False)
    assert est.values['deck.modulus'] == pytest.approx(0.9 * E0, rel=0.05)
    assert not batches                            # every run alone, inside its unit


def test_a_vehicle_key_shares_the_structure_of_its_jacobian_column(batches):
    truth = [_cfg(['vehicles.hl93.speed=27'])]
    starts = [_cfg(['sensors.names=[d_mid, s1_mid]'])]
    est = _estimates_agree(starts, _measure(truth, 2), ['vehicles.hl93.speed'],
                           workers=1, max_iterations=6, smooth_s=0.0, rescue=False)
    assert est.values['vehicles.hl93.speed'] == pytest.approx(27.0, rel=0.01)
    assert batches and max(batches) == 2          # the trial point and its perturbation


@pytest.mark.integration
def test_a_pool_gets_units_and_gives_the_same_predictions():
    cfgs = [_cfg(c) for c in CROSSINGS] + [_cfg(CROSSINGS[0], ['deck.modulus=3.3e10'])]
    jobs = [(c, _t(c), ('d_mid', 's1_acc')) for c in cfgs]
    with Runner(2, batched=True) as runner:
        got = runner.map(jobs)
        again = runner.map(jobs[:3])         # one unit, split over the two workers
    for job, g in zip(jobs, got):
        _assert_close(g, predict(*job))
    for g, h in zip(got, again):
        _assert_close(h, g)
