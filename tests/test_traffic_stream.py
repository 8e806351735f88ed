"""
Traffic streams: crossings equal simulate(), vehicles leave the model, merging, engines, CLI.

A small corridor keeps the runs short: the 25 m Yang beam (10 elements) between 3 m approach
slabs, 0.2 s of free vibration, vehicles at 20-30 m/s.
"""

import csv
import dataclasses
import json
import logging
from pathlib import Path

import numpy as np
import pytest

from vbi_twin import cli
from vbi_twin.core.config import (AxleConfig, DeckConfig, ProfileConfig, SlabConfig,
                                  SolverConfig, VbiConfig, VehicleConfig)
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.simulate import simulate
from vbi_twin.core.stream import CROSSING_COLUMNS, deck_times, TrafficStream
from vbi_twin.core.traffic import TrafficRecord, vehicles_from_records
from vbi_twin.core.vehicles import build_fleet

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / 'config' / 'traffic' / 'sample_wim.csv'


def _cfg(**solver):
    solver = {'free_vibration': 0.2, 'coupling': 'staggered', **solver}
    return VbiConfig(deck=DeckConfig(span=25.0, area=2.0, inertia=0.12, modulus=2.75e10,
                                     density=2400.0, n_elements=10),
                     slab=SlabConfig(length=3.0, n_elements=4), solver=SolverConfig(**solver))


def _hl93(t, name, **kw):
    return VehicleConfig(entry_time=t, name=name, **kw)


def _simulate(cfg, vehicles):
    return simulate(dataclasses.replace(cfg, vehicles=tuple(vehicles)))


@pytest.mark.parametrize('engine', ['compiled', 'step'])
@pytest.mark.parametrize('entry', [0.0, 0.3705])
def test_single_vehicle_crossing_equals_simulate(engine, entry):
    cfg = _cfg()
    v = _hl93(entry, 'a', speed=25.0)
    ref = _simulate(cfg, [v])
    s = ref.summary()
    stream = TrafficStream(cfg, [v], engine=engine)
    (c,) = list(stream)
    assert c.vehicles == ('a',) and c.complete
    assert c.impact_factor == pytest.approx(ref.impact_factor, rel=1e-12, abs=0)
    assert c.impact_factor_moment == pytest.approx(ref.impact_factor_moment, rel=1e-12, abs=0)
    assert c.deck_midspan_min_m == pytest.approx(s['deck_midspan_min_m'], rel=1e-12)
    assert c.deck_midspan_static_min_m == pytest.approx(s['deck_midspan_static_min_m'],
                                                        rel=1e-12)
    assert c.t_deck_midspan_min_s == pytest.approx(s['t_deck_midspan_min_s'])
    assert c.deck_moment_max_Nm == pytest.approx(s['deck_moment_max_Nm'], rel=1e-12)
    assert c.t_end == pytest.approx(ref.t[-1])          # same window end as simulate()
    assert c.lift_off == s['lift_off']   # the heavy HL93 lifts off at the joints of this beam
    assert c.contact_force_min_N == pytest.approx(s['contact_force_min_N'], rel=1e-9)
    if engine == 'compiled':                            # same kernels, same time origin
        assert c.impact_factor == ref.impact_factor
    assert stream.stats.admitted == stream.stats.departed == 1
    assert stream.fleet.fleet.n_axles == 0


@pytest.mark.parametrize('coupling', ['staggered', 'iterated'])
def test_overlapping_vehicles_make_one_crossing_equal_to_simulate(coupling):
    """Vehicles join while others are on the corridor (rebuilds carry the states over)."""
    cfg = _cfg(coupling=coupling)
    vs = [_hl93(0.1, 'a'), _hl93(0.7, 'b', direction=-1, speed=20.0), _hl93(1.2, 'c',
                                                                            speed=30.0)]
    ref = _simulate(cfg, vs)
    stream = TrafficStream(cfg, vs)
    (c,) = list(stream)
    assert c.vehicles == ('a', 'b', 'c')
    # iterated: the stopping test sees other axles (simulate() has all three from t = 0)
    rel = 1e-12 if coupling == 'staggered' else 1e-9
    assert c.impact_factor == pytest.approx(ref.impact_factor, rel=rel, abs=0)
    assert c.impact_factor_moment == pytest.approx(ref.impact_factor_moment, rel=rel, abs=0)
    assert c.contact_force_min_N == pytest.approx(ref.summary()['contact_force_min_N'])
    assert stream.stats.max_present == 3 and stream.stats.rebuilds >= 4


