"""
The ``/vbi/steps`` block: what the monitor needs of consecutive coupled steps, in one message.

The bridge has, once it has taken a step, everything the monitor evaluates: the midspan
responses it computed and the axle positions and contact forces it applied.  It sends them for
a block of consecutive steps at once (``steps_period``, 10 ms of sim time by default) instead
of the monitor reading two messages per step from two processes; the per-step topics
(``/vbi/midspan``, ``/vbi/axles``) stay for recorders and viewers.

Message: std_msgs/Float64MultiArray, one row per step, row-major (``data[r * C + c]``)::

    layout.dim[0]  label 'step'      size K (rows)     stride K * C
    layout.dim[1]  label COLUMNS     size C            stride C

with ``C = 1 + 9 + 2 n`` columns for a fleet of ``n`` axles:

    ``k``                       step index (t = k dt)
    ``deck``/``slab1``/``slab2`` midspan w (m, up +), dw/dt (m/s), moment EI w'' (N m, sagging
                                +), three columns each; NaN for a structure not in the model
    ``x[0..n-1]``               axle positions (m, road coordinate), fleet order
    ``f[0..n-1]``               contact forces applied (N, compression +; at k = 0 the static
                                axle loads)

An axle whose truck is not in the model at that step (dropped) has NaN in both its columns.
"""

from __future__ import annotations

from typing import Dict, List, Optional

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from vbi_twin.nodes.messages import as_array, MALFORMED, NON_FINITE, Rejected

#: Structures of the midspan columns, in order.
STRUCTURES = ('deck', 'slab1', 'slab2')
#: Midspan values per structure: w, dw/dt, moment.
PER_STRUCTURE = 3
#: First column of the axle positions.
X0 = 1 + PER_STRUCTURE * len(STRUCTURES)


def midspan_column(structure: str) -> int:
    """Column of the midspan w of ``structure`` (dw/dt and the moment follow it)."""
    return 1 + PER_STRUCTURE * STRUCTURES.index(structure)


def n_columns(n_axles: int) -> int:
    """Columns of a block row for a fleet of ``n_axles`` axles."""
    return X0 + 2 * n_axles


def columns_label(n_axles: int) -> str:
    """Return the ``dim[1]`` label, the column spec (an echoed message explains itself)."""
    return f'k,{{deck,slab1,slab2}}x{{w,dw/dt,M}},x[{n_axles}],f[{n_axles}]'


class StepBlockWriter:
    """
    Collects the rows of consecutive steps and turns them into one message.

    Parameters
    ----------
    n_axles : int
        Axles of the fleet (all of them, in fleet order).
    rows : int
        Steps per message (>= 1).

    """

    def __init__(self, n_axles: int, rows: int) -> None:
        self.n_axles = n_axles
        self.rows = max(1, int(rows))
        self.buf = np.full((self.rows, n_columns(n_axles)), np.nan)
        self.n = 0
        self._label = columns_label(n_axles)
        self._layouts: Dict[int, MultiArrayLayout] = {}

    def add(self, k: int, midspan: np.ndarray, x: np.ndarray, f: np.ndarray) -> bool:
        """
        Append the row of step ``k``; return whether the block is full.

        ``midspan`` has the 9 midspan columns (NaN where a structure is absent); ``x`` and
        ``f`` one value per fleet axle (NaN: not in the model).
        """
        row = self.buf[self.n]
        row[0] = k
        row[1:X0] = midspan
        row[X0:X0 + self.n_axles] = x
        row[X0 + self.n_axles:] = f
        self.n += 1
        return self.n >= self.rows

    def add_rows(self, k0: int, midspan: np.ndarray, x: np.ndarray,
                 f: np.ndarray) -> List[Float64MultiArray]:
        """
        Append the rows of the steps ``k0, k0 + 1, ..``; return the messages of blocks filled.

        ``midspan`` (R, 9), ``x`` and ``f`` (R, n_axles): as :meth:`add`, one row per step.
        """
        out = []
        r, total = 0, midspan.shape[0]
        while r < total:
            take = min(self.rows - self.n, total - r)
            dst = self.buf[self.n:self.n + take]
            dst[:, 0] = np.arange(k0 + r, k0 + r + take)
            dst[:, 1:X0] = midspan[r:r + take]
            dst[:, X0:X0 + self.n_axles] = x[r:r + take]
            dst[:, X0 + self.n_axles:] = f[r:r + take]
            self.n += take
            r += take
            if self.n >= self.rows:
                out.append(self.take())
        return out

    def take(self) -> Optional[Float64MultiArray]:
        """Return the message of the rows collected (None: none) and start a new block."""
        if not self.n:
            return None
        k_rows, cols = self.n, self.buf.shape[1]
        msg = Float64MultiArray()
        lay = self._layouts.get(k_rows)
        if lay is None:
            lay = self._layouts[k_rows] = MultiArrayLayout(dim=[
                MultiArrayDimension(label='step', size=k_rows, stride=k_rows * cols),
                MultiArrayDimension(label=self._label, size=cols, stride=cols)])
        msg.layout = lay
        msg.data = as_array(self.buf[:k_rows])
        self.n = 0
        return msg


def decode_block(msg: Float64MultiArray, n_axles: int) -> np.ndarray:
    """
    Check a ``/vbi/steps`` message and return its rows, shape ``(K, n_columns(n_axles))``.

    Raises
    ------
    Rejected
        ``malformed`` for a layout that is not ``K x C`` with this fleet's ``C``, steps that are
        not consecutive integers, or an axle with only one of its position and force missing;
        ``non_finite`` for inf anywhere or a NaN deck value.

    """
    cols = n_columns(n_axles)
    dims = msg.layout.dim
    if len(dims) != 2 or dims[1].size != cols or dims[0].size < 1 \
            or msg.layout.data_offset != 0:
        raise Rejected(MALFORMED, f'layout {[(d.label, d.size) for d in dims]}, expected '
                                  f'K x {cols} (K steps of {n_axles} axles)')
    data = np.asarray(msg.data, dtype=float)
    if data.size != dims[0].size * cols:
        raise Rejected(MALFORMED, f'{data.size} values for {dims[0].size} x {cols}')
    rows = data.reshape(dims[0].size, cols)
    if np.isinf(rows).any():
        raise Rejected(NON_FINITE, 'inf in a step block')
    ks = rows[:, 0]
    if not np.isfinite(rows[:, :1 + PER_STRUCTURE]).all():
        raise Rejected(NON_FINITE, 'NaN step index or deck midspan value')
    if np.any(ks != np.round(ks)) or np.any(np.diff(ks) != 1.0) or ks[0] < 0:
        raise Rejected(MALFORMED, f'steps {ks[:3].tolist()}...: not consecutive step indices')
    x, f = rows[:, X0:X0 + n_axles], rows[:, X0 + n_axles:]
    if np.any(np.isnan(x) != np.isnan(f)):
        raise Rejected(MALFORMED, 'an axle with a position but no force (or the reverse)')
    return rows
