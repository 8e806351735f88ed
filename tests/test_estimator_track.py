"""
The estimator node's logic without ROS: bands and alarms, the crossing alone, its window.

- A parameter's band is the reference (the mean of the first estimates) x (1 -/+ band): an
  estimate inside it raises nothing, one outside it (and only from then on) an alarm that
  names the parameter and, for a softer foundation, the approach slab.
- The configuration of a crossing alone keeps the bridge and has only the crossing's vehicles,
  its clock shifted by whole blocks to the first vehicle's entry; the measurements of the
  window come on that clock.
"""

import math

import numpy as np
import pytest

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.config_vehicles import VehicleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.protocol import estimator_track as et


def test_the_band_is_around_the_first_estimates_and_alarms_only_outside():
    tr = et.ParameterTrack(['soil1.winkler', 'deck.modulus'], band=0.3, reference_updates=2)
    up = tr.add(0, 10.0, {'soil1.winkler': 1.0e7, 'deck.modulus': 3.0e10}, {})
    assert up.out_of_band == () and math.isnan(tr.limits('soil1.winkler')[0])
    tr.add(1, 20.0, {'soil1.winkler': 1.2e7, 'deck.modulus': 3.0e10}, {})
    assert tr.reference['soil1.winkler'] == pytest.approx(1.1e7)
    assert tr.limits('soil1.winkler') == pytest.approx((0.77e7, 1.43e7))
    assert tr.add(2, 30.0, {'soil1.winkler': 0.78e7, 'deck.modulus': 3.0e10}, {}).out_of_band \
        == ()
    assert not tr.alarms
    up = tr.add(3, 40.0, {'soil1.winkler': 0.76e7, 'deck.modulus': 3.0e10},
                {'soil1.winkler': 1e5})
    assert up.out_of_band == ('soil1.winkler',)
    (alarm,) = tr.alarms
    assert alarm['crossing'] == 3 and alarm['parameter'] == 'soil1.winkler'
    assert 'below' in alarm['text'] and 'approach slab 1' in alarm['text']
    doc = tr.document(up, {'runs': 1})
    assert doc['parameters']['soil1.winkler']['in_band'] is False
    assert doc['parameters']['deck.modulus']['in_band'] is True
    assert [h['crossing'] for h in doc['history']] == [0, 1, 2, 3]
    assert doc['out_of_band'] == ['soil1.winkler'] and doc['estimate'] == {'runs': 1}
    up = tr.add(4, 50.0, {'soil1.winkler': 1.5e7, 'deck.modulus': 3.0e10}, {})
    assert up.out_of_band == ('soil1.winkler',) and 'above' in tr.alarms[-1]['text']


def _cfg():
    trucks = tuple(VehicleConfig(name=n, entry_time=t) for n, t in
                   (('a', 0.0), ('b', 12.34), ('c', 12.5)))
    return VbiConfig(vehicles=trucks)


def test_a_crossing_alone_keeps_the_block_phase():
    cfg = _cfg()
    vehicles = {v.name: v for v in cfg.vehicles}
    one, shift = et.crossing_config(cfg, vehicles, {'vehicles': ['c', 'b'], 'end_s': 16.0},
                                    block_steps=20)
    assert shift == pytest.approx(12.34)           # 617 blocks of 20 ms
    assert [v.name for v in one.vehicles] == ['c', 'b']
    assert [v.entry_time for v in one.vehicles] == pytest.approx([0.16, 0.0])
    assert one.solver.duration == pytest.approx(16.0 - 12.34)
    assert one.deck == cfg.deck
    first, shift0 = et.crossing_config(cfg, vehicles, {'vehicles': ['a'], 'end_s': 4.0})
    assert shift0 == 0.0 and first.vehicles[0].entry_time == 0.0
    with pytest.raises(ConfigError, match='crossing.vehicles'):
        et.crossing_config(cfg, vehicles, {'vehicles': ['x'], 'end_s': 4.0})
    with pytest.raises(ConfigError, match='crossing.vehicles'):
        et.crossing_config(cfg, vehicles, {'vehicles': [], 'end_s': 4.0})


def test_the_start_values_are_the_last_estimate():
    cfg = et.start_values(_cfg(), {'deck.modulus': 2.0e10, 'soil1.winkler': 3.0e6})
    assert cfg.deck.modulus == 2.0e10 and cfg.soil_of(1).winkler == 3.0e6
    assert et.start_values(cfg, {}) is cfg


def test_the_window_and_the_buffer():
    buf = et.MeasurementBuffer()
    for k in range(10):
        assert buf.add(0.1 * k, ['d'] if k % 2 else ['d', 'a'], [float(k)] * (1 + (k % 2 == 0)))
    assert not buf.add(0.5, ['d'], [1.0]) and buf.rejected == 1    # not after the last one
    meas = buf.measurements('topic')
    assert meas.names == ('d', 'a') and meas.skipped == 1
    assert np.isnan(meas.values['a'][1]) and meas.values['a'][2] == 2.0
    cut = et.window(meas, 0.3, 0.6, 0.25)
    np.testing.assert_allclose(cut.t, [0.05, 0.15, 0.25, 0.35])
    np.testing.assert_array_equal(cut.values['d'], [3.0, 4.0, 5.0, 6.0])
    buf.drop_before(0.45)
    assert buf.t[0] == pytest.approx(0.5)


def test_the_feed_vehicles_are_built_as_the_truck_node_builds_them(tmp_path):
    """With ``traffic_vehicle_model: rigid`` the estimator models the trucks' rigid bodies."""
    feed = tmp_path / 'feed.csv'
    feed.write_text('time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m\n'
                    '0.0,1,90.0,9,40.0;60.0;60.0;55.0;55.0,5.2;1.3;9.4;1.2\n'
                    '3.0,1,80.0,5,30.0;50.0,4.5\n')
    cfg = VbiConfig()
    sprung = et.feed_vehicles(str(feed), 'csv', cfg, 5.0)
    rigid = et.feed_vehicles(str(feed), 'csv', cfg, 5.0, 'rigid')
    assert list(sprung) == list(rigid) and len(rigid) == 2
    assert {v.model for v in sprung.values()} == {'sprung_mass'}
    assert sorted(v.model for v in rigid.values()) == ['rigid_truck', 'tractor_semitrailer']
    assert [len(v.axles) for v in rigid.values()] == [len(v.axles) for v in sprung.values()]