def test_short_feed_crossings_and_vehicles_leave_the_model():
    cfg = _cfg(damping_ratios=(0.02, 0.02))
    vs = [_hl93(0.0, 'a'), _hl93(5.0, 'b', direction=-1),
          _hl93(5.3, 'c', speed=20.0), _hl93(12.0, 'd', speed=22.0)]
    stream = TrafficStream(cfg, vs, limit=1.02)
    present = []
    results = []
    for c in stream:
        results.append(c)
        present.append(stream.fleet.names)
    assert [c.vehicles for c in results] == [('a',), ('b', 'c'), ('d',)]
    assert [c.index for c in results] == [0, 1, 2]
    assert all(c.complete for c in results)
    # crossings do not overlap and follow the deck occupation of their vehicles
    for c0, c1 in zip(results, results[1:]):
        assert c0.t_end < c1.t_start
    for c in results:
        assert c.t_start <= c.t_deck_on + 1e-12 and c.t_deck_on < c.t_deck_clear < c.t_end
        assert c.t_end == pytest.approx(c.t_deck_clear + 0.2, abs=1.5e-3)
        assert c.exceeds_limit == (c.impact_factor > 1.02)
        assert 1.0 < c.impact_factor < 1.5
    # when crossing 0 closes, 'a' is on slab 2 or gone, and never again present later
    assert 'a' not in present[1] and 'a' not in present[2]
    st = stream.stats
    assert st.admitted == st.departed == 4 and st.crossings == 3
    assert st.max_present == 2 and stream.fleet.fleet.n_axles == 0
    assert st.flagged == sum(c.exceeds_limit or c.exceeds_limit_moment for c in results)
    assert set(results[0].as_row()) == set(CROSSING_COLUMNS)
    assert results[1].as_row()['vehicles'] == 'b;c'


def test_departure_time_is_when_the_last_axle_leaves_the_corridor():
    cfg = _cfg()
    v = _hl93(1.0, 'a', speed=20.0)
    fleet = build_fleet([v], cfg.corridor_length, 9.81)
    t_on, t_off = deck_times(fleet.kin, (3.0, 28.0))
    assert t_on == pytest.approx(1.0 + (5.0 + 3.0) / 20.0)
    assert t_off == pytest.approx(1.0 + (5.0 + 28.0 + 8.6) / 20.0)
    stream = TrafficStream(cfg, [v], max_segment_steps=50)
    departures = []
    depart = stream.schedule.depart

    def watch(k):
        before = stream.fleet.names
        gone = depart(k)
        if gone:
            departures.append((k * stream.dt, before, stream.fleet.names))
        return gone
    stream.schedule.depart = watch
    (c,) = list(stream)
    t_leave = 1.0 + (5.0 + cfg.corridor_length + 8.6) / 20.0   # rear axle past x = 34 m
    assert len(departures) == 1 and departures[0][1:] == (('a',), ())
    assert t_leave < departures[0][0] <= t_leave + 2.5e-3
    assert c.t_deck_clear == pytest.approx(t_off)


@pytest.mark.parametrize('coupling', ['staggered', 'block'])
def test_engines_agree_on_a_feed(coupling):
    cfg = _cfg(coupling=coupling, block_steps=7)
    vs = [_hl93(0.0, 'a'), _hl93(1.0, 'b', direction=-1, speed=22.0), _hl93(4.0, 'c')]
    a = list(TrafficStream(cfg, vs, engine='compiled'))
    b = list(TrafficStream(cfg, vs, engine='step'))
    assert [c.vehicles for c in a] == [c.vehicles for c in b]
    for x, y in zip(a, b):
        assert x.impact_factor == pytest.approx(y.impact_factor, rel=1e-10)
        assert x.deck_moment_max_Nm == pytest.approx(y.deck_moment_max_Nm, rel=1e-10)


def test_rough_profile_and_segment_length_do_not_change_results():
    cfg = dataclasses.replace(_cfg(), profile=ProfileConfig(kind='iso8608', iso_class='B',
                                                            n_harmonics=50))
    vs = [_hl93(0.05, 'a'), _hl93(0.9, 'b')]
    ref = _simulate(cfg, vs)
    for seg in (37, 5000):
        (c,) = list(TrafficStream(cfg, vs, max_segment_steps=seg))
        assert c.impact_factor == pytest.approx(ref.impact_factor, rel=1e-12, abs=0)


