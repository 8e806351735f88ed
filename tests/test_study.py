"""
Parametric studies: planning, running (serial and process pool), CSVs, figures, bad input.

The studies run with short, coarse models (10 deck elements, 0.2 s of free vibration) so that
the whole file stays within a few tens of seconds; the full studies are in benchmarks/.
"""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from vbi_twin.core import newmark
from vbi_twin.core import parametric as study
from vbi_twin.core.parametric import run as study_run
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.foundation import foundation_for
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import initial_state, simulate
from vbi_twin.core.validation import yang_config
from vbi_twin.study import runner
from helpers import run_cli

#: Short runs of the case study for the tests.
FAST = ('--set', 'deck.n_elements=10', '--set', 'solver.free_vibration=0.2')
FAST_CFG = with_overrides(VbiConfig(), {'deck.n_elements': 10, 'solver.free_vibration': 0.2})

#: Yang et al. (2004) beam under a moving force at 10 m/s: Fryba series peak / P L^3 / 48 EI
#: (Fryba's 100-mode series, independent of our code).
YANG_DAF = 1.277637e-3 / 1.161222e-3


def read_rows(path):
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))


def test_log_grid_keeps_decades_exact():
    vals = study.grid(1e5, 1e8, 13, True)
    assert len(vals) == 13
    assert vals[0] == 1e5 and vals[4] == 1e6 and vals[8] == 1e7 and vals[-1] == 1e8
    assert all(b > a for a, b in zip(vals, vals[1:]))
    assert study.grid(3.0, 12.0, 19, False)[2] == pytest.approx(4.0)


@pytest.mark.parametrize('text', ['1e8:1e5', '1e5:1e5', '3,2,5', '', 'a:b', '1:2:1', '0:1e8'])
def test_bad_values_raise(text):
    with pytest.raises(ConfigError):
        study.parse_values(text, study.SPECS['soil-modulus'])


@pytest.mark.parametrize('text', ['0', '-40', '40,0', '', 'fast', '40,40'])
def test_bad_speeds_raise(text):
    with pytest.raises(ConfigError):
        study.parse_speeds(text)


def test_plan_has_one_case_per_combination_and_chunks_share_structures():
    plan = study.plan_study('soil-modulus', FAST_CFG, (60.0, 100.0), (1e5, 1e6, 1e8),
                            depths=(1.0, 2.0))
    names = [v.name for v in plan.variants]
    assert names[0] == study.soil_label(FAST_CFG) and len(set(names)) == len(names)
    grid = plan.grid_cases
    combos = {(c.variant, c.value, c.speed_kmh) for c in grid}
    assert len(combos) == len(grid) == len(names) * 3 * 2
    for c in grid:
        assert c.config.vehicles[0].speed == c.speed_kmh / 3.6
        assert c.config.soil.modulus == c.value
    assert [c.value for c in plan.cases if c.history] == [1e6, 1e8]  # nearest to 1, 10, 100 MPa
    chunks = study.plan_chunks(plan.cases, 2)
    assert sorted(i for ch in chunks for i in ch) == list(range(len(plan.cases)))
    for ch in chunks:
        assert len({study.structure_key(plan.cases[i].config) for i in ch}) == 1
    # every (variant, value) structure is shared by its speeds: fewer chunks than cases
    assert len(chunks) < len(plan.cases)


def test_unloaded_springs_ring_as_the_newmark_recurrence_of_the_body():
    """The 'dropped' start: a body released off equilibrium on rigid road, one-DOF Newmark."""
    cfg = with_overrides(yang_config('sprung_mass', free_vibration=0.1),
                         {'vehicles.0.start_gap': 5.0})
    model = build_model(cfg)
    mv, _, kv = model.fleet.veh[0, :3]
    w = model.fleet.static_loads[0]
    d = mv * cfg.solver.gravity / kv                  # springs unloaded: body 'd' above
    res = simulate(cfg, model, initial=initial_state(model, np.array([d])))
    dt, beta, gamma = cfg.solver.dt, newmark.BETA, newmark.GAMMA
    n = int(0.4 / dt)                                 # still on rigid road (5 m at 10 m/s)
    z, v, a = d, 0.0, -kv * d / mv                    # released at rest, consistent a
    expected = [w]
    for _ in range(n - 1):                            # M z'' + k z = 0, written out here
        z1 = (mv * (z / (beta * dt ** 2) + v / (beta * dt) + (0.5 / beta - 1.0) * a)
              / (kv + mv / (beta * dt ** 2)))
        a1 = (z1 - z) / (beta * dt ** 2) - v / (beta * dt) - (0.5 / beta - 1.0) * a
        v = v + dt * ((1.0 - gamma) * a + gamma * a1)
        z, a = z1, a1
        expected.append(w + mv * a)
    np.testing.assert_allclose(res.contact_force[:n, 0], expected, rtol=0, atol=1e-9 * w)
    assert expected[150] > 1.9 * w                    # it rings: half a period on, about 2 W
    np.testing.assert_allclose(res.deck_mid[:n], 0.0, atol=0.0)


