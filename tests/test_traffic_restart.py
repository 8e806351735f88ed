"""
A traffic stream across ``vbi/reset`` in memory (no ROS): the truck's slots and the monitor.

The bridge's machine and the truck's machine are coupled by hand (``Twin`` of
``test_reset_protocol``) on a traffic stream's slots
(:class:`vbi_twin.protocol.traffic_feed.TrafficFeed`): a feed file restarts from its start and
gives the same run to the last bit (and, on another configuration, the run a fresh feed gives
on it); a live feed drops the vehicles it had not let in.  On the monitor's side the
announcements of the truck's next run that come before the new run id are kept for it, and
those of the run before dropped (:class:`vbi_twin.protocol.run_reset.TrafficGate`).
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from test_monitor_side import columns, side
from test_reset_protocol import Twin
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.slots import slot_vehicles
from vbi_twin.io.config_files import load_config
from vbi_twin.protocol import run_reset as rr
from vbi_twin.protocol.traffic_feed import TrafficFeed
from vbi_twin.protocol.truck_side import TruckSide

ROOT = Path(__file__).resolve().parents[1]
CASE = str(ROOT / 'config' / 'la_son_tuy_loan.yaml')
K = 20
FEED = ('time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m\n'
        '0.0,1,90.0,5,30;60,4.5\n'
        '0.4,2,80.0,9,40;60;60;55;55,5.2;1.3;9.4;1.2\n')


def slot_config(n_slots=3, max_axles=5, **more):
    base = load_config(CASE)
    cfg = replace(base, vehicles=slot_vehicles(n_slots, max_axles),
                  solver=replace(base.solver, duration=4.0, free_vibration=0.1,
                                 coupling='block', block_steps=K))
    return with_overrides(cfg, more) if more else cfg


def settings(path='', topic=''):
    return {'traffic_file': str(path), 'traffic_format': 'auto', 'traffic_topic': topic,
            'traffic_start_gap': 5.0, 'traffic_vehicle_model': 'sprung'}


def run_on(model, side, run=1):
    """Run the bridge's machine with ``side`` through run ``run``; return the twin."""
    return Twin(model, K, run=run, side=side).run()


@pytest.fixture
def feed(tmp_path):
    path = tmp_path / 'feed.csv'
    path.write_text(FEED)
    return path


def test_a_feed_file_restarts_from_its_start_and_repeats_the_run(feed):
    model = build_model(slot_config())
    stream = TrafficFeed(model, settings(feed), K)
    side = TruckSide(model, list(model.fleet.names), K, slots=stream.fleet)
    first = run_on(model, side)
    counted = stream.values()
    assert counted['traffic/admitted'] == 2 and counted['feed/accepted'] == 2
    # the bridge holds, then resets: the truck follows run 2 on the feed from its start
    side.on_bridge_status(first.status(hold=True))
    assert side.on_bridge_status(Twin(model, K, run=2).status(hold=False)).restart
    slots, notes = stream.restart(model, K, 2)
    assert notes == [('info', f'run 2: the feed {feed} again from its start')]
    with pytest.raises(ValueError):
        side.restarted(model)               # (a traffic stream needs its new slots)
    second = run_on(model, side.restarted(model, slots), run=2)
    u1, f1 = first.histories()
    u2, f2 = second.histories()
    assert np.abs(u1).max() > 1e-4          # (the vehicles crossed)
    assert u1.shape == u2.shape and np.array_equal(u1, u2) and np.array_equal(f1, f2)
    # the counters are the run's: the same as run 1's, not twice them
    assert stream.values() == counted and stream.run == 2
    # and run 2's vehicles are announced as run 2's
    out = TruckSide(model, list(model.fleet.names), K,
                    slots=TrafficFeed(model, settings(feed), K).fleet).register(0.0)
    assert [a.run for a in out.admissions] == [1]
    restarted = side.restarted(model, stream.restart(model, K, 2)[0])
    assert [a.run for a in restarted.register(0.0).admissions] == [2]