def test_stop_early_late_vehicles_and_bad_options(caplog):
    cfg = _cfg()
    stream = TrafficStream(cfg, [_hl93(0.0, 'a'), _hl93(0.5, 'b'), _hl93(0.2, 'late')],
                           t_end=1.2)
    with caplog.at_level(logging.WARNING, logger='vbi_twin.core.vehicle_schedule'):
        out = list(stream)
    assert len(out) == 1 and not out[0].complete and out[0].vehicles == ('a', 'b')
    assert stream.stats.late == 1 and 'late' in caplog.text
    assert stream.bridge.t == pytest.approx(1.2)
    same = list(TrafficStream(cfg, [_hl93(0.0, 'x'), _hl93(9.0, 'x')]))
    assert [c.vehicles for c in same] == [('x',), ('x',)]
    both = list(TrafficStream(cfg, [_hl93(0.0, 'x'), _hl93(0.5, 'x')]))
    assert both[0].vehicles == ('x', 'x#1')
    with pytest.raises(ConfigError):
        TrafficStream(cfg, [], engine='fast')
    with pytest.raises(ConfigError):
        TrafficStream(_cfg(coupling='iterated'), [], engine='step')
    assert list(TrafficStream(cfg, [])) == []


def test_vehicle_too_stiff_for_the_time_step_is_skipped():
    stiff = VehicleConfig(preset='custom', entry_time=0.0, name='stiff',
                          axles=(AxleConfig(body_mass=100.0, stiffness=1e9),))
    stream = TrafficStream(_cfg(), [stiff, _hl93(0.5, 'ok')])
    assert [c.vehicles for c in stream] == [('ok',)]
    assert stream.stats.invalid == 1


def test_memory_is_bounded_by_the_segment_length():
    """Hundreds of vehicles, one at a time: nothing grows with the number of vehicles."""
    cfg = _cfg()

    def records():
        for i in range(80):
            yield TrafficRecord(2.5 * i, 1 + i % 2, 28.0, 1 if i % 2 == 0 else -1,
                                (4.3, 4.3), (30e3, 145e3, 144e3), 9, i + 1)
    stream = TrafficStream(cfg, vehicles_from_records(records()), max_segment_steps=500)
    n = 0
    for c in stream:
        n += 1
        assert stream.tracker.open <= 2 and len(stream.schedule.present) <= 2
    assert n == 80 and stream.stats.crossings == 80
    assert stream.stats.max_present <= 2


def test_sample_feed_through_the_stream():
    from vbi_twin.io.traffic import read_feed
    cfg = _cfg()
    recs = list(read_feed(SAMPLE))[:5]
    out = list(TrafficStream(cfg, vehicles_from_records(recs, gravity=9.81)))
    names = [n for c in out for n in c.vehicles]
    assert sorted(names) == sorted(r.name for r in recs)
    for c in out:
        assert c.deck_midspan_static_min_m < 0.0 and np.isfinite(c.impact_factor)
        assert c.complete


def test_cli_traffic_appends_a_csv_summary(tmp_path, capsys):
    args = ['traffic', str(SAMPLE), '--config', str(ROOT / 'config' / 'yang2004.yaml'),
            '--set', 'solver.free_vibration=0.2', '--set', 'slab.length=3.0',
            '--limit', '3', '--out', str(tmp_path), '--json']
    assert cli.main(args) == 0
    first = json.loads(capsys.readouterr().out)
    assert first['feed_stats']['accepted'] == 3 and first['stream_stats']['admitted'] == 3
    assert first['crossings'] == len(first['results']) >= 1
    assert cli.main(args[:-1]) == 0
    text = capsys.readouterr().out
    assert 'crossings of 3 vehicles' in text
    rows = list(csv.DictReader((tmp_path / 'crossings.csv').open()))
    assert len(rows) == 2 * first['crossings']               # appended, one header
    assert list(rows[0]) == list(CROSSING_COLUMNS)
    stats = json.loads((tmp_path / 'traffic_stats.json').read_text())
    assert stats['crossings'] == first['crossings']
    assert cli.main(['traffic', str(tmp_path / 'none.csv')]) == 2


