"""
The block exchange on the wire: K >= 1 steps per bridge <-> truck round trip.

The bridge and the truck nodes exchange one message each way per block of ``K`` steps
(``K = solver.block_steps`` with ``solver.coupling: block``, ``K = 1`` with ``staggered``; see
:mod:`vbi_twin.protocol.bridge_side` for the protocol and
:func:`vbi_twin.core.kernels.run_block_steps` for the numerics).  Block ``b`` holds the steps
``b K + 1 .. min((b + 1) K, n)``.  Both messages are std_msgs/Float64MultiArray, row-major,
with a header in front of the rows (``layout.data_offset`` values):

``/vbi/surface/block`` (bridge -> trucks)::

    data[0]                       k0, the first step of the block
    data[1 .. n]                  fleet index of each axle (the fleet order of the
                                  configuration; dropped trucks' axles are left out)
    layout.dim[0] 'step'   size K
    layout.dim[1] 'axle'   size n
    layout.dim[2] SURFACE_FIELDS  size 3: s (m, up +), ds/dt (m/s), d2s/dt2 (m/s^2)

``/vbi/axles/block`` (truck node -> bridge)::

    data[0]                       k0, the step of the first row
    data[1]                       ks, the rows that are states (the rest are kinematics)
    data[2 .. n + 1]              fleet index of each axle of the node's trucks
    layout.dim[0] 'step'   size R (rows of the consecutive steps k0 .. k0 + R - 1)
    layout.dim[1] 'axle'   size n
    layout.dim[2] AXLE_FIELDS     size 3: x (m), dx/dt (m/s), contact force f (N, compression +)

The first ``ks`` rows are axle states (after the truck took those steps; at registration the
single row of step 0 with the static axle loads as f), the others the kinematics announced for
the next block (f is NaN).  The checks of the numbers are in :mod:`vbi_twin.protocol.blocks`.
"""

from __future__ import annotations

from typing import Dict, Optional, Sequence, Tuple

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from vbi_twin.nodes.messages import as_array, MALFORMED
from vbi_twin.protocol.blocks import (  # noqa: F401 - the decoded messages re-exported
    axle_block, AxleBlock, AxleGroup, AxleIndex, group_of, Rejected, split_rows, surface_block,
    SurfaceBlock)

SURFACE_FIELDS = 's,ds/dt,d2s/dt2'
AXLE_FIELDS = 'x,dx/dt,f'


_LAYOUTS: Dict[tuple, MultiArrayLayout] = {}


def _message(rows: int, n: int, fields: str, head: Sequence[float], axles: np.ndarray
             ) -> Tuple[Float64MultiArray, np.ndarray, np.ndarray]:
    """Return a message of this shape (layout cached), its data buffer and the body view."""
    offset = len(head) + n
    key = (rows, n, fields, offset)
    lay = _LAYOUTS.get(key)
    if lay is None:
        if len(_LAYOUTS) > 64:
            _LAYOUTS.clear()
        lay = _LAYOUTS[key] = MultiArrayLayout(dim=[
            MultiArrayDimension(label='step', size=rows, stride=rows * n * 3),
            MultiArrayDimension(label='axle', size=n, stride=n * 3),
            MultiArrayDimension(label=fields, size=3, stride=3)], data_offset=offset)
    msg = Float64MultiArray()
    msg.layout = lay
    data = np.empty(offset + rows * n * 3)
    data[:len(head)] = head
    data[len(head):offset] = axles
    return msg, data, data[offset:].reshape(rows, n, 3)


def encode_surface(k0: int, axles: np.ndarray, surf: np.ndarray) -> Float64MultiArray:
    """
    Message of the surface states of one block.

    Parameters
    ----------
    k0 : int
        First step of the block.
    axles : ndarray of int, shape (n,)
        Fleet index of each axle.
    surf : ndarray, shape (K, n, >= 3)
        Surface state per step and axle (the first three fields are sent).

    """
    msg, data, body = _message(surf.shape[0], surf.shape[1], SURFACE_FIELDS, (k0,), axles)
    body[:] = surf[:, :, :3]
    msg.data = as_array(data)
    return msg


def encode_axles(k0: int, axles: np.ndarray, x: np.ndarray, xdot: np.ndarray,
                 f: np.ndarray, n_states: int) -> Float64MultiArray:
    """
    Message of a truck node's states and announced kinematics (rows of consecutive steps).

    Parameters
    ----------
    k0 : int
        Step of the first row.
    axles : ndarray of int, shape (n,)
        Fleet index of each axle.
    x, xdot, f : ndarray, shape (R, n)
        Positions (m), velocities (m/s) and contact forces (N; NaN in the kinematics rows).
    n_states : int
        Rows that are states (the first ones).

    """
    msg, data, body = _message(x.shape[0], x.shape[1], AXLE_FIELDS, (k0, n_states), axles)
    body[:, :, 0], body[:, :, 1], body[:, :, 2] = x, xdot, f
    msg.data = as_array(data)
    return msg


def _rows(msg: Float64MultiArray, fields: str, head: int) -> tuple:
    """Check the layout; return ``(header, axle indices, rows (R, n, 3))`` (views)."""
    lay = msg.layout
    dims = lay.dim
    if len(dims) != 3 or dims[2].size != 3 or dims[2].label != fields or dims[0].size < 1 \
            or dims[1].size < 1 or lay.data_offset != head + dims[1].size:
        raise Rejected(MALFORMED, f'layout {[(d.label, d.size) for d in dims]} offset '
                                  f'{lay.data_offset}, expected R x n x 3 ({fields}) '
                                  f'after {head} + n header values')
    return split_rows(msg.data, head, dims[0].size, dims[1].size)


def decode_surface(msg: Float64MultiArray) -> SurfaceBlock:
    """
    Check and decode a ``/vbi/surface/block`` message.

    Raises
    ------
    Rejected
        ``malformed`` (layout, header) or ``non_finite``.

    """
    return surface_block(*_rows(msg, SURFACE_FIELDS, 1))


def decode_axles(msg: Float64MultiArray, index: AxleIndex, n_steps: Optional[int] = None,
                 groups: Optional[Dict[bytes, AxleGroup]] = None) -> AxleBlock:
    """
    Check and decode a ``/vbi/axles/block`` message against the fleet of ``index``.

    ``groups`` caches the axle groups of the index lists seen (the caller's dict); the checks
    are :func:`vbi_twin.protocol.blocks.axle_block`'s.

    Raises
    ------
    Rejected
        ``malformed`` (layout, header, rows past ``n_steps``), ``unknown_truck``,
        ``non_finite`` or ``negative_load``.

    """
    return axle_block(*_rows(msg, AXLE_FIELDS, 2), index, n_steps, groups)
