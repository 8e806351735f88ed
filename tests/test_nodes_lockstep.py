"""
The live twin in lockstep reproduces the in-process run of the same scheme.

Each test launches the real nodes (bridge, truck(s), monitor) as processes with
``vbi-twin launch`` on this machine only (LOCALHOST discovery, the session's ROS domain) and
compares what the monitor reports with ``simulate()`` of the same configuration.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from vbi_twin.core.simulate import SUMMARY_KEYS
from vbi_twin.core.simulate import simulate
from vbi_twin.io.config_files import load_config

ROOT = Path(__file__).resolve().parents[1]
YANG = str(ROOT / 'config' / 'yang2004.yaml')
CASE = str(ROOT / 'config' / 'la_son_tuy_loan.yaml')
PLATOON = """
/**:
  ros__parameters:
    vehicles:
      names: [lead, middle, last]
      lead: {preset: hl93, speed: 27.777777777777778, entry_time: 0.0}
      middle: {preset: hl93, speed: 27.777777777777778, entry_time: 0.6}
      last: {preset: hl93, speed: 27.777777777777778, entry_time: 1.2}
"""
REL = 1e-9


def launch(args, domain, timeout=150):
    """Run ``vbi-twin launch ... --json``; return (exit code, result or None, stderr)."""
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--json', '--domain-id',
           str(domain), '--log-level', 'warn', *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    try:
        res = json.loads(proc.stdout)
    except ValueError:
        res = None
    return proc.returncode, res, proc.stderr


def assert_same_run(res, hist_dir, ref):
    """Compare a launched run (JSON and histories) with a Result, to REL relative."""
    summary = ref.summary()
    assert set(SUMMARY_KEYS) == set(summary)
    for key in SUMMARY_KEYS:
        if key == 'wall_s':
            assert res[key] > 0.0
        elif isinstance(summary[key], float):
            assert res[key] == pytest.approx(summary[key], rel=REL, abs=1e-300), key
        else:
            assert res[key] == summary[key], key
    h = np.load(Path(hist_dir) / 'histories.npz')
    assert h['t'].shape == ref.t.shape
    for name in ('deck_mid', 'deck_mid_static', 'deck_moment', 'deck_moment_static',
                 'slab1_mid', 'slab2_mid', 'x', 'contact_force'):
        a, b = h[name], getattr(ref, name)
        scale = max(float(np.max(np.abs(b))), 1e-300)
        assert float(np.max(np.abs(a - b))) <= REL * scale, name


def block(sets):
    """Return ``sets`` with the launch's default coupling (blocks of 20 steps)."""
    return [*sets, 'solver.coupling=block', 'solver.block_steps=20']


@pytest.mark.parametrize('K', [1, 20])
def test_lockstep_sprung_mass_equals_simulate(ros_domain_id, tmp_path, K):
    """K = 1 steps per exchange is the staggered scheme of ``vbi-twin crossing``."""
    sets = ['solver.free_vibration=0.2']
    rc, res, err = launch(['--config', YANG, '--set', sets[0], '--coupling', 'block',
                           '--set', f'solver.block_steps={K}', '--out', str(tmp_path)],
                          ros_domain_id)
    assert rc == 0, err
    ref = simulate(load_config(YANG, [*sets, 'solver.coupling=staggered'] if K == 1
                               else block(sets)))
    assert_same_run(res, tmp_path, ref)
    tw = res['twin']
    assert tw['complete'] and tw['mode'] == 'lockstep' and tw['steps_per_exchange'] == K
    assert tw['dropped'] == [] and not any(tw['rejected'].values())
    assert res['config']['deck']['span'] == 25.0
    assert len(tw['crossings']) == 1 and tw['crossings'][0]['complete']
    # one crossing: its 1+IM is the whole run's
    assert tw['crossings'][0]['impact_factor'] == pytest.approx(res['impact_factor'], rel=1e-15)
    # an exchange with the truck only while it is on the beam (x <= 25 m + margin at 10 m/s):
    # the steps of free vibration after it has left need no round trip; whole blocks of K
    # steps, one round trip each
    on_beam = int((25.0 + 0.5 + 4 * 10.0 * 1e-3) / (10.0 * 1e-3))
    assert tw['steps_exchanged'] == K * tw['round_trip_ms']['n']
    assert on_beam - 2 <= tw['steps_exchanged'] <= on_beam + 2 * K < res['steps']
    nodes = tw['nodes']
    assert set(nodes) == {'vbi_bridge', 'vbi_truck_0', 'vbi_monitor'}
    assert all(n['exit_code'] == 0 for n in nodes.values()), (nodes, err)
    # each node's CPU time over the run (start-up excluded): positive, and no more than its
    # threads could have used in the wall time of the whole launch
    assert all(0.0 < n['cpu_s'] < 10.0 * res['wall_s'] + 60.0 for n in nodes.values()), nodes
    midspans = np.loadtxt(tmp_path / 'midspans.csv', delimiter=',', skiprows=1)
    assert midspans.shape == (res['steps'] + 1, 7)


def test_lockstep_platoon_on_two_truck_nodes_equals_simulate(ros_domain_id, tmp_path):
    platoon = tmp_path / 'platoon.yaml'
    platoon.write_text(PLATOON)
    sets = ['deck.n_elements=10', 'slab.n_elements=4', 'solver.free_vibration=0.2']
    args = ['--config', CASE, '--config', str(platoon), '--trucks', '2', '--out',
            str(tmp_path / 'out')]
    for s in sets:
        args += ['--set', s]
    rc, res, err = launch(args, ros_domain_id)
    assert rc == 0, err
    cfg = load_config([CASE, str(platoon)], block(sets))
    assert [v.name for v in cfg.vehicles] == ['lead', 'middle', 'last']
    ref = simulate(cfg)
    assert_same_run(res, tmp_path / 'out', ref)
    tw = res['twin']
    assert tw['truck_nodes'] == {'vbi_truck_0': ['lead', 'middle'], 'vbi_truck_1': ['last']}
    assert tw['complete']
    # the three trucks are on the 33 m deck together part of the time: one crossing event
    assert len(tw['crossings']) == 1
    assert tw['crossings'][0]['vehicles'] == ['last', 'lead', 'middle']


TWO_APART = """
/**:
  ros__parameters:
    vehicles:
      names: [early, late]
      early: {preset: sprung_mass, speed: 10.0, start_gap: 0.0,
              axles: {offset: [0.0], body_mass: [1200.0], wheel_mass: [0.0],
                      stiffness: [500000.0], damping: [0.0]}}
      late: {preset: sprung_mass, speed: 12.5, start_gap: 1.0, entry_time: 3.0,
             axles: {offset: [0.0], body_mass: [2400.0], wheel_mass: [0.0],
                     stiffness: [800000.0], damping: [0.0]}}
"""


def crossing_windows(ref, deck, free_vibration):
    """Crossings of a Result computed here independently: (start, end) step pairs."""
    on = np.any((ref.x >= deck[0]) & (ref.x <= deck[1]), axis=1)
    dt = ref.t[1] - ref.t[0]
    out, start, last = [], None, None
    for k, flag in enumerate(on):
        if flag:
            start = k if start is None else start
            last = k
        elif start is not None and (k - last) * dt >= free_vibration - 0.5 * dt:
            out.append((start, k))
            start = None
    if start is not None:
        out.append((start, len(on) - 1))
    return out


def test_lockstep_two_crossings_match_simulate(ros_domain_id, tmp_path):
    two = tmp_path / 'two.yaml'
    two.write_text(TWO_APART)
    sets = ['solver.free_vibration=0.2']
    rc, res, err = launch(['--config', YANG, '--config', str(two), '--set', sets[0]],
                          ros_domain_id)
    assert rc == 0, err
    cfg = load_config([YANG, str(two)], block(sets))
    ref = simulate(cfg)
    windows = crossing_windows(ref, (0.0, 25.0), 0.2)
    crossings = res['twin']['crossings']
    assert len(windows) == len(crossings) == 2
    for (k0, k1), c in zip(windows, crossings):
        seg = slice(k0, k1 + 1)
        value = np.max(np.abs(ref.deck_mid[seg])) / np.max(np.abs(ref.deck_mid_static[seg]))
        assert c['impact_factor'] == pytest.approx(value, rel=REL)
        assert (c['start_s'], c['end_s']) == pytest.approx((ref.t[k0], ref.t[k1]), abs=1e-12)
        assert c['complete']
    assert [c['vehicles'] for c in crossings] == [['early'], ['late']]
    assert res['impact_factor'] == pytest.approx(ref.impact_factor, rel=REL)


def test_first_launch_on_a_fresh_install_drops_nobody(ros_domain_id, tmp_path, capsys):
    """
    With an empty numba cache (a fresh install) the first launch completes.

    The kernels compile once, before the nodes start; compiled in the first step instead, they
    kept the truck node silent for longer than the 2 s truck timeout and the bridge dropped it.
    With no coupling options, ``launch`` and ``crossing`` give the same numbers (one default).
    """
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / 'numba_cache'))
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--json', '--domain-id',
           str(ros_domain_id), '--log-level', 'warn', '--config', YANG,
           '--set', 'solver.free_vibration=0.2']
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, check=False,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    assert 'compiled the numerical kernels' in proc.stderr
    res = json.loads(proc.stdout)
    tw = res['twin']
    assert tw['dropped'] == [] and tw['complete'], proc.stderr
    assert any((tmp_path / 'numba_cache').rglob('*.nbi'))
    from vbi_twin import cli
    assert cli.main(['crossing', '--json', '--config', YANG,
                     '--set', 'solver.free_vibration=0.2']) == 0
    inproc = json.loads(capsys.readouterr().out)
    for key in ('impact_factor', 'impact_factor_moment', 'deck_midspan_min_m'):
        assert res[key] == pytest.approx(inproc[key], rel=1e-9), key
    assert tw['steps_per_exchange'] == 20