@pytest.mark.parametrize('engine', ['compiled', 'step'])
@pytest.mark.parametrize('block', [20, 7])
def test_block_coupling_crossings_equal_simulate(block, engine):
    """
    With blocks of K steps the stream runs the blocks of one simulate() from step 0.

    The entries are off the block boundaries, the overlapping pair makes rebuilds while a
    vehicle is on the corridor, and short segments restart the compiled loop many times with
    the held contact forces carried over.
    """
    cfg = _cfg(coupling='block', block_steps=block)
    single = [_hl93(0.3705, 'a', speed=25.0)]
    pair = [_hl93(0.1, 'a'), _hl93(0.7, 'b', direction=-1, speed=20.0)]
    for vs, seg in ((single, 2000), (pair, 2000), (pair, 37)):
        ref = _simulate(cfg, vs)
        s = ref.summary()
        stagger = _simulate(_cfg(), vs).impact_factor
        assert abs(ref.impact_factor - stagger) > 1e-6 * stagger   # the blocks matter
        stream = TrafficStream(cfg, vs, engine=engine, max_segment_steps=seg)
        (c,) = list(stream)
        assert c.vehicles == tuple(v.name for v in vs) and c.complete
        assert c.impact_factor == pytest.approx(ref.impact_factor, rel=1e-9, abs=0)
        assert c.impact_factor_moment == pytest.approx(ref.impact_factor_moment, rel=1e-9,
                                                       abs=0)
        assert c.deck_midspan_min_m == pytest.approx(s['deck_midspan_min_m'], rel=1e-9)
        assert c.contact_force_min_N == pytest.approx(s['contact_force_min_N'], rel=1e-9)
        assert stream.stats.admitted == stream.stats.departed == len(vs)
        assert stream.iterations == pytest.approx(stream.stats.steps / block, abs=3)


def test_block_coupling_fleet_changes_on_block_boundaries():
    cfg = _cfg(coupling='block', block_steps=20)
    vs = [_hl93(0.1, 'a'), _hl93(0.7, 'b', direction=-1, speed=20.0)]
    stream = TrafficStream(cfg, vs, max_segment_steps=45)
    starts = []
    advance = stream._engine.advance

    def watch(bridge, fleet, n):
        starts.append((bridge.step_index, n, fleet.version))
        return advance(bridge, fleet, n)
    stream._engine.advance = watch
    list(stream)
    assert len(starts) > 10
    assert all(k % 20 == 0 for k, _, _ in starts)
    assert all(n % 20 == 0 for _, n, _ in starts[:-1])
    assert max(n for _, n, _ in starts) == 60             # 45 rounded up to whole blocks
    assert stream.stats.rebuilds == 4


def test_cli_traffic_runs_the_block_coupling(tmp_path, capsys):
    """``vbi-twin traffic`` with blocks gives the stream's crossings of that configuration."""
    sets = ['--set', 'solver.free_vibration=0.2', '--set', 'slab.length=3.0']
    base = ['traffic', str(SAMPLE), '--config', str(ROOT / 'config' / 'yang2004.yaml'),
            *sets, '--limit', '2', '--json']
    blocks = ['--set', 'solver.coupling=block', '--set', 'solver.block_steps=7']
    assert cli.main(base + blocks) == 0
    got = json.loads(capsys.readouterr().out)
    assert got['coupling'] == 'block' and got['block_steps'] == 7
    assert cli.main(base + ['--set', 'solver.coupling=staggered']) == 0
    stagger = json.loads(capsys.readouterr().out)
    assert stagger['coupling'] == 'staggered' and stagger['block_steps'] == 1
    from vbi_twin.io.config_files import load_config
    from vbi_twin.io.traffic import read_feed
    cfg = load_config(ROOT / 'config' / 'yang2004.yaml',
                      ['solver.free_vibration=0.2', 'slab.length=3.0', 'solver.coupling=block',
                       'solver.block_steps=7'])
    recs = list(read_feed(SAMPLE))[:2]
    ref = list(TrafficStream(cfg, vehicles_from_records(recs, gravity=cfg.solver.gravity)))
    assert [r['vehicles'] for r in got['results']] == [';'.join(c.vehicles) for c in ref]
    for row, c, st in zip(got['results'], ref, stagger['results']):
        assert row['impact_factor'] == pytest.approx(c.impact_factor, rel=1e-12)
        assert row['impact_factor'] != pytest.approx(st['impact_factor'], rel=1e-7)
    assert cli.main(base[:-1] + blocks) == 0
    assert 'block coupling, 7 steps per exchange' in capsys.readouterr().out
