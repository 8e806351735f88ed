"""
The monitor's state machine in memory (no ROS): ``/vbi/steps`` blocks and bridge status in.

The blocks are built from an in-process :func:`vbi_twin.core.simulate.simulate` run (the
reference), then damaged as a fault would: blocks lost, a truck dropped, the run cut short.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from vbi_twin.core.config import VbiConfig, VehicleConfig
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.protocol.monitor_side import MonitorSide
from vbi_twin.protocol.step_sequence import BlockSequence, GAP, LATE, TAKE

ROWS = 20


def ids_of(model):
    names = model.fleet.names
    ids, seen = [], {}
    for v in model.fleet.vehicle:
        i = seen.get(int(v), 0)
        seen[int(v)] = i + 1
        ids.append(f'{names[int(v)]}/{i}')
    return ids


def side(cfg, model, **options):
    return MonitorSide(cfg, model, ids_of(model), list(model.fleet.names),
                       options.pop('limit', 1.33), **options)


def columns(res):
    """Return the monitor's columns of a run: (mid (n, 4), x, f)."""
    mid = np.column_stack([res.deck_mid, res.deck_moment, res.slab1_mid, res.slab2_mid])
    return mid, res.x.copy(), res.contact_force.copy()


def feed(state, mid, x, f, rows=ROWS, skip=(), final=None, status=None):
    """Hand the blocks (but those in ``skip``) to the state, then the bridge's end of run."""
    n = len(mid)
    for b, k0 in enumerate(range(0, n, rows)):
        if b not in skip:
            sl = slice(k0, k0 + rows)
            state.take_block(k0, mid[sl], x[sl], f[sl])
        state.process(now=0.0)
    values = {'state': 'finished', 'step': str(n - 1 if final is None else final)}
    values.update(status or {})
    state.on_bridge_status(values, '', now=0.0)
    state.process(now=0.0)


def on_deck(res, model):
    d0, d1 = model.structure.span('deck')
    return ((res.x >= d0) & (res.x <= d1)).any(axis=1)


def window_if(res, a, b):
    """Deflection 1+IM over steps a .. b - 1 of the reference."""
    return np.abs(res.deck_mid[a:b]).max() / np.abs(res.deck_mid_static[a:b]).max()


def kinds(state, kind):
    return [item for item in state.outbox if item[0] == kind]


@pytest.mark.parametrize('rows', [1, ROWS])
def test_blocks_of_a_run_give_simulates_values(rows):
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    state = side(cfg, model, history=True)
    feed(state, *columns(res), rows=rows)
    out = state.result()
    assert out['complete'] and out['finished'] and out['problems'] == []
    ref = res.summary()
    for key in ('impact_factor', 'impact_factor_moment', 'deck_midspan_min_m',
                'deck_midspan_static_min_m', 't_deck_midspan_min_s', 'deck_moment_max_Nm',
                'deck_moment_static_max_Nm', 'slab1_midspan_min_m', 'contact_force_min_N',
                'contact_force_max_N', 'lift_off', 'steps'):
        assert out[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-15), key
    (c,) = out['crossings']
    assert c['complete'] and c['vehicles'] == ['truck'] and not c['exceeds_limit']
    assert c['impact_factor'] == pytest.approx(res.impact_factor, rel=1e-9)
    np.testing.assert_allclose(np.concatenate(state.history['deck_mid_static']),
                               res.deck_mid_static, rtol=1e-9, atol=1e-15)
    assert [item[0] for item in state.outbox][-1] == 'finished'
    (done,) = kinds(state, 'crossing')
    assert done[1].entry() == c
    running = kinds(state, 'impact')
    assert running and running[-1][2] == pytest.approx(c['impact_factor'], rel=1e-12)


def test_gap_in_a_crossing_stops_it_and_is_never_an_exceedance():
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    deck = on_deck(res, model)
    start = int(np.argmax(deck))
    lost = start // ROWS + 10
    k_gap = lost * ROWS
    assert deck[k_gap:k_gap + ROWS].all()
    state = side(cfg, model, limit=0.5)
    feed(state, *columns(res), skip={lost})
    out = state.result()
    assert out['gap_steps'] == ROWS and state.rejected['out_of_order'] == 0
    (c,) = out['crossings']
    assert not c['complete'] and not c['exceeds_limit']
    assert c['incomplete_reason'] == f'{ROWS} steps missing ({k_gap}..{k_gap + ROWS - 1})'
    assert c['applied_end_s'] == pytest.approx((k_gap - 1) * model.dt)
    assert c['impact_factor'] == pytest.approx(window_if(res, start, k_gap), rel=1e-9)
    assert f'{ROWS} step(s) missing on /vbi/steps' in out['problems']


