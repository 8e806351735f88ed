"""
Rigid-body vehicles of a traffic stream on the wire, in ``/vbi/markers`` and in rerun, in memory.

A slot's vehicle changes over the run: the truck node announces each one on
``/vbi/traffic/vehicles`` with its body of each axle (``axle_bodies``, empty for a sprung
vehicle), and the markers draw the slot body by body, pitched by the slot's state topic, until
the next vehicle; ``vbi-twin to-rrd`` draws the recorded slot's outlines the same way.
References: the vehicle's rigid-body model (:func:`vbi_twin.core.vehicle_models.of_vehicle`),
the in-process outlines of the same vehicle configured, the positions and pitches fed in.
"""

import dataclasses
import json
from typing import Any

import numpy as np
import pytest

from vbi_twin import topics as tp
from vbi_twin.core.slots import PARK, SlotFleet, SlotTable
from vbi_twin.core.traffic import record_to_vehicle
from vbi_twin.core.vehicle_models import of_vehicle
from vbi_twin.core.vehicles import vehicle_axles
from vbi_twin.protocol.truck_vehicles import SlotVehicles

from tests.test_traffic_vehicle_model import RECORDS

FACTOR = 300.0
SETTINGS = {'marker_rate': 25.0, 'marker_exaggeration': FACTOR}


def _announcements(vehicles, K=20):
    from tests.test_protocol_truck import slot_model
    model = slot_model(K, n_slots=2, max_axles=5, duration=2.0)
    slots = SlotFleet(model, SlotTable(2, 5), iter(vehicles), block_steps=K)
    side = SlotVehicles(model, slots)
    out = []
    for e in range(0, model.n_steps, K):
        out += side.boundary(e)[0]
    return out


def test_the_announcement_carries_the_body_of_each_axle():
    """A WIM-built tractor-semitrailer: the map of its model; a sprung vehicle: none."""
    rigid = record_to_vehicle(dataclasses.replace(RECORDS[7], time_s=0.1, name='r'),
                              gravity=9.81, model='rigid')
    sprung = record_to_vehicle(dataclasses.replace(RECORDS[7], time_s=0.2, name='s'),
                               gravity=9.81)
    got = {a.vehicle: json.loads(json.dumps(a.__dict__)) for a in _announcements([rigid,
                                                                                  sprung])}
    model = of_vehicle(rigid, vehicle_axles(rigid, False))
    assert got['r']['axle_bodies'] == list(model.axle_body) == [0, 0, 0, 1, 1]
    assert got['r']['body_x_cg'] == pytest.approx([b.x_cg for b in model.bodies], abs=1e-12)
    assert got['r']['hinges'] == pytest.approx(list(model.hinges), abs=1e-12)
    assert got['s']['axle_bodies'] == [] and got['s']['body_x_cg'] == []
    assert got['s']['model'] == 'sprung_mass'


class _Pub:
    def __init__(self, readers: int) -> None:
        self.sent, self.readers = [], readers

    def publish(self, msg: Any) -> None:
        self.sent.append(msg)

    def get_subscription_count(self) -> int:
        return self.readers


class _Node:
    def __init__(self) -> None:
        self.pubs, self.subs = {}, {}

    def create_publisher(self, _type: Any, topic: str, _qos: Any) -> _Pub:
        return self.pubs.setdefault(topic, _Pub(1 if topic == tp.MARKERS else 0))

    def create_subscription(self, _type: Any, topic: str, callback: Any, _qos: Any) -> None:
        self.subs[topic] = callback


def _scene_outputs():
    pytest.importorskip('visualization_msgs')
    from vbi_twin.nodes.bridge_markers import MarkerOutputs, MarkerScene
    x = np.linspace(0.0, 30.0, 7)
    shapes = {'deck': (x, np.array([-1, 0, 1, 2, 3, 4, -1]), np.zeros(7))}
    vehicle = np.repeat([0, 1], 5)
    scene = MarkerScene(shapes, None, vehicle, ['slot00', 'slot01'], np.full(10, 5e4), FACTOR)
    node = _Node()
    return node, MarkerOutputs(node, scene, 0.001, 25.0)


