"""Rigid-body vehicles in the rerun output: pitched body outlines above the axles (.rrd)."""

import dataclasses

import numpy as np
import pytest

from rrd_helpers import read_rrd
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.io.rerun_sink import view_result
from vbi_twin.io.rerun_sink.bodies import CLEARANCE, view_amplitude

OVERRIDES = {'deck.span': 20.0, 'deck.n_elements': 10, 'slab.n_elements': 4,
             'vehicles.0.start_gap': 0.0, 'vehicles.0.speed': 40.0, 'solver.free_vibration': 0.2,
             'profile.kind': 'bump', 'profile.height': 0.02, 'profile.length': 1.0,
             'profile.position': 2.0}


@pytest.fixture(scope='module')
def saved(tmp_path_factory):
    cfg = with_overrides(VbiConfig(), OVERRIDES)
    cfg = dataclasses.replace(cfg, vehicles=tuple(
        dataclasses.replace(v, model='tractor_semitrailer', pitch_radius=0.3)
        for v in cfg.vehicles))
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    path = tmp_path_factory.mktemp('rrd') / 'bodies.rrd'
    sink, counts = view_result(res, model, rrd=path, shape_rate_hz=50.0)
    sink.close()
    return res, sink, counts, read_rrd(path)


def test_bodies_are_drawn_at_every_shape_sample(saved):
    res, sink, counts, data = saved
    ent = data['/shapes/bodies']
    assert counts['bodies'] == counts['axles'] == len(ent['t']) > 10
    strips = ent['LineStrips2D:strips']
    assert all(len(row) == 2 for row in strips)           # tractor and semitrailer
    assert all(len(s) == 5 for row in strips for s in row)  # closed rectangles


def test_outline_bottom_follows_the_body_above_each_axle(saved):
    """The drawn bottom edge at each axle is that axle's body displacement (Result.body)."""
    res, sink, counts, data = saved
    ent = data['/shapes/bodies']
    amp = view_amplitude(sink)
    t = np.asarray(res.t)
    worst, pitched = 0.0, 0.0
    bodies = (0, 0, 1)                      # HL93 articulated: steer, drive | trailer
    for tk, row in zip(ent['t'], ent['LineStrips2D:strips']):
        k = int(np.argmin(np.abs(t - tk)))
        for j, b in enumerate(bodies):
            (x0, y0), (x1, y1) = np.asarray(row[b])[:2]
            xj = res.x[k, j]
            y = y0 + (y1 - y0) * (xj - x0) / (x1 - x0)
            want = -sink.exaggeration * res.body[k, j] - CLEARANCE * amp
            worst = max(worst, abs(y - want))
        pitched = max(pitched, abs(np.asarray(row[1])[1, 1] - np.asarray(row[1])[0, 1]))
    assert worst <= 1e-5 * amp                 # float32 storage of the strips
    assert pitched > 1e-3 * amp                # the bump pitches the trailer visibly


def test_sprung_masses_draw_no_bodies(tmp_path):
    cfg = with_overrides(VbiConfig(), OVERRIDES)
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    sink, counts = view_result(res, model, rrd=tmp_path / 's.rrd', shape_rate_hz=50.0)
    sink.close()
    assert counts['bodies'] == 0 and '/shapes/bodies' not in read_rrd(tmp_path / 's.rrd')


def test_to_rrd_of_a_recording_draws_the_bodies(saved, tmp_path, capsys):
    """``vbi-twin to-rrd``: the recorded truck states become the same pitched outlines."""
    import json
    from vbi_twin import cli
    from vbi_twin.io.config_files import dump_yaml
    from vbi_twin.io.mcap_rerun import write_session_mcap
    from vbi_twin.io.resimulate.recorded import CONFIG_KEY
    res = saved[0]
    model = build_model(res.config)
    path = tmp_path / 'session.mcap'
    write_session_mcap(path, res, model, custom_data={CONFIG_KEY: dump_yaml(res.config)})
    out = tmp_path / 'session.rrd'
    assert cli.main(['to-rrd', str(path), str(out), '--json', '--points-rate', '0']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['used'][f'/vbi/trucks/{model.fleet.names[0]}/state'] == 'bodies'
    exag = info['exaggeration']
    ent = read_rrd(out)['/shapes/bodies']
    assert len(ent['t']) > 10 and all(len(r) == 2 for r in ent['LineStrips2D:strips'])
    t = np.asarray(res.t)
    worst, scale = 0.0, 0.0
    for tk, row in zip(ent['t'], ent['LineStrips2D:strips']):
        k = int(np.argmin(np.abs(t - tk)))
        assert abs(t[k] - tk) < 1e-6     # ns stamps

        def bottom(b, j):
            (x0, y0), (x1, y1) = np.asarray(row[b])[:2]
            return y0 + (y1 - y0) * (res.x[k, j] - x0) / (x1 - x0)
        # differences of the bottom edge between axles: -exaggeration x those of the bodies
        for (b, j), (b2, j2) in (((0, 0), (0, 1)), ((0, 1), (1, 2))):
            want = -exag * (res.body[k, j2] - res.body[k, j])
            worst = max(worst, abs(bottom(b2, j2) - bottom(b, j) - want))
            scale = max(scale, abs(want))
    assert scale > 0.0 and worst <= 1e-4 * max(scale, 1.0)
