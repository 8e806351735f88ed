"""
The rerun sink: what a saved ``.rrd`` holds, read back with ``rerun.chunk.RrdReader``.

Histories are compared with the in-process :class:`Result`; the deflected shapes (re-computed
with the object-level stepper) are checked at the deck and slab midspans against the midspan
histories of the compiled :func:`simulate` loop, which is an independent path to the same
numbers.  Streaming to a viewer over gRPC and serving gRPC on 127.0.0.1 are exercised with the
rerun binary as the receiving end, inside a network namespace of their own.
"""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pytest

from rrd_helpers import read_rrd, scalars
from vbi_twin import cli
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.io.rerun_sink import (
    AASHTO_LIMIT, CorridorLayout, RerunSink, RerunSinkError, auto_exaggeration, axle_labels,
    open_sink, running_impact_factor, view_result)

ROOT = Path(__file__).resolve().parents[1]
OVERRIDES = {'deck.n_elements': 10, 'slab.n_elements': 4, 'solver.free_vibration': 0.2}


@pytest.fixture(scope='module')
def run():
    cfg = with_overrides(VbiConfig(), OVERRIDES)
    model = build_model(cfg)
    return cfg, model, simulate(cfg, model, snapshot_every=1)


@pytest.fixture(scope='module')
def saved(run, tmp_path_factory):
    cfg, model, res = run
    path = tmp_path_factory.mktemp('rrd') / 'run.rrd'
    sink, counts = view_result(res, model, rrd=path, shape_rate_hz=50.0)
    sink.close()
    return path, counts, sink.exaggeration, read_rrd(path)


def test_entities_and_row_counts(run, saved):
    cfg, model, res = run
    path, counts, exag, d = saved
    n = len(res.t)
    names = axle_labels(model)
    assert names == ['truck/0', 'truck/1', 'truck/2']
    expected = {'/midspan/deck', '/midspan/deck_static', '/midspan/slab1', '/midspan/slab2',
                '/impact_factor/running', '/impact_factor/crossing', '/impact_factor/limit',
                '/shapes/slab1', '/shapes/deck', '/shapes/slab2', '/shapes/axles',
                '/shapes/reference', '/shapes/supports', '/events'}
    expected |= {f'/contact_force/truck_{i}' for i in range(3)}
    assert expected <= set(d)
    assert d['__blueprints__'] == 1
    for name in ('deck', 'deck_static', 'slab1', 'slab2'):
        assert len(d[f'/midspan/{name}']['t']) == n
    for i in range(3):
        assert len(d[f'/contact_force/truck_{i}']['t']) == n
    every = 20  # 50 Hz at dt = 1 ms
    n_shapes = len(range(0, n, every)) + (1 if (n - 1) % every else 0)
    for name in ('slab1', 'deck', 'slab2'):
        assert len(d[f'/shapes/{name}']['t']) == n_shapes
    assert len(d['/shapes/axles']['t']) == n_shapes
    assert counts['shapes'] == 3 * n_shapes
    # styling and labels are static
    assert d['/midspan/deck']['static']['SeriesLines:names'] == [['deck (dynamic)']]
    assert d['/contact_force/truck_1']['static']['SeriesLines:names'] == [['truck/1']]


def test_history_values(run, saved):
    cfg, model, res = run
    path, counts, exag, d = saved
    t = d['/midspan/deck']['t']
    assert np.allclose(t, res.t, atol=1e-9)
    assert np.allclose(scalars(d['/midspan/deck']), 1e3 * res.deck_mid, rtol=0, atol=1e-12)
    assert np.allclose(scalars(d['/midspan/deck_static']), 1e3 * res.deck_mid_static,
                       rtol=0, atol=1e-12)
    assert np.allclose(scalars(d['/midspan/slab2']), 1e3 * res.slab2_mid, rtol=0, atol=1e-12)
    for j in range(3):
        assert np.allclose(scalars(d[f'/contact_force/truck_{j}']),
                           1e-3 * res.contact_force[:, j], rtol=1e-12)
    run_if = scalars(d['/impact_factor/running'])
    assert run_if[-1] == pytest.approx(res.impact_factor, rel=1e-12)
    assert np.all(np.diff(d['/impact_factor/running']['t']) > 0)
    assert scalars(d['/impact_factor/crossing']).tolist() == pytest.approx([res.impact_factor])
    assert set(scalars(d['/impact_factor/limit'])) == {AASHTO_LIMIT}
    assert 'crossing' in d['/events']['TextLog:text'][0][0]