def test_a_restart_on_another_configuration_is_a_fresh_run_of_it(feed):
    model = build_model(slot_config())
    stiffer = build_model(slot_config(**{'deck.modulus': 4.0e10}))
    stream = TrafficFeed(model, settings(feed), K)
    side = TruckSide(model, list(model.fleet.names), K, slots=stream.fleet)
    first = run_on(model, side)
    slots, _ = stream.restart(stiffer, K, 2)
    second = run_on(stiffer, side.restarted(stiffer, slots), run=2)
    fresh_feed = TrafficFeed(stiffer, settings(feed), K)
    fresh = run_on(stiffer, TruckSide(stiffer, list(stiffer.fleet.names), K,
                                      slots=fresh_feed.fleet))
    (u1, _), (u2, f2), (u3, f3) = first.histories(), second.histories(), fresh.histories()
    assert np.array_equal(u2, u3) and np.array_equal(f2, f3)
    assert not np.array_equal(u1, u2)


def test_a_restart_keeps_the_slot_layout(feed, tmp_path):
    model = build_model(slot_config())
    stream = TrafficFeed(model, settings(feed), K)
    fleet = stream.fleet
    for other, words in ((slot_config(n_slots=4), '4 slots of 5 axles'),
                         (slot_config(max_axles=6), '3 slots of 6 axles')):
        with pytest.raises(ConfigError, match='the slot layout of the running twin: 3 slots'):
            stream.restart(build_model(other), K, 2)
        with pytest.raises(ConfigError, match=words):
            stream.restart(build_model(other), K, 2)
    with pytest.raises(ConfigError, match='slot00'):
        stream.restart(build_model(load_config(CASE)), K, 2)     # configured vehicles
    feed.unlink()
    with pytest.raises(ConfigError, match='an existing feed file'):
        stream.restart(model, K, 2)
    assert stream.fleet is fleet and stream.run == 1         # nothing changed


def test_a_live_feed_drops_the_vehicles_not_in_by_the_reset():
    model = build_model(slot_config())
    stream = TrafficFeed(model, settings(topic='/vbi/traffic/records'), K)
    earliest = lambda: 0            # noqa: E731 - nothing announced yet
    for line in ('0.0,1,90.0,5,30;60,4.5', '2.0,1,90.0,5,30;60,4.5',
                 '3.0,2,80.0,5,30;60,4.5', 'not,a,record'):
        stream.take_line(line, earliest)
    assert stream.fleet.boundary(0)         # the first one is in; two are still to come
    assert stream.values()['feed/accepted'] == 3 and stream.values()['feed/rejected'] == 1
    slots, notes = stream.restart(model, K, 2)
    assert notes == [('warning', 'run 2: the live feed goes on; 2 vehicle(s) announced that '
                                 'had not entered by the reset dropped, 1 on the road left '
                                 'with the run before')]
    assert slots.counters()['present'] == 0 and slots is stream.fleet
    values = stream.values()
    assert values['traffic/dropped_at_reset'] == 2 and values['feed/accepted'] == 0
    # a record that comes now is the new run's, on its clock (earlier than run 1's last one)
    assert stream.take_line('0.5,1,90.0,5,30;60,4.5', lambda: 0) is None
    assert stream.take_line('0.6,1,90.0,5,30;60,4.5', lambda: 1000) is None   # enters at 1 s
    got = [arr.vehicle for k in range(0, 1001, K) for _, arr in slots.boundary(k)]
    assert [v.entry_time for v in got] == pytest.approx([0.5, 1.0])
    values = stream.values()
    assert values['feed/accepted'] == 2 and values['feed/rejected'] == 0
    assert values['feed/live_retimed'] == 1 and values['traffic/admitted'] == 2
    # nothing pending at the next reset: said as such
    _, notes = stream.restart(model, K, 3)
    assert notes[0][0] == 'info' and '0 vehicle(s)' in notes[0][1]