def test_start_on_slab_puts_the_rear_axle_at_the_slab_end():
    model = study_run._shifted_start(build_model(FAST_CFG))
    assert np.min(model.fleet.kin[:, 0]) == pytest.approx(0.0)
    assert np.max(model.fleet.kin[:, 0]) == pytest.approx(8.6)


def test_speed_study_yang_moving_force_daf():
    plan = study.plan_study('speed', FAST_CFG, values=(36.0,))
    results, info = runner.run_cases(plan.cases)
    rows = {r.row['variant']: r.row for r in results}
    assert info.mode == 'serial' and len(rows) == 3
    mf = rows['Yang beam, moving force']
    assert mf['speed_ms'] == pytest.approx(10.0, rel=1e-12)
    assert mf['impact_factor'] == pytest.approx(YANG_DAF, rel=1e-3)
    assert rows['Yang beam, sprung mass']['impact_factor'] > 1.0


def test_reduced_soil_modulus_study_end_to_end(tmp_path):
    code, out, err = run_cli('study', 'soil-modulus', '--values', '1e5,1e6,1e7,1e8',
                             '--speeds', '60,100', '--depths', '1', *FAST, '--jobs', '1',
                             '--out', tmp_path, '--quiet')
    assert code == 0, err
    rows = read_rows(tmp_path / 'soil-modulus.csv')
    variants = list(dict.fromkeys(r['variant'] for r in rows))
    assert variants[0] == study.soil_label(FAST_CFG)
    assert len(variants) == 3  # given (Vesic H=1), Vlasov H=1, Vlasov with k_s from E_s
    assert len(rows) == len(variants) * 4 * 2
    assert len({(r['variant'], r['value'], r['speed_kmh']) for r in rows}) == len(rows)
    for var in variants:
        for v in ('60.0', '100.0'):
            vals = [float(r['value']) for r in rows if r['variant'] == var and r['speed_kmh'] == v]
            assert vals == sorted(vals) and len(vals) == 4
    for r in rows:
        assert float(r['impact_factor']) >= 1.0
        assert float(r['impact_factor_moment']) > 0.9
        assert float(r['deck_midspan_min_m']) < float(r['deck_midspan_static_min_m']) < 0.0
        assert float(r['contact_force_min_N']) < float(r['contact_force_max_N'])
        assert r['lift_off'] in ('true', 'false')
        assert float(r['speed_ms']) == pytest.approx(float(r['speed_kmh']) / 3.6)
    first = rows[0]
    cfg = with_overrides(FAST_CFG, {'soil.modulus': float(first['value'])})
    assert float(first['winkler_Pa']) == foundation_for(cfg.slab, cfg.soil).winkler
    # softer soil, larger slab deflection
    soft = [r for r in rows if r['variant'] == variants[0] and r['speed_kmh'] == '100.0']
    assert float(soft[0]['slab1_midspan_min_m']) < float(soft[-1]['slab1_midspan_min_m'])
    for name in ('soil-modulus.png', 'soil-modulus_history.png', 'soil-modulus_mappings.png',
                 'soil-modulus_moment.png'):
        assert (tmp_path / name).stat().st_size > 20000, name
    hist = read_rows(tmp_path / 'soil-modulus_history.csv')
    assert {'t_s', 'deck_mid_m@1e+06', 'slab1_mid_m@1e+08'} <= set(hist[0])
    report = (tmp_path / 'REPORT.md').read_text()
    assert "Our numbers beside the paper's" in report
    assert 'reproduces the paper\'s trends best' in report
    assert 'mapping used for the studies' in report


def test_serial_and_process_pool_give_identical_csvs(tmp_path):
    args = ('study', 'shear-stiffness', '--values', '1e5:1e8:4', '--speeds', '80,120', *FAST,
            '--quiet', '--no-plots')
    code1, _, err1 = run_cli(*args, '--jobs', '1', '--out', tmp_path / 'serial')
    code2, _, err2 = run_cli(*args, '--jobs', '2', '--out', tmp_path / 'pool')
    assert code1 == 0 and code2 == 0, err1 + err2
    for name in ('shear-stiffness.csv', 'shear-stiffness_history.csv'):
        a = (tmp_path / 'serial' / name).read_bytes()
        b = (tmp_path / 'pool' / name).read_bytes()
        assert a == b, name
    rows = read_rows(tmp_path / 'serial' / 'shear-stiffness.csv')
    assert [float(r['value']) for r in rows[::2]] == list(study.grid(1e5, 1e8, 4, True))
    assert all(float(r['shear_N']) == float(r['value']) for r in rows)


def test_results_do_not_depend_on_chunking():
    plan = study.plan_study('slab-length', FAST_CFG, (80.0,), (3.0, 9.0))
    serial, _ = runner.run_cases(plan.cases, jobs=1)
    pooled, info = runner.run_cases(plan.cases, jobs=2)
    assert info.mode == 'processes' and info.workers == 2
    assert [r.row for r in serial] == [r.row for r in pooled]
    assert [r.index for r in pooled] == list(range(len(plan.cases)))