def test_shapes_match_the_compiled_midspan_history(run, saved):
    """Deck and slab shapes at their midspans equal simulate()'s midspan histories."""
    cfg, model, res = run
    path, counts, exag, d = saved
    checks = {'deck': (model.deck_mid, res.deck_mid), 'slab1': (3.0, res.slab1_mid),
              'slab2': (cfg.slab.length + cfg.deck.span + 3.0, res.slab2_mid)}
    for name, (xm, hist) in checks.items():
        ent = d[f'/shapes/{name}']
        k = np.rint(ent['t'] / model.dt).astype(int)
        got = []
        for strips in ent['LineStrips2D:strips']:
            pts = np.array(strips[0])
            i = int(np.argmin(np.abs(pts[:, 0] - xm)))
            assert abs(pts[i, 0] - xm) < 1e-5
            got.append(-pts[i, 1] / exag)
        got = np.array(got)
        assert np.max(np.abs(hist[k])) > 1e-4  # the structure does deflect
        # display y is float32: |y| ~ 2 gives ~1e-7, i.e. 2e-10 m of deflection
        assert np.allclose(got, hist[k], rtol=0, atol=1e-9)
    axles = d['/shapes/axles']
    k = np.rint(axles['t'] / model.dt).astype(int)
    for row, kk in zip(axles['Points2D:positions'], k):
        assert np.allclose(np.array(row)[:, 0], res.x[kk], atol=1e-4)


def test_exaggeration_and_layout(run):
    cfg, model, res = run
    lay = CorridorLayout.from_model(model)
    assert lay == CorridorLayout.from_config(cfg)
    assert lay.x_range == (0.0, 2 * cfg.slab.length + cfg.deck.span)
    e = auto_exaggeration(lay, 0.003)
    assert e in (500.0, 1000.0, 200.0) and 0.02 * lay.length <= e * 0.003 <= 0.06 * lay.length
    r = running_impact_factor(res.deck_mid, res.deck_mid_static)
    assert np.isnan(r[0]) and r[-1] == pytest.approx(res.impact_factor)


def test_live_logging_api(tmp_path):
    path = tmp_path / 'live.rrd'
    sink = open_sink(rrd=path, exaggeration=100.0, application_id='vbi_twin_live',
                     layout=CorridorLayout((('deck', 0.0, 10.0),)))
    sink.log_static(['a/0', 'a/1'])
    for k in range(5):
        sink.set_time(0.1 * k)
        sink.log_shape('deck', np.linspace(0, 10, 5), -1e-3 * k * np.ones(5))
        sink.log_midspan('deck', -1e-3 * k)
        sink.log_midspan('slab1', float('nan'))  # dropped
        sink.log_axles([1.0 + k, -3.3 + k], force=[1e5, 2e5 + k], w=[-1e-3 * k, 0.0],
                       names=['a/0', 'a/1'])
        sink.log_impact_factor(1.0 + 0.01 * k)
    sink.log_crossing(1.5, 'a')
    sink.close()
    d = read_rrd(path)
    assert scalars(d['/midspan/deck']).tolist() == pytest.approx([0, -1, -2, -3, -4])
    assert '/midspan/slab1' not in d or 't' not in d['/midspan/slab1']
    assert scalars(d['/contact_force/a_1']).tolist() == pytest.approx(
        [200.0, 200.001, 200.002, 200.003, 200.004])
    last = np.array(d['/shapes/deck']['LineStrips2D:strips'][-1][0])
    assert np.allclose(last[:, 1], 0.4)  # y = -exaggeration * w
    pts = np.array(d['/shapes/axles']['Points2D:positions'][-1])
    assert np.allclose(pts, [[5.0, 0.4], [0.7, 0.0]], atol=1e-6)
    texts = [t[0] for t in d['/events']['TextLog:text']]
    levels = [lv[0] for lv in d['/events']['TextLog:level']]
    assert any('1+IM = 1.5000 > limit 1.33' in t for t in texts) and 'WARN' in levels


def test_destinations_are_validated(tmp_path):
    with pytest.raises(RerunSinkError):
        open_sink()
    with pytest.raises(RerunSinkError):
        open_sink(rrd=tmp_path / 'a.rrd', serve=True)
    with pytest.raises(RerunSinkError):
        RerunSink(exaggeration=0.0)