# --- the monitor's side -------------------------------------------------------------------------
def test_traffic_gate_keeps_each_announcement_to_its_run():
    gate = rr.TrafficGate()
    ns = [k * 1_000_000 for k in range(10)]
    # run 1: its vehicles and loads are taken
    assert gate.vehicle({'slot': 0, 'run': 1}, 1) and gate.vehicle({'slot': 0}, 1)
    assert all(gate.loads(ns[k], k) for k in (1, 5, 9))
    # the truck's run 2 starts (step 1 again) before the monitor has the new run id: kept
    assert not gate.vehicle({'slot': 1, 'run': 2}, 1)
    assert not gate.loads(ns[1], 'r2-1') and not gate.loads(ns[4], 'r2-4')
    assert gate.new_run(2) == (['r2-1', 'r2-4'], [{'slot': 1, 'run': 2}])
    assert gate.loads(ns[6], 'r2-6') and gate.stale == 0
    # an announcement of run 1 that comes late is stale; a bad run is an error
    assert not gate.vehicle({'slot': 0, 'run': 1}, 2) and gate.stale == 1
    for bad in ('2', 0, True, None):
        with pytest.raises(ValueError):
            gate.vehicle({'run': bad}, 2)
    # a reset part way: the monitor has the run id first; run 2's last loads are stale
    assert gate.new_run(3) == ([], [])
    assert not gate.loads(ns[7], 'r2-7') and not gate.loads(ns[8], 'r2-8')
    assert gate.stale == 3
    assert gate.loads(ns[1], 'r3-1') and gate.loads(ns[3], 'r3-3')
    # two restarts of the truck kept: each run gets its own
    assert not gate.loads(ns[1], 'r4-1') and not gate.loads(ns[1], 'r5-1')
    assert not gate.vehicle({'run': 5}, 3)
    assert gate.new_run(4) == (['r4-1'], [])
    assert not gate.loads(ns[2], 'r5-2')
    assert gate.new_run(5) == (['r5-1', 'r5-2'], [{'run': 5}])
    # the twin ends: what is kept for a run that never comes is stale
    assert not gate.loads(ns[1], 'r6-1') and not gate.vehicle({'run': 7}, 5)
    stale = gate.stale
    assert gate.drop_pending() == 2 and gate.stale == stale + 2


def test_monitor_names_run_two_with_its_announcements_before_its_run_id():
    """The truck's run-2 announcements reach the monitor before the new run id: kept for it."""
    import json
    from vbi_twin.nodes import messages as m
    from vbi_twin.nodes import monitor_inputs as mi
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    mid, x, f = columns(res)
    n = len(mid) - 1
    index, reader = m.AxleIndex(model.fleet), m.JointStateReader()
    lay = m.JointStateLayout(index.ids)
    zeros = np.zeros(model.fleet.n_axles)
    steps, traffic = rr.StepsGate(), rr.TrafficGate()

    def announce(state, run, followed, name):
        """Send what the truck node sends in a run: its vehicle, the slot loads (1 and n)."""
        doc = {'step': 0, 'slot': 0, 'vehicle': name, 'run': run}
        mi.take_admission(state, traffic, followed, json.dumps(doc))
        for k in (1, n):
            raw = lay.encode(k, model.dt, zeros, zeros, model.fleet.static_loads)
            mi.take_loads(state, traffic, reader.decode, index, model.dt, raw)

    def finish(state):
        state.take_block(0, mid, x, f)
        state.on_bridge_status({'state': 'finished', 'step': str(n)}, '', now=0.0)
        state.process(now=0.0)
        return state.result()

    one = side(cfg, model, traffic=True)
    announce(one, 1, 1, 'wim-17')
    first = finish(one)
    announce(one, 2, 1, 'wim-18')           # run 2's, before the run id: kept, not refused
    assert sum(one.rejected.values()) == 0
    two = side(cfg, model, traffic=True)
    mi.new_run(two, steps, traffic, 2, index)
    second = finish(two)
    (c1,), (c2,) = first['crossings'], second['crossings']
    assert c1['vehicles'] == ['wim-17'] and c2['vehicles'] == ['wim-18']
    assert c2['impact_factor'] == c1['impact_factor']
    assert c1['impact_factor'] == pytest.approx(res.impact_factor, rel=1e-9)
    assert second['complete'] and sum(two.rejected.values()) == 0
    assert traffic.stale == 0