def test_serial_runs_limit_blas_once_per_batch_not_per_case(monkeypatch):
    entered = []
    real = runner.single_threaded_blas

    def counting():
        entered.append(1)
        return real()

    monkeypatch.setattr(runner, 'single_threaded_blas', counting)
    plan = study.plan_study('slab-length', FAST_CFG, (80.0,), (3.0, 9.0))
    results, info = runner.run_cases(plan.cases, jobs=1)
    assert info.mode == 'serial' and len(results) == len(plan.cases) > 2
    assert len(entered) == 1


def test_roughness_statistics():
    plan = study.plan_study('roughness', FAST_CFG, (80.0,), seeds=3, classes=('C',))
    results, _ = runner.run_cases(plan.cases)
    rows = [r.row for r in results]
    assert [r['variant'] for r in rows] == ['smooth', 'class C', 'class C', 'class C']
    assert [r['seed'] for r in rows] == [-1, 0, 1, 2]
    im = [r['impact_factor'] for r in rows[1:]]
    assert len(set(im)) == 3  # the seeds give different profiles
    summ = {s['variant']: s for s in study.roughness_summary(rows)}
    assert summ['class C']['runs'] == 3
    assert summ['class C']['mean'] == pytest.approx(np.mean(im))
    assert summ['class C']['p95'] == pytest.approx(np.percentile(im, 95))
    assert summ['smooth']['mean'] == rows[0]['impact_factor']


def test_mapping_metrics_of_a_synthetic_curve():
    xs = study.grid(1e5, 1e8, 13, True)
    rows = [{'variant': 'v', 'speed_kmh': 100.0, 'value': x,
             'impact_factor': 1.05 - 0.03 / (1 + math.exp(-3 * (math.log10(x) - 7)))}
            for x in xs]
    m = study.mapping_metrics(rows, 'v')
    assert m.monotone[100.0] == 1.0
    assert 0.8 < m.band_fraction[100.0] < 1.0
    assert m.e_half[100.0] == pytest.approx(10 ** 6.97, rel=0.05)  # halfway between the ends
    assert m.amplitude[100.0] == pytest.approx(0.03, abs=2e-3)
    assert m.amplitude_error == 0.0


@pytest.mark.parametrize('argv', [
    ('study', 'soil-modulos'),
    ('study', 'soil-modulus', '--values', '1e8:1e5'),
    ('study', 'soil-modulus', '--values', '1e5:1e5'),
    ('study', 'slab-length', '--values', '12,3'),
    ('study', 'soil-modulus', '--speeds', '0'),
    ('study', 'soil-modulus', '--speeds=-40,60'),
    ('study', 'speed', '--values', '20:0'),
    ('study', 'soil-modulus', '--jobs', '0'),
    ('study', 'all', '--values', '1,2'),
    ('study', 'roughness', '--classes', 'Z'),
    ('study', 'soil-modulus', '--set', 'soil.mapping=magic'),
])
def test_bad_input_exits_2(argv, tmp_path):
    code, out, err = run_cli(*argv, '--out', tmp_path, '--quiet')
    assert code == 2
    assert err.strip()
    assert not (tmp_path / 'REPORT.md').exists()


def test_csv_round_trip(tmp_path):
    rows = [{'a': 1, 'b': 0.1 + 0.2, 'c': True, 'd': 'x,y'}, {'a': 2, 'b': math.nan}]
    p = runner.write_csv(tmp_path / 'r.csv', rows)
    back = runner.read_csv(p)
    assert back[0] == {'a': 1, 'b': 0.1 + 0.2, 'c': True, 'd': 'x,y'}
    assert math.isnan(back[1]['b']) and back[1]['c'] == ''
    assert Path(p).read_text().splitlines()[0] == 'a,b,c,d'


@pytest.mark.parametrize('study_name, value', [('soil-modulus', 1e7), ('settlement', 0.01)])
def test_history_speed_defaults_to_the_base_vehicle_and_refuses_a_non_positive_one(study_name,
                                                                                   value):
    base = with_overrides(VbiConfig(), {'vehicles.0.speed': 25.0})
    keys = dict(speeds_kmh=(60.0,), values=(value,), mappings=False, voids=(0.0,),
                slab_lengths=(6.0,))
    plan = study.plan_study(study_name, base, **keys)
    assert plan.history_speed_kmh == pytest.approx(90.0, abs=1e-9)      # 25 m/s
    given = study.plan_study(study_name, base, history_speed_kmh=45.0, **keys)
    assert given.history_speed_kmh == 45.0
    assert any(c.history and c.speed_kmh == 45.0 for c in given.cases)
    for bad in (0.0, -10.0):
        with pytest.raises(ConfigError, match='--history-speed'):
            study.plan_study(study_name, base, history_speed_kmh=bad, **keys)
