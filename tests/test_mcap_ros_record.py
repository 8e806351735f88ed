"""
Recording a live ROS 2 graph: raw subscriptions into MCAP, and the recorder's rerun output.

In one process, a publisher node sends twin messages (JointState, Float64, Clock with a
best-effort QoS); :class:`TopicRecorder` finds the topics on the graph, records the raw CDR,
and the file is read back with ``rosbags``: every message, the same values, the offered QoS.
The rerun output is fed rclpy message objects as the recorder node forwards them.
"""

import os
from pathlib import Path
import time

import numpy as np
import pytest

from rrd_helpers import read_rrd, scalars

rclpy = pytest.importorskip('rclpy')

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault('AMENT_PREFIX_PATH', str(ROOT / '.venv'))


@pytest.fixture
def ros(ros_domain_id):
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


def _spin_until(executor, cond, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
        if cond():
            return True
    return False


def test_recorder_writes_what_is_published(ros, tmp_path):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from vbi_twin.io.ros_record import TopicRecorder
    pub_node = rclpy.create_node('vbi_test_pub', context=ros)
    rec_node = rclpy.create_node('vbi_test_rec', context=ros)
    ex = SingleThreadedExecutor(context=ros)
    ex.add_node(pub_node)
    ex.add_node(rec_node)
    step_qos = QoSProfile(depth=1000)
    clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    p_ax = pub_node.create_publisher(JointState, '/vbi/axles', step_qos)
    p_if = pub_node.create_publisher(Float64, '/vbi/impact_factor', step_qos)
    p_ck = pub_node.create_publisher(Clock, '/clock', clock_qos)
    p_other = pub_node.create_publisher(Float64, '/not_twin', step_qos)
    path = tmp_path / 'live.mcap'
    rec = TopicRecorder(rec_node, path, discover_period_s=0.1)
    try:
        pubs = (p_ax, p_if, p_ck)
        assert _spin_until(ex, lambda: all(p.get_subscription_count() >= 1 for p in pubs)), \
            f'recorder did not subscribe: {rec.topics}'
        assert '/not_twin' not in rec.topics
        n = 200
        for k in range(n):
            js = JointState(name=['hl93/0', 'hl93/1'], position=[0.01 * k, 0.01 * k - 4.3],
                            velocity=[27.8, 27.8], effort=[1e5 + k, 2e5 - k])
            js.header.stamp.sec, js.header.stamp.nanosec = 0, k * 1_000_000
            js.header.frame_id = 'road'
            p_ax.publish(js)
            p_if.publish(Float64(data=1.0 + 1e-3 * k))
            c = Clock()
            c.clock.nanosec = k * 1_000_000
            p_ck.publish(c)
            p_other.publish(Float64(data=-1.0))
            ex.spin_once(timeout_sec=0.0)
        _spin_until(ex, lambda: rec.counts['/vbi/axles'] >= n and
                    rec.counts['/vbi/impact_factor'] >= n, timeout=10.0)
        _spin_until(ex, lambda: False, timeout=0.3)
    finally:
        rec.close()
        ex.shutdown()
        pub_node.destroy_node()
        rec_node.destroy_node()
    assert rec.counts['/vbi/axles'] == n and rec.counts['/vbi/impact_factor'] == n
    assert 0 < rec.counts['/clock'] <= n  # best effort: may drop, never invent

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    got = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == {'/vbi/axles', '/vbi/impact_factor', '/clock'}
        # the offer as the graph reports it (DDS does not carry history/depth: rosbag2 stores
        # 'unknown', 0 in the same way)
        q = conns['/clock'].ext.offered_qos_profiles
        assert [x.reliability.name for x in q] == ['BEST_EFFORT']
        assert (q[0].history.name, q[0].depth) == ('UNKNOWN', 0)
        q = conns['/vbi/axles'].ext.offered_qos_profiles
        assert [(x.reliability.name, x.durability.name) for x in q] == [('RELIABLE', 'VOLATILE')]
        for conn, t, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    ax = got['/vbi/axles']
    assert len(ax) == n
    assert all(t2 >= t1 for (t1, _), (t2, _) in zip(ax, ax[1:]))
    assert abs(ax[0][0] - time.time_ns()) < 120e9  # receive times are wall-clock ns
    for k, (_, m) in enumerate(ax):
        assert m.position.tolist() == [0.01 * k, 0.01 * k - 4.3]
        assert m.effort.tolist() == [1e5 + k, 2e5 - k] and m.header.stamp.nanosec == k * 10**6
    assert [m.data for _, m in got['/vbi/impact_factor']] == [1.0 + 1e-3 * k for k in range(n)]


def test_rerun_sink_factory_takes_recorder_messages(tmp_path):
    from geometry_msgs.msg import Point32, PolygonStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from vbi_twin.core.config import VbiConfig, with_overrides
    from vbi_twin.core.model import build_model
    from vbi_twin.io.ros_record import rerun_sink

    cfg = with_overrides(VbiConfig(), {'deck.n_elements': 10, 'slab.n_elements': 4})

    class FakeRecorder:
        model = build_model(cfg)

    out = tmp_path / 'recorder.rrd'
    sink = rerun_sink(FakeRecorder(), str(out))
    for k in range(100):  # 0.1 s at 1 kHz; decimated to 100 Hz
        t = k * 1e-3
        js = JointState(name=['hl93/0'], position=[10.0 + 0.03 * k], velocity=[27.8],
                        effort=[1.4e5])
        sink.on_message('/vbi/axles', js, t)
        mid = JointState(name=['deck', 'slab1', 'slab2'], position=[-1e-5 * k, 0.0, 0.0])
        sink.on_message('/vbi/midspan', mid, t)
        if k % 20 == 0:
            poly = PolygonStamped()
            poly.polygon.points = [Point32(x=6.0 + 3.3 * i, y=0.0, z=-1e-4 * k * np.sin(
                np.pi * i / 10)) for i in range(11)]
            sink.on_message('/vbi/deck/shape', poly, t)
        sink.on_message('/vbi/impact_factor', Float64(data=1.0), t)
        sink.on_message('/vbi/trucks/hl93/state', JointState(), t)
    sink.on_message('/vbi/impact_factor/crossing', Float64(data=1.25), 0.1)
    sink.close()
    d = read_rrd(out)
    assert len(d['/midspan/deck']['t']) == 10
    assert scalars(d['/midspan/deck']).tolist() == pytest.approx(
        [-1e-2 * k for k in range(0, 100, 10)])
    assert len(d['/contact_force/hl93_0']['t']) == 10
    assert len(d['/shapes/deck']['t']) == 5
    assert scalars(d['/impact_factor/crossing']).tolist() == [1.25]
    assert sink.skipped == {'/vbi/trucks/hl93/state': 100}
    assert d['__blueprints__'] == 1


def test_foxglove_reader_on_raw_recording(ros, tmp_path):
    """Raw bytes from Fast DDS decode in the TypeScript reader without leftover bytes."""
    import json

    from geometry_msgs.msg import Point32, PolygonStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile

    from test_mcap_rosbag2 import _read_js
    from vbi_twin.io.ros_record import TopicRecorder
    a = rclpy.create_node('vbi_test_pub2', context=ros)
    b = rclpy.create_node('vbi_test_rec2', context=ros)
    ex = SingleThreadedExecutor(context=ros)
    ex.add_node(a)
    ex.add_node(b)
    pub = a.create_publisher(PolygonStamped, '/vbi/deck/shape', QoSProfile(depth=100))
    path = tmp_path / 'raw.mcap'
    rec = TopicRecorder(b, path, discover_period_s=0.1)
    try:
        assert _spin_until(ex, lambda: pub.get_subscription_count() >= 1)
        for k in range(30):
            msg = PolygonStamped()
            msg.header.frame_id = 'road'
            msg.polygon.points = [Point32(x=float(i), y=0.0, z=-1e-3 * k) for i in range(k % 7)]
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.0)
        _spin_until(ex, lambda: rec.counts['/vbi/deck/shape'] >= 30, timeout=10.0)
    finally:
        rec.close()
        ex.shutdown()
        a.destroy_node()
        b.destroy_node()
    r = _read_js(path)
    assert r.returncode == 0, r.stderr
    t = json.loads(r.stdout)['topics']['/vbi/deck/shape']
    assert t['count'] == t['decoded'] == 30 and t['errors'] == 0 and t['trailing'] == 0
    assert len(t['samples'][-1]['msg']['polygon']['points']) == 29 % 7
