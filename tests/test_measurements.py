"""Reading a logger's CSV: rejections logged with the line and counted, never a traceback."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from tests.helpers import params_file, run_cli
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.sensors import Sensor, SensorsConfig
from vbi_twin.io.measurements import read_measurements, write_measurements

SENSORS = SensorsConfig((Sensor('d', 'deck', 16.5, 'displacement'),
                         Sensor('a', 'deck', 10.0, 'acceleration'),
                         Sensor('r', 'deck', 0.0, 'rotation')))


def _write(tmp_path, text, name='m.csv'):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_round_trip_is_bit_exact(tmp_path):
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(1e-4, 2e-3, 50))
    vals = {'a': rng.normal(size=50) * 1e-3, 'd': rng.normal(size=50) * 1e-7}
    vals['a'][[3, 7]] = np.nan                      # not sampled there: empty cells
    p = write_measurements(tmp_path / 'x.csv', t, vals)
    m = read_measurements(p, SENSORS)
    assert m.names == ('a', 'd') and m.skipped == 0 and m.source == str(p)
    assert np.array_equal(m.t, t)
    for k, v in vals.items():
        assert np.array_equal(m.values[k], v, equal_nan=True)


def test_bad_rows_and_cells_are_logged_with_their_line_and_counted(tmp_path, caplog):
    text = ('# logger export\n'
            't_s,d,bogus,a\n'
            '0.0,1.0,9,2.0\n'
            '0.1,abc,9,2.1\n'          # non-numeric cell
            '0.05,1.2,9,2.2\n'         # time goes back
            '0.2,nan,9,2.3\n'          # a NaN gap
            '0.3,1.4,9\n'              # too few cells
            'x,1.5,9,2.5\n'            # non-numeric time
            '\n'
            '0.4,1.6,9,\n')            # a not sampled
    p = _write(tmp_path, text)
    with caplog.at_level(logging.WARNING, logger='vbi_twin.io.measurements'):
        m = read_measurements(p, SENSORS)
    assert list(m.t) == [0.0, 0.1, 0.2, 0.4]
    assert m.names == ('d', 'a')
    assert np.array_equal(m.values['d'], [1.0, np.nan, np.nan, 1.6], equal_nan=True)
    assert np.array_equal(m.values['a'], [2.0, 2.1, 2.3, np.nan], equal_nan=True)
    assert m.skipped == 6              # the column, 2 cells, 3 rows
    msgs = [r.getMessage() for r in caplog.records]
    for line, what in ((2, "'bogus'"), (4, "'abc'"), (5, 'not after'), (6, 'gap'),
                       (7, '3 cells'), (8, "'x'")):
        assert any(f'line {line}:' in s and what in s for s in msgs), (line, msgs)


def test_many_rejections_are_summed_up(tmp_path, caplog):
    rows = ''.join(f'{i * 0.01},oops\n' for i in range(50))
    p = _write(tmp_path, 't_s,d\n0.0,1.0\n' + rows.replace('0.0,oops\n', '', 1))
    with caplog.at_level(logging.WARNING, logger='vbi_twin.io.measurements'):
        m = read_measurements(p, SENSORS)
    assert m.skipped == 49
    assert len(caplog.records) == 21 and '29 more' in caplog.records[-1].getMessage()


@pytest.mark.parametrize('text, what', [
    ('', 'empty'),
    ('# only a comment\n', 'empty'),
    ('time,d\n0,1\n', "'t_s'"),
    ('t_s,t_s,d\n0,0,1\n', "'t_s'"),
    ('t_s,q\n0,1\n', 'configured sensor'),
    ('t_s,d\n', 'numeric value'),
    ('t_s,d\n0,x\n1,nan\n', 'numeric value'),
    ('t_s,d\n0,\n1,\n', 'numeric value'),
])
def test_files_without_usable_data_are_config_errors(tmp_path, text, what):
    with pytest.raises(ConfigError, match=what):
        read_measurements(_write(tmp_path, text), SENSORS)


def test_unreadable_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match='readable'):
        read_measurements(tmp_path / 'missing.csv', SENSORS)
    with pytest.raises(ConfigError, match='readable'):
        read_measurements(tmp_path, SENSORS)
    p = tmp_path / 'latin.csv'
    p.write_bytes(b't_s,d\n0,\xe9\n')
    with pytest.raises(ConfigError, match='UTF-8'):
        read_measurements(p, SENSORS)


def test_a_byte_order_mark_and_blanks_are_accepted(tmp_path):
    p = tmp_path / 'bom.csv'
    p.write_bytes('\ufefft_s , d\r\n0.0 , 1.5\r\n0.5,2\r\n'.encode('utf-8'))
    m = read_measurements(p, SENSORS)
    assert list(m.t) == [0.0, 0.5] and list(m.values['d']) == [1.5, 2.0]
    assert not math.isnan(m.values['d'][0])


def test_crossing_out_writes_sensors_csv_and_json_extremes(tmp_path):
    cfg = params_file(tmp_path / 'c.yaml', """\
    deck: {section_depth: 1.6}
    solver: {duration: 0.6}
    sensors:
      names: [d_mid, e_mid, s1]
      d_mid: {structure: deck, position: 16.5, quantity: displacement}
      e_mid: {structure: deck, position: 16.5, quantity: strain}
      s1: {structure: slab1, position: 3.0, quantity: velocity}
