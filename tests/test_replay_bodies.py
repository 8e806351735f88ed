"""
The what-if session of a rigid-body vehicle: body and walking-beam rows on its state topic.

A tractor-semitrailer with a walking beam under the tandem drive axles and one under the
trailer's tandem is run in-process and recorded in the nodes' topics; ``replay
--resimulate --record`` writes the changed run.  Its ``/vbi/trucks/<name>/state`` must carry,
after the per-axle rows, ``<name>/body<b>/bounce`` and ``/pitch`` and ``<name>/beam<j>/...``
rows equal to the in-process run's vehicle state to 1e-12: bounce and pitch are the rigid
body's line through its axles' body displacements (``z = bounce + pitch (x - x_cg)``, x behind
the front axle, rear up +), the beams' the line through their two beam points (pivot and
slope).  ``to-rrd`` of that session must draw both bodies at the recorded bounce and pitch.
"""

import dataclasses
import json

import numpy as np
import pytest

from rrd_helpers import read_rrd
from vbi_twin import cli
from vbi_twin import topics as T
from vbi_twin.core.config import AxleConfig, VbiConfig, VehicleConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.vehicle_models import of_vehicle
from vbi_twin.core.vehicles import vehicle_axles
from vbi_twin.io.config_files import dump_yaml
from vbi_twin.io.mcap_rosbag2 import Recording
from vbi_twin.io.mcap_rerun import decoder_for
from vbi_twin.io.resimulate import CONFIG_KEY, resimulate, write_twin_session

SOFT = 'soil.modulus=1e6'
AXLES = tuple(AxleConfig(offset=x, body_mass=m, wheel_mass=w, stiffness=k, damping=1e4)
              for x, m, w, k in ((0.0, 4500., 500., 6e5), (5.5, 6200., 800., 1.2e6),
                                 (6.8, 6200., 800., 1.2e6), (15.0, 6000., 700., 1.1e6),
                                 (16.2, 6000., 700., 1.1e6)))
TRUCK = VehicleConfig(name='semi', preset='custom', axles=AXLES, model='tractor_semitrailer',
                      beam_axles=(1, 2, 3, 4), beam_masses=(500.0, 450.0),
                      beam_inertias=(200.0, 180.0), beam_pivots=(6.0, 15.5), speed=20.0,
                      start_gap=0.0)


def _config():
    cfg = with_overrides(VbiConfig(), {
        'deck.span': 20.0, 'deck.n_elements': 10, 'slab.n_elements': 4,
        'solver.free_vibration': 0.1, 'profile.kind': 'bump', 'profile.height': 0.02,
        'profile.length': 1.0, 'profile.position': 2.0})
    return dataclasses.replace(cfg, vehicles=(TRUCK,))


@pytest.fixture(scope='module')
def whatif(tmp_path_factory):
    d = tmp_path_factory.mktemp('whatif_bodies')
    cfg = _config()
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    session = d / 'session.mcap'
    write_twin_session(session, model, res, log_start_ns=10**18,
                       custom_data={CONFIG_KEY: dump_yaml(cfg)})
    out = d / 'after.mcap'
    report = resimulate(session, overrides=[SOFT], record=out)
    after = report.changed_config
    ref = simulate(after, build_model(after), snapshot_every=1)    # in-process, changed run
    states = {}
    rec = Recording(out)
    topic = T.truck_state_topic('semi')
    decode = decoder_for(rec, topic)
    for m in rec.messages([topic]):
        msg = decode(m.data)
        k = int(round((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec) / after.solver.dt))
        states[k] = (list(msg.name), np.array([msg.position, msg.velocity, msg.effort]).T)
    return {'dir': d, 'out': out, 'ref': ref, 'states': states, 'cfg': after}


def test_state_rows_are_the_axles_then_bodies_then_beams(whatif):
    names, z = next(iter(whatif['states'].values()))
    assert names == [f'semi/{i}' for i in range(5)] + [
        'semi/body0/bounce', 'semi/body0/pitch', 'semi/body1/bounce', 'semi/body1/pitch',
        'semi/beam0/bounce', 'semi/beam0/pitch', 'semi/beam1/bounce', 'semi/beam1/pitch']
    assert z.shape == (13, 3)


