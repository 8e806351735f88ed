"""
The live rerun output (``RerunTopicSink``, ``launch --rerun``) draws rigid bodies.

Decoded messages are fed as the recorder forwards them: ``/vbi/axles`` (positions) and
``/vbi/trucks/<name>/state`` at the same stamps.  A configured tractor-semitrailer's bodies
(``/shapes/bodies/<name>``) must sit with their bottom edge on the in-process run's body
displacement above each axle (``Result.body``, exaggerated, a clearance below in display y);
a traffic slot's vehicle is drawn from its ``/vbi/traffic/vehicles`` announcement and the
state's ``body<b>/bounce`` and ``/pitch`` rows (bounce at the centre of mass, pitch rear up
+), and cleared when a sprung vehicle takes the slot.
"""

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest

from rrd_helpers import read_rrd
from vbi_twin import topics as T
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.io.mcap_rerun import RerunTopicSink
from vbi_twin.io.rerun_sink import RerunSink
from vbi_twin.io.rerun_sink.bodies import CLEARANCE, OVERHANG, view_amplitude
from vbi_twin.protocol.truck_states import StateReadout
from vbi_twin.protocol.truck_vehicles import BodyState

OVERRIDES = {'deck.span': 20.0, 'deck.n_elements': 10, 'slab.n_elements': 4,
             'vehicles.0.start_gap': 0.0, 'vehicles.0.speed': 40.0, 'solver.free_vibration': 0.1,
             'profile.kind': 'bump', 'profile.height': 0.02, 'profile.length': 1.0,
             'profile.position': 2.0}
DT = 0.001


def _joint_state(names, pos, vel=(), eff=()):
    return SimpleNamespace(name=list(names), position=list(pos), velocity=list(vel),
                           effort=list(eff))


def _string(doc):
    return SimpleNamespace(data=json.dumps(doc))


@pytest.fixture(scope='module')
def run():
    cfg = with_overrides(VbiConfig(), OVERRIDES)
    cfg = dataclasses.replace(cfg, vehicles=tuple(
        dataclasses.replace(v, model='tractor_semitrailer', pitch_radius=0.3)
        for v in cfg.vehicles))
    model = build_model(cfg)
    return cfg, model, simulate(cfg, model, snapshot_every=1)


def test_configured_vehicle_bodies_follow_the_body_above_each_axle(run, tmp_path):
    cfg, model, res = run
    name = model.fleet.names[0]
    ids = [f'{name}/{i}' for i in range(model.fleet.n_axles)]
    sink = RerunSink(exaggeration=200.0)
    sink.save(tmp_path / 'live.rrd')
    live = RerunTopicSink(sink, rate_hz=100.0, dt=model.dt, config=cfg)
    readout = StateReadout(ids, cfg.solver.tyres)
    owners = ((name, np.arange(3), np.arange(3), cfg.vehicles[0]),)
    snaps = res.snapshots
    steps = list(range(0, len(res.t), 10))
    for k in steps:
        t = k * model.dt
        live.on_message(T.AXLES, _joint_state(ids, res.x[k], (), res.contact_force[k]), t)
        st, = readout.states(BodyState(k, snaps.z[k], owners))
        live.on_message(T.truck_state_topic(name), _joint_state(st.names, st.z[:, 0]), t)
    live.close()
    ent = read_rrd(tmp_path / 'live.rrd')[f'/shapes/bodies/{name}']
    amp = view_amplitude(sink)
    assert len(ent['t']) == len(steps)
    worst, pitched = 0.0, 0.0
    for tk, row in zip(ent['t'], ent['LineStrips2D:strips']):
        k = int(round(tk / model.dt))
        assert len(row) == 2                              # tractor and semitrailer
        for j, b in enumerate((0, 0, 1)):                 # steer, drive | trailer
            (x0, y0), (x1, y1) = np.asarray(row[b])[:2]
            y = y0 + (y1 - y0) * (res.x[k, j] - x0) / (x1 - x0)
            want = -sink.exaggeration * res.body[k, j] - CLEARANCE * amp
            worst = max(worst, abs(y - want))
        pitched = max(pitched, abs(np.asarray(row[1])[1, 1] - np.asarray(row[1])[0, 1]))
    assert worst <= 1e-5 * amp                            # float32 strips
    assert pitched > 1e-3 * amp


