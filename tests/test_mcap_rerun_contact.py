"""
``to-rrd`` and the live rerun sink draw ``/vbi/slabs/contact`` and the approaches' ground.

A session of a settled corridor with a void (the configuration stored in it) with contact
samples on ``/vbi/slabs/contact``; the ``.rrd`` must hold them as the contact-length series and
the ground of the stored configuration (settled road, void).
"""

from types import SimpleNamespace

import numpy as np
import pytest

from rrd_helpers import read_rrd, scalars
from vbi_twin import topics as tp
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.io.config_files import dump_yaml
from vbi_twin.io.mcap_rerun import mcap_to_rrd, RerunTopicSink, topic_role, write_session_mcap
from vbi_twin.io.rerun_sink import RerunSink
from vbi_twin.io.resimulate import CONFIG_KEY

#: A short corridor (20 m deck, no run-in, 40 m/s: a run of 1.2 s).
SETS = {'deck.span': 20.0, 'deck.n_elements': 10, 'slab.n_elements': 4,
        'vehicles.0.start_gap': 0.0, 'vehicles.0.speed': 40.0, 'solver.free_vibration': 0.2,
        'soil1.settlement': 0.03, 'soil1.void_length': 1.0}
#: (t s, slab1 contact m): a piecewise constant history as the bridge publishes it
SAMPLES = [(0.0, 5.0), (0.3, 5.0), (0.301, 4.25), (0.7, 4.25), (0.701, 5.0), (1.1, 5.0)]


def _msg(t, c):
    ns = int(round(t * 1e9))
    return {'header': {'stamp': {'sec': ns // 10**9, 'nanosec': ns % 10**9}, 'frame_id': 'road'},
            'name': ['slab1', 'slab2'], 'position': [c, 6.0], 'velocity': [],
            'effort': [5.0, 6.0]}


def test_contact_topic_role():
    assert topic_role(tp.SLAB_CONTACT) == ('contact_length', None)


def test_to_rrd_draws_contact_and_ground(tmp_path):
    cfg = with_overrides(VbiConfig(), SETS)
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    path = tmp_path / 's.mcap'
    extra = [(tp.SLAB_CONTACT, tp.TYPES[tp.SLAB_CONTACT], t, _msg(t, c)) for t, c in SAMPLES]
    write_session_mcap(path, res, model, extra=extra, custom_data={CONFIG_KEY: dump_yaml(cfg)})
    report = mcap_to_rrd(path, tmp_path / 's.rrd')
    assert report.used[tp.SLAB_CONTACT] == 'contact_length'
    d = read_rrd(tmp_path / 's.rrd')
    c = d['/contact_length/slab1']
    np.testing.assert_allclose(c['t'], [t for t, _ in SAMPLES], atol=1e-9)
    assert scalars(c).tolist() == [v for _, v in SAMPLES]
    assert scalars(d['/contact_length/slab1_supported']).tolist() == [5.0, 5.0]
    assert scalars(d['/contact_length/slab2']).tolist() == [6.0] * len(SAMPLES)
    exag = report.exaggeration
    road = np.array(d['/shapes/approach']['static']['LineStrips2D:strips'][0][0])
    np.testing.assert_allclose(road[:, 1], exag * 0.03, rtol=1e-6)   # settled road
    box = d['/shapes/voids/slab1']['static']
    assert box['Boxes2D:labels'][0] == ['void 1.00 m']


def test_live_sink_logs_contact(tmp_path):
    sink = RerunSink(exaggeration=100.0)
    sink.save(tmp_path / 'live.rrd')
    live = RerunTopicSink(sink, rate_hz=100.0)
    for t, c in SAMPLES:
        live.on_message(tp.SLAB_CONTACT, SimpleNamespace(
            name=['slab1'], position=[c], effort=[5.0]), t)
    live.close()
    d = read_rrd(tmp_path / 'live.rrd')
    assert scalars(d['/contact_length/slab1']).tolist() == pytest.approx(
        [v for _, v in SAMPLES])                        # never decimated: every change kept
    assert scalars(d['/contact_length/slab1_supported']).tolist() == [5.0] * len(SAMPLES)


def test_recorder_rerun_sink_draws_the_ground(tmp_path):
    from vbi_twin.io.ros_record import rerun_sink
    node = SimpleNamespace(model=build_model(with_overrides(VbiConfig(), SETS)))
    live = rerun_sink(node, str(tmp_path / 'rec.rrd'))
    g = live.sink.ground
    assert g.slab('slab1').settlement == 0.03 and g.slab('slab1').void is not None
    live.close()
    d = read_rrd(tmp_path / 'rec.rrd')
    assert '/shapes/voids/slab1' in d and '/contact_length/slab1' in d   # ground, styles
