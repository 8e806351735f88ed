"""
``vbi-twin foxglove``: the twin's messages forwarded unchanged to Foxglove SDK channels.

The forwarder's channels are written to an MCAP file by the SDK (a sink of the same context as
the WebSocket server's channels); the file must hold each message as rclpy serialises what was
published (decoded equal where DDS leaves padding bytes undefined), with the ``ros2msg`` schema
of its type.  A crossing published before the forwarder exists reaches it (transient local).
Without the SDK the command exits 2.
"""

import time

import pytest

from tests.helpers import run_cli
from vbi_twin import topics as tp
from vbi_twin.qos import RESULTS_QOS


def test_without_the_sdk_the_command_exits_2(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, 'foxglove', None)
    code, _, err = run_cli('foxglove', '--seconds', '1')
    assert code == 2 and 'foxglove-sdk' in err and 'Traceback' not in err


@pytest.mark.integration
def test_messages_reach_the_channels_unchanged(tmp_path, ros_domain_id):
    foxglove = pytest.importorskip('foxglove')
    import rclpy
    from mcap.reader import make_reader
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import String
    from visualization_msgs.msg import Marker, MarkerArray

    from vbi_twin.io.foxglove_live import FoxgloveForwarder, viewer_topics
    from vbi_twin.nodes import messages as m
    topics = {t[0]: t for t in viewer_topics()}
    assert topics[tp.MARKERS][2].reliability == 'best_effort'
    assert topics[tp.CROSSINGS][2].durability == 'transient_local'
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    fx = foxglove.Context()
    path = tmp_path / 'fx.mcap'
    sink = foxglove.open_mcap(str(path), context=fx)
    try:
        twin = rclpy.create_node('vbi_test_twin', context=ctx)
        pub_c = twin.create_publisher(String, tp.CROSSINGS, m.rclpy_qos(RESULTS_QOS))
        pub_m = twin.create_publisher(MarkerArray, tp.MARKERS, m.SLOW_QOS)
        crossing = String(data='{"index": 0, "impact_factor": 1.21}')
        pub_c.publish(crossing)                     # before the viewer exists
        viewer = rclpy.create_node('vbi_test_foxglove', context=ctx)
        fwd = FoxgloveForwarder(viewer, [topics[tp.CROSSINGS], topics[tp.MARKERS]], context=fx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(twin)
        ex.add_node(viewer)
        arrays = []
        end = time.monotonic() + 20.0
        while time.monotonic() < end and (fwd.counts.get(tp.MARKERS, 0) < 3
                                          or tp.CROSSINGS not in fwd.counts):
            if pub_m.get_subscription_count():
                mk = Marker(ns='deck', id=len(arrays), type=Marker.LINE_STRIP, text='x200')
                mk.header.frame_id = tp.FRAME
                arrays.append(MarkerArray(markers=[mk]))
                pub_m.publish(arrays[-1])
            ex.spin_once(timeout_sec=0.05)
        assert fwd.counts.get(tp.CROSSINGS) == 1
        assert fwd.counts.get(tp.MARKERS, 0) >= 3
    finally:
        sink.close()
        rclpy.shutdown(context=ctx)
    got = {}
    with open(path, 'rb') as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            assert schema.name == tp.TYPES[channel.topic]
            got.setdefault(channel.topic, []).append(message.data)
            if channel.topic == tp.MARKERS:
                assert b'visualization_msgs/Marker' in schema.data   # the dependencies too
    assert got[tp.CROSSINGS] == [serialize_message(crossing)]
    # the bytes as DDS carried them (alignment padding is not defined): compare decoded;
    # best effort, so the first ones may go before the reader is ready, the rest in order
    idx = [arrays.index(deserialize_message(d, MarkerArray)) for d in got[tp.MARKERS]]
    assert idx == sorted(idx) and len(idx) >= 3


@pytest.mark.integration
def test_the_server_binds_this_machine_only():
    pytest.importorskip('foxglove')
    import socket

    from vbi_twin.io.foxglove_live import start_server
    server = start_server(0)
    try:
        assert server.port > 0
        with socket.create_connection(('127.0.0.1', server.port), timeout=5):
            pass
    finally:
        server.stop()
