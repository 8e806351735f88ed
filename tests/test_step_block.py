"""
The ``/vbi/steps`` block (bridge -> monitor).

Rows through the CDR wire format and back, and the checks that reject a bad block.
"""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from vbi_twin.nodes import messages as m
from vbi_twin.nodes import step_block as sb

N_AXLES = 3


def _rows(writer, k0, n):
    """Add ``n`` steps from ``k0`` with recognisable values; return the expected rows."""
    rng = np.random.default_rng(k0)
    expected = []
    for k in range(k0, k0 + n):
        mid = rng.normal(size=9)
        mid[6:] = np.nan                        # no slab 2
        x, f = rng.normal(size=N_AXLES), rng.normal(size=N_AXLES)
        x[2] = f[2] = np.nan                    # a dropped truck's axle
        full = writer.add(k, mid, x, f)
        expected.append(np.concatenate([[k], mid, x, f]))
    return np.array(expected), full


def _wire(msg):
    return deserialize_message(serialize_message(msg), Float64MultiArray)


def test_rows_survive_the_wire_exactly():
    w = sb.StepBlockWriter(N_AXLES, rows=4)
    expected, full = _rows(w, 7, 4)
    assert full
    msg = _wire(w.take())
    assert [d.label for d in msg.layout.dim][0] == 'step'
    assert msg.layout.dim[1].size == sb.n_columns(N_AXLES) == 1 + 9 + 2 * N_AXLES
    rows = sb.decode_block(msg, N_AXLES)
    np.testing.assert_array_equal(rows, expected)     # NaN where NaN, every bit elsewhere
    assert w.take() is None                            # a new, empty block


def test_a_partial_block_is_sent_as_it_is():
    w = sb.StepBlockWriter(N_AXLES, rows=10)
    expected, full = _rows(w, 0, 3)
    assert not full
    rows = sb.decode_block(_wire(w.take()), N_AXLES)
    assert rows.shape == (3, sb.n_columns(N_AXLES))
    np.testing.assert_array_equal(rows, expected)


def _bad(mutate):
    w = sb.StepBlockWriter(N_AXLES, rows=3)
    _rows(w, 5, 3)
    msg = w.take()
    data = np.array(msg.data).reshape(3, -1)
    mutate(msg, data)
    msg.data = m.as_array(data)
    return msg


@pytest.mark.parametrize('mutate, reason', [
    (lambda msg, d: d.__setitem__((1, 1), np.nan), m.NON_FINITE),        # deck w NaN
    (lambda msg, d: d.__setitem__((0, 12), np.inf), m.NON_FINITE),       # an axle x inf
    (lambda msg, d: d.__setitem__((2, 0), 9.0), m.MALFORMED),            # steps 5, 6, 9
    (lambda msg, d: d.__setitem__((0, 0), 4.5), m.MALFORMED),            # not a step index
    (lambda msg, d: d.__setitem__((1, 10), np.nan), m.MALFORMED),        # x without f
])
def test_bad_blocks_are_rejected_with_a_reason(mutate, reason):
    with pytest.raises(m.Rejected) as err:
        sb.decode_block(_bad(mutate), N_AXLES)
    assert err.value.reason == reason


def test_a_block_for_another_fleet_is_malformed():
    w = sb.StepBlockWriter(N_AXLES + 1, rows=2)
    w.add(0, np.zeros(9), np.zeros(N_AXLES + 1), np.ones(N_AXLES + 1))
    with pytest.raises(m.Rejected) as err:
        sb.decode_block(w.take(), N_AXLES)
    assert err.value.reason == m.MALFORMED
    msg = Float64MultiArray()                          # no layout at all
    msg.data = [0.0] * sb.n_columns(N_AXLES)
    with pytest.raises(m.Rejected) as err:
        sb.decode_block(msg, N_AXLES)
    assert err.value.reason == m.MALFORMED
