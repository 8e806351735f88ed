"""
One CDR codec (:mod:`vbi_twin.cdr`) for the nodes and the readers of recordings.

The nodes' reader is the codec's with the error mapped to a rejection; the recording readers'
decoders raise ValueError.  Both read what the codec's encoders write (the encoders are checked
against rclpy's serialisation in test_exchange_block and test_nodes_params).
"""

import numpy as np
import pytest

from vbi_twin import cdr
from vbi_twin.io.mcap_rerun import FAST_DECODERS


def test_one_reader_two_error_mappings():
    from vbi_twin.nodes import messages as m
    lay = cdr.JointStateLayout(['hl93/0', 'hl93/1'])
    raw = lay.encode(1500, 1e-3, np.array([1.0, -2.0]), None, np.array([3.0, 4.0]))
    node = m.JointStateReader().decode(raw)
    rec = FAST_DECODERS['sensor_msgs/msg/JointState'](raw)
    assert node.name == ('hl93/0', 'hl93/1') and rec.name == ['hl93/0', 'hl93/1']
    assert (node.sec, node.nanosec) == (rec.header.stamp.sec, rec.header.stamp.nanosec) == (
        1, 500_000_000)
    assert rec.header.frame_id == node.frame_id == 'road'
    assert node.effort.tolist() == rec.effort.tolist() == [3.0, 4.0] and not len(rec.velocity)
    for bad in (raw[:30], b'\x00\x01\x00\x00' + b'\xff' * 40, b'\x01\x00' + raw[2:]):
        with pytest.raises(m.Rejected) as exc:
            m.JointStateReader().decode(bad)
        assert exc.value.reason == m.MALFORMED
        with pytest.raises(cdr.CdrError):
            FAST_DECODERS['sensor_msgs/msg/JointState'](bad)


def test_polygon_and_clock_round_trip():
    x = np.linspace(0.0, 30.0, 7)
    w = -1e-3 * np.sin(x / 30.0 * np.pi)
    got = cdr.polygon(cdr.PolygonLayout(x).encode(42, 1e-3, w))
    assert np.allclose(got.xyz[:, 0], x) and np.allclose(got.xyz[:, 2], w, atol=1e-9)
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (0, 42_000_000)
    clock = cdr.clock(cdr.clock_bytes(2_000_001, 1e-3))
    assert (clock.clock.sec, clock.clock.nanosec) == (2000, 1_000_000)
    with pytest.raises(cdr.CdrError):
        cdr.polygon(cdr.PolygonLayout(x).encode(42, 1e-3, w)[:40])
    with pytest.raises(cdr.CdrError):
        cdr.float64(b'\x00\x01\x00\x00\x00')