def test_resync_after_the_first_blocks_are_missing():
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    assert not on_deck(res, model)[:2 * ROWS].any()
    state = side(cfg, model)
    feed(state, *columns(res), skip={0, 1})
    out = state.result()
    assert out['gap_steps'] == 2 * ROWS and not out['complete']
    (c,) = out['crossings']
    assert c['complete'] and c['impact_factor'] == pytest.approx(res.impact_factor, rel=1e-9)


def test_truck_dropped_by_the_bridge_status():
    cfg = VbiConfig(vehicles=(VehicleConfig(name='truck_a'),
                              VehicleConfig(name='truck_b', entry_time=0.4)))
    model = build_model(cfg)
    res = simulate(cfg, model)
    mid, x, f = columns(res)
    start = int(np.argmax(on_deck(res, model)))
    k_drop = start + int(0.6 / model.dt)
    axles_a = np.flatnonzero(model.fleet.vehicle == 0)
    x[k_drop:, axles_a] = np.nan
    f[k_drop:, axles_a] = np.nan
    mid[k_drop:, 0] *= 3.0                 # not the platoon's response any more
    state = side(cfg, model, limit=1.0)
    # the drop is on the bridge's status before the monitor has the blocks
    state.on_bridge_status({'state': 'running', 'step': str(k_drop),
                            'dropped/truck_a': str(k_drop - 1)}, '', now=0.0)
    feed(state, mid, x, f)
    out = state.result()
    assert out['dropped'] == {'truck_a': k_drop - 1}
    (c,) = out['crossings']
    assert not c['complete'] and not c['exceeds_limit']
    assert c['incomplete_reason'] == f'truck truck_a dropped after step {k_drop - 1}'
    assert c['impact_factor'] == pytest.approx(window_if(res, start, k_drop), rel=1e-9)
    assert out['impact_factor'] == pytest.approx(window_if(res, 0, k_drop), rel=1e-9)
    level, message, values = state.diagnostics()
    assert level == 'warn' and values['incomplete_crossings'] == 1
    assert values['dropped_trucks'] == 'truck_a' and 'above' not in message