def test_view_command_saves_rrd(tmp_path, capsys):
    out = tmp_path / 'view.rrd'
    sets = [f'--set={k}={v}' for k, v in OVERRIDES.items()]
    assert cli.main(['view', '--rrd', str(out), '--json', *sets]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['rrd'] == str(out) and info['rows']['deck'] == info['steps'] + 1
    d = read_rrd(out)
    assert len(d['/midspan/deck']['t']) == info['steps'] + 1
    assert cli.main(['view', '--rrd', str(out), '--set', 'deck.span=-1']) == 2


def _netns_ok():
    if not sys.platform.startswith('linux') or shutil.which('unshare') is None:
        return False
    r = subprocess.run(['unshare', '-n', 'true'], capture_output=True, timeout=10, check=False)
    return r.returncode == 0


NETNS = pytest.mark.skipif(not _netns_ok(), reason='needs `unshare -n` (root on Linux) to '
                                                   'keep the rerun binary off the network')

GRPC_SCENARIO = r'''
import json, os, signal, socket, subprocess, sys, time
from vbi_twin import cli
from vbi_twin.io.rerun_sink import disable_viewer_analytics, rerun_binary
exe = str(rerun_binary())
disable_viewer_analytics()
mode, out_rrd = sys.argv[1], sys.argv[2]
sets = sys.argv[3:]

def wait_port(port, t=20.0):
    end = time.monotonic() + t
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(('127.0.0.1', port)) == 0:
                return True
        time.sleep(0.05)
    return False

def listeners(port):
    rows = open('/proc/net/tcp').read().splitlines()[1:]
    return sorted({r.split()[1].split(':')[0] for r in rows
                   if r.split()[3] == '0A' and int(r.split()[1].split(':')[1], 16) == port})

res = {}
if mode == 'connect':
    port = 19111
    saver = subprocess.Popen([exe, '--bind', '127.0.0.1', '--port', str(port), '--save',
                              out_rrd], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    assert wait_port(port)
    res['listen'] = listeners(port)
    res['rc'] = cli.main(['view', '--rerun-connect', f'rerun+http://127.0.0.1:{port}/proxy',
                          *sets])
    time.sleep(1.0)
    os.killpg(saver.pid, signal.SIGINT)
    saver.wait(timeout=20)
else:
    port, pull_port = 19112, 19113
    view = subprocess.Popen([sys.executable, '-m', 'vbi_twin.cli', 'view', '--rerun-serve',
                             '--port', str(port), '--serve-seconds', '6', *sets],
                            stdout=subprocess.PIPE, text=True, start_new_session=True)
    res['line'] = view.stdout.readline().strip()
    res['listen'] = listeners(port)
    puller = subprocess.Popen([exe, f'rerun+http://127.0.0.1:{port}/proxy', '--bind',
                               '127.0.0.1', '--port', str(pull_port), '--save', out_rrd],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    time.sleep(3.0)
    os.killpg(puller.pid, signal.SIGINT)
    puller.wait(timeout=20)
    res['rc'] = view.wait(timeout=60)
    res['listen_after'] = listeners(port)
print(json.dumps(res))
'''


@NETNS
@pytest.mark.parametrize('mode', ['connect', 'serve'])
def test_grpc_destinations(tmp_path, mode):
    out = tmp_path / f'{mode}.rrd'
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / 'cfg'),
               XDG_DATA_HOME=str(tmp_path / 'data'),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    sets = [f'--set={k}={v}' for k, v in OVERRIDES.items()]
    r = subprocess.run(['timeout', '-k', '5', '120', 'unshare', '-n', 'bash', '-c',
                        'ip link set lo up && exec "$@"', '_', sys.executable, '-c',
                        GRPC_SCENARIO, mode, str(out), *sets],
                       capture_output=True, text=True, timeout=150, env=env, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res['rc'] == 0
    assert res['listen'] == ['0100007F'], 'the gRPC server must listen on 127.0.0.1 only'
    if mode == 'serve':
        assert res['line'].startswith('serving on rerun+http://127.0.0.1:19112/proxy')
        assert res['listen_after'] == [], 'the server must stop with the command'
    d = read_rrd(out)
    n = len(d['/midspan/deck']['t'])
    assert n > 1000 and len(d['/contact_force/truck_0']['t']) == n
    assert len(d['/shapes/deck']['t']) > 50
    assert (tmp_path / 'cfg' / 'rerun' / 'analytics.json').is_file()
    cfg = json.loads((tmp_path / 'cfg' / 'rerun' / 'analytics.json').read_text())
    assert cfg['analytics_enabled'] is False


def test_a_run_without_snapshots_is_refused_before_a_sink_opens(run, tmp_path):
    cfg, model, _ = run
    path = tmp_path / 'none.rrd'
    with pytest.raises(ValueError, match='snapshot_every=20'):
        view_result(simulate(cfg, model), model, rrd=path, shape_rate_hz=50.0)
    assert not path.exists()
    sparse = simulate(cfg, model, snapshot_every=40)
    with pytest.raises(ValueError, match='divides 20'):
        view_result(sparse, model, rrd=path, shape_rate_hz=50.0)
    assert not path.exists()
