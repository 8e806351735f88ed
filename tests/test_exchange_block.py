"""
The block exchange of the block coupling (bridge <-> truck nodes), and the raw shape/clock bytes.

Blocks through the CDR wire format and back, and the checks that reject a bad message.
"""

import math

from geometry_msgs.msg import Point32, PolygonStamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from vbi_twin.core.config import VbiConfig, VehicleConfig
from vbi_twin.core.model import build_model
from vbi_twin.nodes import exchange_block as eb
from vbi_twin.nodes import messages as m


@pytest.fixture(scope='module')
def index():
    """Fleet of two HL93s (axles 0-2 and 3-5)."""
    cfg = VbiConfig(vehicles=(VehicleConfig(name='a'), VehicleConfig(name='b', entry_time=1.0)))
    return m.AxleIndex(build_model(cfg).fleet)


def _wire(msg):
    return deserialize_message(serialize_message(msg), Float64MultiArray)


def _axles_msg(k0=11, axles=(3, 4, 5), ks=2, rows=5, seed=0):
    rng = np.random.default_rng(seed)
    x, v, f = (rng.normal(size=(rows, len(axles))) for _ in range(3))
    f[ks:] = np.nan
    return eb.encode_axles(k0, np.array(axles), x, v, f, ks), (x, v, f)


def test_surface_block_survives_the_wire_exactly():
    rng = np.random.default_rng(1)
    surf = rng.normal(size=(20, 6, 4))
    blk = eb.decode_surface(_wire(eb.encode_surface(41, np.arange(6), surf)))
    assert blk.k0 == 41 and blk.axles.tolist() == list(range(6))
    assert np.array_equal(blk.surf, surf[:, :, :3])


def test_axle_block_survives_the_wire_exactly(index):
    msg, (x, v, f) = _axles_msg()
    blk = eb.decode_axles(_wire(msg), index, n_steps=100, groups={})
    assert (blk.k0, blk.n_states, blk.n_rows) == (11, 2, 5)
    assert blk.group.vehicle_list == [1] and blk.group.axles.tolist() == [3, 4, 5]
    assert np.array_equal(blk.x, x) and np.array_equal(blk.xdot, v)
    assert np.array_equal(blk.f[:2], f[:2]) and np.isnan(blk.f[2:]).all()


def _with(msg, **changes):
    out = _wire(msg)
    for key, value in changes.items():
        if key == 'data':
            out.data = value
        elif key == 'offset':
            out.layout.data_offset = value
        elif key == 'label':
            out.layout.dim[2].label = value
    return out


@pytest.mark.parametrize('case, reason', [
    ('label', m.MALFORMED), ('offset', m.MALFORMED), ('short', m.MALFORMED),
    ('fractional step', m.MALFORMED), ('unknown axle', m.UNKNOWN_TRUCK),
    ('half a truck', m.MALFORMED), ('duplicate axle', m.MALFORMED),
    ('nan position', m.NON_FINITE), ('inf state force', m.NON_FINITE),
    ('negative load at registration', m.NEGATIVE_LOAD), ('past the end', m.MALFORMED)])
def test_bad_axle_blocks_are_rejected_with_their_reason(index, case, reason):
    msg, (x, v, f) = _axles_msg()
    data = list(_wire(msg).data)
    if case == 'label':
        bad = _with(msg, label='x,f')
    elif case == 'offset':
        bad = _with(msg, offset=4)
    elif case == 'short':
        bad = _with(msg, data=data[:-1])
    elif case == 'fractional step':
        bad = _with(msg, data=[11.5] + data[1:])
    elif case == 'unknown axle':
        bad = _axles_msg(axles=(6, 7, 8))[0]
    elif case == 'half a truck':
        bad = _axles_msg(axles=(3, 4))[0]
    elif case == 'duplicate axle':
        bad = _axles_msg(axles=(3, 3, 5))[0]
    elif case == 'nan position':
        x[4, 1] = math.nan
        bad = eb.encode_axles(11, np.array([3, 4, 5]), x, v, f, 2)
    elif case == 'inf state force':
        f[1, 0] = math.inf
        bad = eb.encode_axles(11, np.array([3, 4, 5]), x, v, f, 2)
    elif case == 'negative load at registration':
        f[0, 2] = -1.0
        bad = eb.encode_axles(0, np.array([3, 4, 5]), x, v, f, 1)
    else:
        bad = eb.encode_axles(98, np.array([3, 4, 5]), x, v, f, 2)
    with pytest.raises(m.Rejected) as err:
        eb.decode_axles(_wire(bad), index, n_steps=100)
    assert err.value.reason == reason, err.value


def test_bad_surface_blocks_are_rejected():
    surf = np.ones((3, 2, 3))
    surf[1, 1, 2] = math.nan
    with pytest.raises(m.Rejected) as err:
        eb.decode_surface(_wire(eb.encode_surface(1, np.arange(2), surf)))
    assert err.value.reason == m.NON_FINITE
    with pytest.raises(m.Rejected) as err:
        eb.decode_surface(_with(eb.encode_surface(1, np.arange(2), np.ones((3, 2, 3))),
                                label='s'))
    assert err.value.reason == m.MALFORMED


def test_shape_and_clock_bytes_are_what_rclpy_writes():
    x = np.linspace(-6.0, 39.0, 31)
    w = -1e-3 * np.sin(np.pi * (x + 6.0) / 45.0)
    ref = PolygonStamped()
    ref.header.stamp = m.step_stamp(12345, 1e-3)
    ref.header.frame_id = m.FRAME
    ref.polygon.points = [Point32(x=float(a), y=0.0, z=float(b)) for a, b in zip(x, w)]
    mine = m.PolygonLayout(x).encode(12345, 1e-3, w)
    theirs = serialize_message(ref)       # (equal but for the padding after the frame id)
    assert len(mine) == len(theirs) and mine[:21] == theirs[:21] and mine[24:] == theirs[24:]
    got = deserialize_message(mine, PolygonStamped)
    back = deserialize_message(theirs, PolygonStamped)     # (float32 points)
    assert got.header == ref.header and got.polygon.points == back.polygon.points
    clock = Clock()
    clock.clock = m.step_stamp(98765, 1e-3)
    assert m.clock_bytes(98765, 1e-3) == serialize_message(clock)
    assert deserialize_message(m.clock_bytes(98765, 1e-3), Clock) == clock