def test_slot_vehicle_drawn_from_its_announcement_then_cleared(tmp_path):
    sink = RerunSink(exaggeration=100.0)
    sink.save(tmp_path / 'slots.rrd')
    live = RerunTopicSink(sink, rate_hz=0.0, dt=DT)
    topic = T.truck_state_topic('slot01')
    axles = ['slot01/0', 'slot01/1']
    names = axles + ['slot01/body0/bounce', 'slot01/body0/pitch']
    live.on_message(T.AXLES, _joint_state(axles, [30.0, 25.0]), 0.05)
    live.on_message(topic, _joint_state(names, [0.0, 0.0, 0.01, 0.002]), 0.05)   # no vehicle
    assert live.skipped[topic] == 1
    live.on_message(T.TRAFFIC_VEHICLES, _string({
        'step': 100, 'slot': 1, 'vehicle': 'c5_L1', 'model': 'rigid_truck',
        'axle_bodies': [0, 0], 'body_x_cg': [2.0], 'hinges': [], 'direction': 1}), 0.1)
    live.on_message(T.TRAFFIC_VEHICLES, _string({
        'step': 300, 'slot': 1, 'vehicle': 'c2_L2', 'model': 'sprung_mass',
        'axle_bodies': [], 'body_x_cg': [], 'hinges': [], 'direction': 1}), 0.3)
    live.on_message(T.AXLES, _joint_state(axles, [30.0, 25.0]), 0.2)
    live.on_message(T.AXLES, _joint_state(axles, [40.0, 35.0]), 0.3)
    live.on_message(topic, _joint_state(names, [0.0, 0.0, 0.01, 0.002]), 0.2)
    live.on_message(topic, _joint_state(axles, [0.0, 0.0]), 0.3)
    live.close()
    ent = read_rrd(tmp_path / 'slots.rrd')['/shapes/bodies/slot01']
    assert list(ent['t']) == pytest.approx([0.2, 0.3])
    drawn, cleared = ent['LineStrips2D:strips']
    assert cleared in ([], None)
    body = np.asarray(drawn[0])
    amp = view_amplitude(sink)
    # front end OVERHANG ahead of the front axle (x = 30), rear end OVERHANG behind x = 25
    assert body[0, 0] == pytest.approx(30.0 + OVERHANG) and body[1, 0] == pytest.approx(24.0)
    for (x, y), off in ((body[0], -OVERHANG), (body[1], 5.0 + OVERHANG)):
        z = 0.01 + 0.002 * (off - 2.0)                    # rear up +
        assert y == pytest.approx(-100.0 * z - CLEARANCE * amp, abs=1e-5)


def test_a_new_runs_announcements_replace_the_old_runs(tmp_path):
    """After vbi/reset the steps start again: a slot's bodies are those of the new run's."""
    sink = RerunSink(exaggeration=200.0)
    sink.save(tmp_path / 'live.rrd')
    live = RerunTopicSink(sink, rate_hz=100.0, dt=DT)
    old = {'step': 3000, 'slot': 0, 'vehicle': 'a', 'axle_bodies': [0, 0, 1]}
    new = {'step': 0, 'slot': 1, 'vehicle': 'b', 'axle_bodies': [0, 0], 'run': 2}
    for doc in (old, new, {**old, 'step': 3100, 'run': 1}):      # (the last: late, of run 1)
        live.on_message(T.TRAFFIC_VEHICLES, _string(doc), 0.0)
    live.close()
    assert live._slots == {'slot01': [(0, new)]}
    assert live.skipped[T.TRAFFIC_VEHICLES] == 1