def _bodies(arr):
    return [mk for mk in arr.markers if mk.ns == 'bodies']


def test_markers_draw_a_slot_vehicle_body_by_body_until_the_next_one():
    from std_msgs.msg import String
    node, out = _scene_outputs()
    assert tp.TRAFFIC_VEHICLES in node.subs
    xs = np.full(10, PARK)
    xs[:5] = [20.0, 16.3, 15.0, 5.4, 4.2]        # slot00: a 3S2 travelling along +x
    us, fs = np.zeros((1, 5)), np.full((1, 10), 5e4)
    out.publish(0, us, xs[None], fs)
    # before any announcement: one box over the slot's axles on the road, none for slot01
    box, = _bodies(node.pubs[tp.MARKERS].sent[-1])
    assert box.text == 'slot00' and box.action == box.ADD
    assert box.scale.x == pytest.approx(20.0 - 4.2 + 2.0)
    ann = {'step': 0, 'slot': 0, 'vehicle': 'c9', 'loads_N': [5e4] * 5,
           'axle_bodies': [0, 0, 1, 1, 1]}
    node.subs[tp.TRAFFIC_VEHICLES](String(data=json.dumps(ann)))
    state = tp.truck_state_topic('slot00')
    assert state in node.subs                    # the slot's state is read for its pitches
    pitch = (3e-4, -6e-4)
    node.subs[state](type('S', (), {'name': ['slot00/body0/bounce', 'slot00/body0/pitch',
                                             'slot00/body1/bounce', 'slot00/body1/pitch'],
                                    'position': [0.0, pitch[0], 0.0, pitch[1]]})())
    out.publish(40, us, xs[None], fs)
    tractor, trailer = _bodies(node.pubs[tp.MARKERS].sent[-1])
    assert (tractor.text, trailer.text) == ('slot00/body0', 'slot00/body1')
    assert tractor.pose.position.x == pytest.approx((20.0 + 16.3) / 2)
    assert trailer.pose.position.x == pytest.approx((15.0 + 4.2) / 2)
    assert trailer.scale.x == pytest.approx(15.0 - 4.2 + 2.0)
    for mk, p in zip((tractor, trailer), pitch):
        q = mk.pose.orientation
        assert 2.0 * np.arctan2(q.y, q.w) == pytest.approx(np.arctan(FACTOR * np.tan(p)),
                                                           rel=1e-12)
    # the next vehicle of the slot is a sprung one (an announcement without the map)
    ann = {'step': 80, 'slot': 0, 'vehicle': 'c5', 'loads_N': [3e4, 6e4]}
    node.subs[tp.TRAFFIC_VEHICLES](String(data=json.dumps(ann)))
    xs[2:5] = PARK
    out.publish(80, us, xs[None], fs)
    box, gone = _bodies(node.pubs[tp.MARKERS].sent[-1])
    assert box.text == 'slot00' and box.pose.orientation.w == 1.0
    assert box.scale.x == pytest.approx(20.0 - 16.3 + 2.0)
    assert gone.action == gone.DELETE and gone.id == trailer.id


def test_malformed_announcements_are_not_drawn():
    """A bad announcement leaves the slot as it was drawn (the monitor counts it)."""
    from std_msgs.msg import String
    node, out = _scene_outputs()
    boxes = out.scene.vehicles
    for data in ('not json', '[1, 2]', '{"slot": 7, "axle_bodies": [0, 1]}',
                 '{"slot": 0, "axle_bodies": [0, -1]}', '{"slot": 0, "axle_bodies": "ab"}',
                 '{"slot": 1, "axle_bodies": [0, 0, 0, 1, 1, 1]}'):
        node.subs[tp.TRAFFIC_VEHICLES](String(data=data))
    assert boxes.axle_bodies == {}


