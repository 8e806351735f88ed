"""
Check the model against independent references: tables, closed forms, the reference CSV.

Reference numbers are typed in from their sources (paper Table 2; Fryba's moving-force series
and the coupled sprung-mass run of the Yang et al. (2004) case for the paper's validation beam)
or computed by closed forms here; the reference history is the analytic series in vbi_twin/data
(see vbi_twin/data/SOURCES.md).
"""

import math
from pathlib import Path

import numpy as np
import pytest

from vbi_twin.core import validation
from vbi_twin.core.simulate import simulate

CSV = Path(__file__).resolve().parents[1] / 'vbi_twin' / 'data' / \
    'analytic_moving_force_yang2004.csv'

K1 = (0.0, 1e1, 1e2, 1e3, 1e4, 1e5)
CBT_PAPER = (13.9577, 14.3115, 17.1703, 34.5661, 100.9694, 316.5356)   # Matsunaga (1999)
TBT_PAPER = (13.8162, 14.1709, 17.0326, 34.3963, 100.5564, 314.9778)   # Matsunaga (1999)


@pytest.mark.parametrize('k1, cbt', list(zip(K1, CBT_PAPER)))
def test_table2_cbt_row(k1, cbt):
    closed = math.sqrt(math.pi ** 4 * 2.0 + k1)
    assert abs(closed - cbt) / cbt < 1e-5  # the closed form is the table
    ours = validation.foundation_beam_omega(k1, 1.0, 'euler')
    assert abs(ours - closed) / closed < 1e-5


@pytest.mark.parametrize('k1, tbt', list(zip(K1, TBT_PAPER)))
def test_table2_tbt_row(k1, tbt):
    ours = validation.foundation_beam_omega(k1, 1.0, 'timoshenko')
    assert abs(ours - tbt) / tbt < 1e-4


def test_moving_force_against_analytic_series():
    ref = np.loadtxt(CSV, delimiter=',', skiprows=1)
    assert ref.shape[1] == 4
    res = simulate(validation.yang_config('moving_force', free_vibration=1.0))
    w = -res.deck_mid  # reference is downward positive
    peak = float(np.max(w))
    assert abs(peak - 1.277637e-3) / 1.277637e-3 < 1e-3
    assert abs(res.t[int(np.argmax(w))] - 1.310) < 0.003
    n = min(len(ref), len(w))
    assert n >= 3500
    assert np.allclose(res.t[:n], ref[:n, 0])
    assert np.max(np.abs(w[:n] - ref[:n, 2])) < 0.01 * np.max(ref[:, 2])
    # the quasi-static sweep equals the static column of the reference
    assert np.max(np.abs(-res.deck_mid_static[:n] - ref[:n, 3])) < 1e-6 * np.max(ref[:, 3])
    assert abs(res.impact_factor - 1.277637 / 1.161222) < 1e-3


def test_sprung_mass_reference_and_convergence():
    base = simulate(validation.yang_config('sprung_mass', free_vibration=0.0))
    wmin = float(np.min(base.deck_mid))
    assert abs(wmin - (-1.2738e-3)) / 1.2738e-3 < 5e-3
    assert abs(base.t[int(np.argmin(base.deck_mid))] - 1.324) < 0.005
    fine = simulate(validation.yang_config('sprung_mass', n_elements=40, dt=2.5e-4,
                                           free_vibration=0.0))
    # refined mesh and step: the value moves by far less than the tolerance above
    assert abs(np.min(fine.deck_mid) - wmin) / abs(wmin) < 1e-3


def test_static_closed_forms():
    checks = {c.name: c for c in validation.static_checks()}
    assert len(checks) == 4
    for c in checks.values():
        assert c.ok, (c.name, c.reference, c.value)


def test_frequency_closed_forms():
    names = [c for c in validation.frequency_checks() if 'Table 2' not in c.name]
    assert len(names) == 2
    for c in names:
        assert c.rel_error < 1e-5, (c.name, c.reference, c.value)