def test_run_ending_mid_crossing():
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    deck = on_deck(res, model)
    start = int(np.argmax(deck))
    end = (start // ROWS + 5) * ROWS - 1          # the last step of a block on the deck
    assert deck[end]
    mid, x, f = (a[:end + 1] for a in columns(res))
    state = side(cfg, model)
    feed(state, mid, x, f, final=end)
    out = state.result()
    assert out['steps'] == end and out['gap_steps'] == 0
    (c,) = out['crossings']
    assert not c['complete'] and c['incomplete_reason'] == 'the run ended during the crossing'
    assert c['impact_factor'] == pytest.approx(window_if(res, start, end + 1), rel=1e-9)
    assert not out['complete'] and '1 incomplete crossing(s)' in out['problems']


def test_missing_last_steps_are_given_up_after_the_grace():
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    mid, x, f = columns(res)
    n = len(mid)
    state = side(cfg, model, finish_grace=5.0)
    k_cut = (n // ROWS - 2) * ROWS
    state.take_block(0, mid[:k_cut], x[:k_cut], f[:k_cut])
    state.on_bridge_status({'state': 'finished', 'step': str(n - 1)}, '', now=100.0)
    state.process(now=100.0)
    state.poll(now=104.0)
    assert not state.finished
    state.poll(now=105.5)
    out = state.result()
    assert state.finished and out['gap_steps'] == n - k_cut
    assert f'{n - k_cut} step(s) missing on /vbi/steps' in out['problems']


def test_bridge_failure_and_rejections():
    cfg = VbiConfig()
    model = build_model(cfg)
    state = side(cfg, model)
    state.on_bridge_status({'state': 'finished'}, '', now=0.0)        # no step: refused
    state.on_bridge_status({'state': 'running', 'dropped/truck': 'x'}, '', now=0.0)
    assert state.bridge_final is None and not state.dropped and state.rejected['malformed'] == 2
    state.on_bridge_status({'state': 'failed', 'step': '1', 'rejected/non_finite': '3'},
                           'deck diverged', now=0.0)
    n = len(state.ids)
    rows = np.zeros((2, 4)), np.full((2, n), -50.0), np.ones((2, n))
    state.take_block(0, *rows)
    state.process(now=0.0)
    state.take_block(model.n_steps, *rows)         # beyond the run's last step
    out = state.result()
    assert state.finished and 'the bridge failed: deck diverged' in out['problems']
    assert out['bridge_rejected'] == {'non_finite': 3} and out['rejected']['out_of_order'] == 1
    assert any('rejected a message on /vbi/bridge/status: malformed: ' in item[2]
               for item in kinds(state, 'log'))
    assert state.diagnostics()[0] == 'error'


def test_traffic_names_and_loads():
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    state = side(cfg, model, traffic=True)
    loads = model.fleet.static_loads
    all_axles = np.arange(len(state.ids))
    state.on_admission({'step': 0, 'slot': 0, 'vehicle': 'wim-17'})
    state.on_admission({'step': 0, 'slot': 5, 'vehicle': 'x'})           # no such slot
    assert state.on_loads(0, all_axles, loads) is None
    assert state.on_loads(0, all_axles, loads) is not None               # not after step 0
    mid, x, f = columns(res)
    state.take_block(0, mid, x, f)
    state.process(now=0.0)
    assert state.next_k == 1                      # the loads of step 1 on are not known yet
    assert state.on_loads(len(mid) - 1, all_axles, loads) is None
    state.on_bridge_status({'state': 'finished', 'step': str(len(mid) - 1)}, '', now=0.0)
    state.process(now=0.0)
    out = state.result()
    assert state.rejected['malformed'] == 1
    (c,) = out['crossings']
    assert c['vehicles'] == ['wim-17']
    assert c['impact_factor'] == pytest.approx(res.impact_factor, rel=1e-9)


# --- the block sequence -------------------------------------------------------------------------
def test_block_sequence_takes_later_blocks_across_a_gap():
    seq = BlockSequence(last=200)
    assert seq.take(0, 20) == (TAKE, 0)
    assert seq.take(60, 20) == (GAP, 20)           # 20 .. 59 missing
    assert seq.passable(20) is None                # not confirmed yet
    assert seq.take(40, 20) == (LATE, 80)          # not the start of the gap: refused
    assert seq.take(80, 5) == (TAKE, 80)           # continues: the gap is confirmed
    assert seq.gaps == {20: 60} and seq.next == 85
    assert seq.passable(20) == 60 and seq.passable(20) is None
    assert seq.take(190, 20) == (LATE, 85)         # beyond the run's last step


def test_block_sequence_a_stray_later_block_costs_only_its_own_steps():
    seq = BlockSequence(last=10**6)
    assert seq.take(0, 20) == (TAKE, 0)
    assert seq.take(5000, 20) == (GAP, 20)         # a stray block far ahead
    for k0 in range(20, 5000, 20):                 # the real ones fill the gap
        assert seq.take(k0, 20) == (TAKE, 5020)
    assert seq.gaps == {} and seq.passable(20) is None
    assert seq.take(5000, 20)[0] == LATE and seq.take(5020, 20)[0] == TAKE


def test_the_monitor_side_runs_without_ros():
    code = ('import sys\n'
            'for name in ("rclpy", "std_msgs", "diagnostic_msgs", "sensor_msgs"):\n'
            '    sys.modules[name] = None\n'
            'import vbi_twin.protocol.monitor_side, vbi_twin.core.crossings_observed\n'
            'assert not any(m.startswith("vbi_twin.nodes") for m in sys.modules)\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=dict(os.environ), timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr


def test_the_live_crossings_csv_names_the_run_of_each_crossing(tmp_path):
    """The rows of several runs (vbi/reset) in one CSV: the run first, then traffic's columns."""
    import csv
    from vbi_twin.core.crossings import CROSSING_COLUMNS
    from vbi_twin.io.traffic import CrossingCsv
    from vbi_twin.protocol import monitor_report as mr
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    path = tmp_path / 'crossings.csv'
    out = CrossingCsv(path, mr.LIVE_CROSSING_COLUMNS)
    for run in (1, 2):
        state = side(cfg, model)
        feed(state, *columns(res))
        for _, crossing in kinds(state, 'crossing'):
            out.write(mr.live_crossing_row(crossing, run))
    out.close()
    with open(path, newline='') as fh:
        header = next(csv.reader(fh))
        fh.seek(0)
        rows = list(csv.DictReader(fh))
    assert header == ['run', *CROSSING_COLUMNS]
    assert [r['run'] for r in rows] == ['1', '2']
    assert rows[0]['impact_factor'] == rows[1]['impact_factor']
    assert float(rows[0]['impact_factor']) == pytest.approx(res.impact_factor, rel=1e-9)