def test_an_earlier_runs_announcement_is_not_drawn():
    """After vbi/reset the markers of run 2 draw run 2's vehicles, not run 1's late ones."""
    from types import SimpleNamespace
    from std_msgs.msg import String
    from vbi_twin.nodes.bridge_markers import MarkerOutputs
    node, first = _scene_outputs()
    node.proto = SimpleNamespace(run=2)             # the bridge's run of the new outputs
    out = MarkerOutputs(node, first.scene, 0.001, 25.0)
    assert first.run == 1 and out.run == 2
    send = node.subs[tp.TRAFFIC_VEHICLES]
    send(String(data=json.dumps({'slot': 0, 'axle_bodies': [0, 0, 1, 1, 1], 'run': 1})))
    assert out.scene.vehicles.axle_bodies == {}
    send(String(data=json.dumps({'slot': 0, 'axle_bodies': [0, 0, 1, 1, 1], 'run': 2})))
    assert out.scene.vehicles.axle_bodies[0].tolist() == [0, 0, 1, 1, 1]


def _fake_sink(exaggeration=100.0):
    from types import SimpleNamespace
    return SimpleNamespace(layout=None, w_ref=0.005, exaggeration=exaggeration,
                           display=lambda x, w: np.column_stack([x, -exaggeration * w]))


@pytest.mark.parametrize('direction', [1, -1])
def test_rerun_outlines_of_a_slot_vehicle_are_those_of_the_same_vehicle_configured(direction):
    """
    Announcement + the slot state's body joints: the outlines of the in-process output.

    The configured path reads bounce and pitch from the per-axle body rows through the
    vehicle's readout; the slot path takes the body joints the truck node publishes
    (:class:`~vbi_twin.protocol.truck_states.StateReadout`) and the announced map.
    """
    from types import SimpleNamespace
    from vbi_twin.core.config import VbiConfig
    from vbi_twin.core.vehicles import build_fleet
    from vbi_twin.io.rerun_sink.bodies import (announced_outlines, vehicle_bodies,
                                               vehicle_outlines, view_amplitude)
    from vbi_twin.protocol.truck_states import StateReadout
    from vbi_twin.protocol.truck_vehicles import Admission, BodyState, body_layout
    v = dataclasses.replace(record_to_vehicle(RECORDS[8], gravity=9.81, model='rigid'),
                            name='slot01', direction=direction)
    fleet = build_fleet([v], 100.0, 9.81, False)
    cfg = dataclasses.replace(VbiConfig(), vehicles=(v,))
    vb, = vehicle_bodies(SimpleNamespace(config=cfg, fleet=fleet))
    model = of_vehicle(v, vehicle_axles(v, False))
    rng = np.random.default_rng(3)
    q = rng.normal(scale=[0.01, 0.002, 0.003])             # bounce, pitch, trailer pitch
    n = model.n_axles
    z = np.zeros((n, 6))
    z[:, 0] = model.axle_map() @ q
    rows = np.arange(n)
    st, = StateReadout([f'slot01/{i}' for i in range(n)]).states(
        BodyState(7, z, (('slot01', rows, rows, v),)))
    joints = dict(zip(st.names, st.z[:, 0]))
    x = 30.0 - direction * np.asarray(model.offsets)
    ann = Admission(0, 1, 'c9', tuple(fleet.static_loads), 0.0, 1.0, 25.0, direction,
                    v.model, *body_layout(v, False))
    doc = json.loads(json.dumps(ann.__dict__))
    sink = _fake_sink()
    amp = view_amplitude(sink)
    got = announced_outlines(sink, 'slot01', doc, x, joints, amp)
    want = vehicle_outlines(sink, vb, x, z[:, 0], amp)
    assert len(got) == len(want) == 2
    for a, b in zip(got, want):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    # a sprung vehicle, or an announcement without the map (older recordings): nothing
    assert announced_outlines(sink, 'slot01', {'slot': 1, 'step': 0}, x, joints, amp) == []