def test_body_and_beam_rows_equal_the_in_process_vehicle_state(whatif):
    model = of_vehicle(TRUCK, vehicle_axles(TRUCK, False))
    x = np.asarray(model.offsets)
    of = np.asarray(model.axle_body)
    snaps = whatif['ref'].snapshots
    row_of = {int(k): i for i, k in enumerate(snaps.steps)}
    states = whatif['states']
    assert len(states) > 50
    worst = scale = pitched = beam_pitch = 0.0
    for k, (names, z) in states.items():
        zs = snaps.z[row_of[k]]                          # (axle, [y, y', y'', u, u', u''])
        assert np.array_equal(z[:5], zs[:, :3])          # the per-axle rows as before
        want = []
        for b, body in enumerate(model.bodies):
            on = of == b                                 # the body's line through its axles
            a = np.vstack([np.ones(on.sum()), x[on] - body.x_cg]).T
            want.extend(np.linalg.lstsq(a, zs[on, :3], rcond=None)[0])
        for bm in model.beams:
            i1, i2 = bm.axles
            share = (bm.pivot - x[i1]) / (x[i2] - x[i1])
            want.append(zs[i1, 3:6] + share * (zs[i2, 3:6] - zs[i1, 3:6]))
            want.append((zs[i2, 3:6] - zs[i1, 3:6]) / (x[i2] - x[i1]))
        want = np.array(want)
        worst = max(worst, float(np.max(np.abs(z[5:] - want) / (np.abs(want) + 1e-3))))
        scale = max(scale, float(np.max(np.abs(want[:, 0]))))
        pitched = max(pitched, abs(float(z[names.index('semi/body1/pitch'), 0])))
        beam_pitch = max(beam_pitch, abs(float(z[names.index('semi/beam0/pitch'), 0])))
    assert worst <= 1e-12
    assert scale > 1e-3 and pitched > 1e-5 and beam_pitch > 1e-5    # the bump moves them
    # the hinge: both bodies' lines meet at the fifth wheel
    h = model.hinges[0]
    for k, (names, z) in states.items():
        zb = {n: z[names.index(f'semi/{n}'), 0] for n in
              ('body0/bounce', 'body0/pitch', 'body1/bounce', 'body1/pitch')}
        front = zb['body0/bounce'] + zb['body0/pitch'] * (h - model.bodies[0].x_cg)
        rear = zb['body1/bounce'] + zb['body1/pitch'] * (h - model.bodies[1].x_cg)
        assert abs(front - rear) <= 1e-12 + 1e-9 * abs(front)


def test_to_rrd_of_the_whatif_session_draws_both_bodies(whatif, capsys):
    rrd = whatif['dir'] / 'after.rrd'
    assert cli.main(['to-rrd', str(whatif['out']), str(rrd), '--json',
                     '--points-rate', '0']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['used'][T.truck_state_topic('semi')] == 'bodies'
    ent = read_rrd(rrd)['/shapes/bodies']
    strips = ent['LineStrips2D:strips']
    assert len(ent['t']) > 50 and all(len(row) == 2 for row in strips)
    # the trailer's drawn bottom edge pitches as the recorded body1 pitch (display y down)
    exag = info['exaggeration']
    states = whatif['states']
    dt = whatif['cfg'].solver.dt
    worst, seen = 0.0, 0.0
    for tk, row in zip(ent['t'], strips):
        names, z = states[int(round(tk / dt))]
        (x0, y0), (x1, y1) = np.asarray(row[1])[:2]
        pitch = z[names.index('semi/body1/pitch'), 0]
        # rear up +: going rearward (toward -x for direction +1) the body rises
        want = exag * pitch * abs(x1 - x0)
        worst = max(worst, abs((y0 - y1) - want))
        seen = max(seen, abs(want))
    assert seen > 0.0 and worst <= 1e-4 * max(seen, 1.0)