""")
    out = tmp_path / 'out'
    code, text, err = run_cli('crossing', '--config', cfg, '--out', out, '--json')
    assert code == 0, err
    import json
    data = json.loads(text)
    from vbi_twin.core.simulate import SUMMARY_KEYS
    keys = list(data)
    assert keys[:len(SUMMARY_KEYS)] == list(SUMMARY_KEYS)
    assert keys.index('sensors') > keys.index(SUMMARY_KEYS[-1])
    from vbi_twin.io.config_files import load_config
    sensors = load_config(cfg).sensors
    m = read_measurements(out / 'sensors.csv', sensors)
    assert m.names == ('d_mid', 'e_mid', 's1') and m.skipped == 0
    assert len(m.t) == 601 and m.t[-1] == pytest.approx(0.6)
    for name in m.names:
        assert data['sensors'][name]['min'] == np.min(m.values[name])
        assert data['sensors'][name]['max'] == np.max(m.values[name])
    assert data['sensors']['e_mid']['unit'] == '-' and data['sensors']['s1']['unit'] == 'm/s'
    code, text, _ = run_cli('crossing', '--set', 'solver.duration=0.6', '--json')
    assert code == 0 and 'sensors' not in json.loads(text)


def _mcap(path, messages, topic='/vbi/measurements'):
    """Write JointState messages ``[(t s, names, values)]`` (or raw bytes) on ``topic``."""
    from vbi_twin.cdr import JointStateLayout
    from vbi_twin.io.mcap_rosbag2 import Rosbag2McapWriter
    with Rosbag2McapWriter(path) as w:
        w.add_topic(topic, 'sensor_msgs/msg/JointState')
        w.add_topic('/other', 'sensor_msgs/msg/JointState')
        for i, item in enumerate(messages):
            if isinstance(item, bytes):
                w.write(topic, item, i)
                continue
            t, names, vals = item
            ns = int(round(t * 1e9))
            w.write(topic, JointStateLayout(names).encode(ns, 1e-9, np.array(vals)), ns)
            w.write('/other', JointStateLayout(['d']).encode(ns, 1e-9, np.array([99.0])), ns)
    return path


def test_mcap_measurement_topic_is_read_with_rejections(tmp_path, caplog):
    p = _mcap(tmp_path / 'm.mcap', [
        (0.0, ['d', 'a'], [1.0, 2.0]),
        (0.0, ['r'], [3.0]),                        # same stamp: the same row
        (0.01, ['d', 'x'], [1.1, 5.0]),             # x: no configured sensor
        (0.005, ['d'], [9.0]),                      # back in time
        b'\x00\x01\x00\x00junk',                    # no JointState
        (0.02, ['d', 'a'], [float('nan'), 2.2]),    # a gap
        (0.03, ['a'], [2.3]),
    ])
    with caplog.at_level(logging.WARNING, logger='vbi_twin.io.measurements_mcap'):
        m = read_measurements(p, SENSORS)
    assert list(m.t) == [0.0, 0.01, 0.02, 0.03]
    assert m.names == ('d', 'a', 'r')
    assert np.array_equal(m.values['d'], [1.0, 1.1, np.nan, np.nan], equal_nan=True)
    assert np.array_equal(m.values['a'], [2.0, np.nan, 2.2, 2.3], equal_nan=True)
    assert np.array_equal(m.values['r'], [3.0, np.nan, np.nan, np.nan], equal_nan=True)
    assert m.skipped == 4
    text = ' '.join(r.getMessage() for r in caplog.records)
    for what in ("message 3: 'x'", 'message 4: stamp', 'message 5: no JointState',
                 'message 6: d = nan'):
        assert what in text, (what, text)


def test_mcap_without_the_topic_or_no_mcap_is_a_config_error(tmp_path):
    p = _mcap(tmp_path / 'm.mcap', [(0.0, ['d'], [1.0])], topic='/elsewhere')
    with pytest.raises(ConfigError, match='configured sensor'):
        read_measurements(p, SENSORS)
    bad = tmp_path / 'bad.mcap'
    bad.write_text('t_s,d\n0,1\n')
    with pytest.raises(ConfigError, match='MCAP'):
        read_measurements(bad, SENSORS)
    with pytest.raises(ConfigError, match='MCAP'):
        read_measurements(tmp_path / 'missing.mcap', SENSORS)


def test_mcap_measurement_topic_of_a_namespaced_twin(tmp_path):
    msgs = [(0.0, ['d'], [1.0]), (0.01, ['d'], [1.5])]
    m = read_measurements(_mcap(tmp_path / 'a.mcap', msgs, topic='/a/b/vbi/measurements'),
                          SENSORS)
    assert list(m.t) == [0.0, 0.01] and list(m.values['d']) == [1.0, 1.5]
    assert m.skipped == 0
    # a name that only ends like the topic is no namespace of it
    with pytest.raises(ConfigError, match='configured sensor'):
        read_measurements(_mcap(tmp_path / 'b.mcap', msgs, topic='/a/xvbi/measurements'),
                          SENSORS)
    # two twins in one file: which one is meant cannot be told
    from vbi_twin.cdr import JointStateLayout
    from vbi_twin.io.mcap_rosbag2 import Rosbag2McapWriter
    path = tmp_path / 'two.mcap'
    with Rosbag2McapWriter(path) as w:
        for i, topic in enumerate(('/a/vbi/measurements', '/b/vbi/measurements')):
            w.add_topic(topic, 'sensor_msgs/msg/JointState')
            w.write(topic, JointStateLayout(['d']).encode(i, 1e-9, np.array([1.0])), i)
    with pytest.raises(ConfigError, match='/a/vbi/measurements and /b/vbi/measurements'):
        read_measurements(path, SENSORS)


def test_any_finite_values_round_trip_bit_for_bit(tmp_path_factory):
    from hypothesis import given, settings, strategies as st
    finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
    cell = st.one_of(finite, st.just(float('nan')))

    @settings(max_examples=60, deadline=None)
    @given(st.lists(st.tuples(st.floats(1e-9, 1e3), cell, cell), min_size=1, max_size=30))
    def check(rows):
        t = np.cumsum([r[0] for r in rows])
        if not np.all(np.diff(t) > 0):
            return
        vals = {'r': np.array([r[1] for r in rows]), 'd': np.array([r[2] for r in rows])}
        if not np.any(np.isfinite(np.concatenate(list(vals.values())))):
            return
        p = write_measurements(tmp_path_factory.mktemp('h') / 'x.csv', t, vals)
        m = read_measurements(p, SENSORS)
        assert m.skipped == 0 and np.array_equal(m.t, t)
        for k, v in vals.items():
            assert np.array_equal(m.values[k], v, equal_nan=True)
    check()