def test_to_rrd_draws_a_recorded_slot_vehicle_with_its_announced_bodies(tmp_path, capsys):
    """``vbi-twin to-rrd`` of a traffic recording: the slot's bodies, pitched by its state."""
    from rrd_helpers import read_rrd
    from vbi_twin import cli
    from vbi_twin.core.config import VbiConfig
    from vbi_twin.core.slots import slot_vehicles
    from vbi_twin.io.config_files import dump_yaml
    from vbi_twin.io.mcap_rosbag2 import cdr_encoder, Rosbag2McapWriter
    from vbi_twin.io.resimulate.recorded import CONFIG_KEY
    from vbi_twin.protocol.truck_vehicles import Admission, body_layout
    cfg = dataclasses.replace(VbiConfig(), vehicles=slot_vehicles(2, 5))
    dt = cfg.solver.dt
    v = record_to_vehicle(RECORDS[8], gravity=9.81, model='rigid')
    model = of_vehicle(v, vehicle_axles(v, False))
    ann = Admission(10, 1, 'c9', (5e4,) * 5, 0.0, 1.0, 25.0, 1, v.model,
                    *body_layout(v, False))
    js, st = cdr_encoder('sensor_msgs/msg/JointState'), cdr_encoder('std_msgs/msg/String')
    ids = [f'slot{s:02d}/{i}' for s in range(2) for i in range(5)]
    state = tp.truck_state_topic('slot01')
    pitches = []
    path = tmp_path / 'traffic.mcap'
    with Rosbag2McapWriter(path, flush_thread=False,
                           custom_data={CONFIG_KEY: dump_yaml(cfg)}) as w:
        w.add_topic(tp.AXLES, 'sensor_msgs/msg/JointState')
        w.add_topic(state, 'sensor_msgs/msg/JointState')
        w.add_topic(tp.TRAFFIC_VEHICLES, 'std_msgs/msg/String')
        w.write(tp.TRAFFIC_VEHICLES, st({'data': json.dumps(ann.__dict__)}), 10)
        for k in range(0, 60, 10):               # before step 10 the slot had no vehicle
            t = k * dt
            stamp = {'sec': int(t), 'nanosec': int(round((t - int(t)) * 1e9))}
            x = np.full(10, PARK)
            x[5:] = 10.0 + 25.0 * t - np.asarray(model.offsets)
            w.write(tp.AXLES, js({'header': {'stamp': stamp, 'frame_id': ''}, 'name': ids,
                                  'position': x.tolist(), 'velocity': [25.0] * 10,
                                  'effort': [5e4] * 10}), int(t * 1e9) + 1)
            p = (1e-3 * (1 + k), -2e-3)
            pitches.append(p)
            names = [f'slot01/{i}' for i in range(5)] + [
                f'slot01/body{b}/{c}' for b in range(2) for c in ('bounce', 'pitch')]
            w.write(state, js({'header': {'stamp': stamp, 'frame_id': ''}, 'name': names,
                               'position': [0.0] * 5 + [0.0, p[0], 0.0, p[1]],
                               'velocity': [0.0] * 9, 'effort': [0.0] * 9}),
                    int(t * 1e9) + 2)
    out = tmp_path / 'traffic.rrd'
    assert cli.main(['to-rrd', str(path), str(out), '--json', '--points-rate', '0']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['used'][state] == 'bodies'
    ent = read_rrd(out)['/shapes/bodies']
    assert np.allclose(ent['t'], np.arange(10, 60, 10) * dt, atol=1e-9)
    exag = info['exaggeration']
    for row, p in zip(ent['LineStrips2D:strips'], pitches[1:]):
        assert len(row) == 2
        for b, strip in enumerate(row):
            (x0, y0), (x1, y1) = np.asarray(strip)[:2]
            # bottom edge: display y = -exag * (bounce + pitch * (offset - x_cg)), offset
            # growing toward -x: its slope along x is exag * pitch
            assert (y1 - y0) / (x1 - x0) == pytest.approx(exag * p[b], rel=1e-4)
