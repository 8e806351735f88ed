"""Configuration validation, YAML files and the vbi-twin command."""

import dataclasses
import json
from pathlib import Path

import pytest

from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.foundation import foundation_for, vesic_modulus, vlasov_constants
from vbi_twin.io.config_files import from_params, load_config, to_params
from helpers import run_cli

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_case_study_file_is_the_default_case():
    cfg = load_config(CONFIG / 'la_son_tuy_loan.yaml')
    ref = VbiConfig()
    assert cfg.deck == ref.deck and cfg.slab == ref.slab and cfg.soil == ref.soil
    assert cfg.vehicles[0].preset == 'hl93'
    assert cfg.vehicles[0].speed == pytest.approx(100 / 3.6)


def test_params_round_trip():
    cfg = load_config([CONFIG / 'yang2004.yaml'])
    assert from_params(to_params(cfg)) == cfg
    assert all(not isinstance(v, dict) for v in to_params(cfg).values())


@pytest.mark.parametrize('override, key', [
    ('deck.span=-1', 'deck.span'),
    ('deck.spam=3', 'deck.spam'),
    ('deck.n_elements=41', 'deck.n_elements'),
    ('deck.n_elements=4.5', 'deck.n_elements'),
    ('deck.modulus=stiff', 'deck.modulus'),
    ('vehicles.0.speed=0', 'vehicles.hl93.speed'),
    ('solver.dt=0.01', 'solver.dt'),
    ('slab.theory=plate', 'slab.theory'),
    ('soil.mapping=magic', 'soil.mapping'),
])
def test_bad_values_name_the_key(override, key):
    with pytest.raises(ConfigError) as info:
        load_config(CONFIG / 'la_son_tuy_loan.yaml', [override])
    assert info.value.key == key
    code, out, err = run_cli('crossing', '--config', str(CONFIG / 'la_son_tuy_loan.yaml'),
                             '--set', override)
    assert code == 2 and key in err and out == ''


def test_time_step_must_resolve_the_vehicle():
    with pytest.raises(ConfigError, match='solver.dt'):
        from vbi_twin.core.model import build_model
        build_model(load_config(None, ['vehicles.0.preset=custom',
                                       'vehicles.0.axles={stiffness: [1.0e+10], '
                                       'body_mass: [10.0]}']))


def test_with_overrides_and_unknown_key():
    cfg = with_overrides(VbiConfig(), {'slab.length': 9.0, 'vehicles.0.speed': 20.0})
    assert cfg.slab.length == 9.0 and cfg.vehicles[0].speed == 20.0
    with pytest.raises(ConfigError):
        with_overrides(VbiConfig(), {'slab.lenght': 9.0})


def test_soil_mappings_closed_forms():
    cfg = VbiConfig()
    ei = cfg.slab.modulus * cfg.slab.inertia
    k = vesic_modulus(1e8, 0.3, 12.0, ei)
    assert k == pytest.approx(0.65 * (1e8 * 12 ** 4 / ei) ** (1 / 12) * 1e8 / 0.91)
    kv, ksv = vlasov_constants(1e8, 0.3, 12.0, 2.0)
    assert kv == pytest.approx(12 * 1e8 * 0.7 / (1.3 * 0.4 * 2.0))
    assert ksv == pytest.approx(12 * 1e8 / 2.6 * 2.0 / 3)
    fd = foundation_for(cfg.slab, cfg.soil)
    assert fd.shear == 1e7 and fd.mass == pytest.approx(12 * 2000 * 1.0 / 3)
    fd2 = foundation_for(cfg.slab, dataclasses.replace(cfg.soil, mapping='vlasov',
                                                       shear_stiffness=None, depth=2.0))
    assert fd2.winkler == pytest.approx(kv) and fd2.shear == pytest.approx(ksv)


def test_crossing_json_keys(tmp_path):
    code, out, _ = run_cli('crossing', '--config', str(CONFIG / 'yang2004.yaml'), '--json',
                           '--out', str(tmp_path))
    assert code == 0
    data = json.loads(out)
    for key in ('impact_factor', 'impact_factor_moment', 'deck_midspan_min_m',
                'deck_midspan_static_min_m', 't_deck_midspan_min_s', 'slab1_midspan_min_m',
                'slab2_midspan_min_m', 'contact_force_min_N', 'contact_force_max_N', 'lift_off',
                'steps', 'wall_s', 'config'):
        assert key in data
    assert data['deck_midspan_min_m'] < 0 < data['impact_factor']
    assert data['config']['deck']['span'] == 25.0
    lines = (tmp_path / 'midspans.csv').read_text().splitlines()
    assert lines[0].startswith('t_s,deck_mid_m') and len(lines) == data['steps'] + 2
    assert (tmp_path / 'axles.csv').stat().st_size > 1000


def test_config_modes_validate_commands():
    code, out, _ = run_cli('config', '--set', 'slab.length=9')
    assert code == 0 and 'slab.length' in out and '*' in out
    code, out, _ = run_cli('modes', '--json')
    assert code == 0
    f1 = json.loads(out)['deck']['frequencies_hz'][0]
    cfg = VbiConfig().deck
    ratio = cfg.modulus * cfg.inertia / cfg.mass_per_length
    closed = 3.141592653589793 / (2 * cfg.span ** 2) * ratio ** 0.5
    assert abs(f1 - closed) / closed < 1e-5
    code, out, _ = run_cli('validate', '--json')
    data = json.loads(out)
    assert code == 0 and data['ok'] and len(data['cases']) >= 20


#: A coarse, short case study for the benchmark's three cases.
COARSE = ('--set', 'solver.free_vibration=0.2', '--set', 'deck.n_elements=10',
          '--set', 'slab.n_elements=4')


def test_bench_reports_the_distressed_cases():
    code, out, _ = run_cli('bench', '--repeat', '1', '--json', *COARSE)
    assert code == 0
    data = json.loads(out)
    cases = data['cases']
    assert list(cases) == ['configuration', 'settled 50 mm, linear', 'tensionless, lift-off']
    for name, r in cases.items():
        assert r['steps'] == cases['configuration']['steps']
        assert r['realtime_median'] == pytest.approx(r['sim_s'] / r['wall_median_s'])
        assert r['wall_ratio'] == pytest.approx(
            r['wall_median_s'] / cases['configuration']['wall_median_s'])
    assert cases['configuration']['refactorizations'] is None
    assert cases['settled 50 mm, linear']['refactorizations'] is None
    assert cases['tensionless, lift-off']['refactorizations'] > 0   # the contact changes
    assert cases['settled 50 mm, linear']['impact_factor'] != cases['configuration'][
        'impact_factor']
    code, out, _ = run_cli('bench', '--repeat', '1', *COARSE)
    assert code == 0 and 'refactorizations' in out and 'load average' in out
