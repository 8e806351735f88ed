"""
The messages of the block exchange, decoded and checked, without ROS.

A truck node sends the bridge the axle states of consecutive steps and the kinematics it
announces for the next block (:class:`AxleBlock`); the bridge sends the trucks the surface
under every axle for the steps of a block (:class:`SurfaceBlock`).  The wire layout (a
std_msgs/Float64MultiArray) is in :mod:`vbi_twin.nodes.exchange_block`; here are the checks on
the numbers, so that the protocol machines and their tests need no ROS graph.

Axles are named ``<vehicle>/<i>`` (vehicle name from the configuration, ``i`` the axle index
within the vehicle, front axle 0), e.g. ``hl93/0``; see :func:`axle_ids`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.vehicles import Fleet
from vbi_twin.topics import MALFORMED, NEGATIVE_LOAD, NON_FINITE, UNKNOWN_TRUCK

#: Names of the placeholder vehicles of a traffic stream (:func:`vbi_twin.core.slots.slot_name`):
#: their parked axles carry no load and register with a static load of 0.
SLOT_NAME = re.compile(r'slot\d{2,}')


class Rejected(Exception):
    """An incoming message failed validation; ``reason`` is one of the rejection reasons."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f'{reason}: {detail}')


# --- axle naming -------------------------------------------------------------------------------
def axle_ids(fleet: Fleet) -> List[str]:
    """Axle ids ``<vehicle>/<i>`` of every axle of a fleet, in fleet order."""
    ids = []
    count: Dict[int, int] = {}
    for j in range(fleet.n_axles):
        v = int(fleet.vehicle[j])
        i = count.get(v, 0)
        count[v] = i + 1
        ids.append(f'{fleet.names[v]}/{i}')
    return ids


def split_axle_id(axle_id: str) -> Tuple[str, str]:
    """``'hl93/0' -> ('hl93', '0')``; the vehicle part is everything before the last slash."""
    vehicle, _, index = axle_id.rpartition('/')
    return vehicle, index


class AxleGroup:
    """
    The axles named in one message: their vehicles and global axle indices.

    Attributes
    ----------
    vehicles : ndarray of int
        Indices of the vehicles the message covers (each with all of its axles).
    axles : ndarray of int
        Global axle index (fleet order) of each entry of the message.

    """

    def __init__(self, vehicles: np.ndarray, axles: np.ndarray) -> None:
        self.vehicles = vehicles
        self.vehicle_list = [int(v) for v in vehicles]
        self.axles = axles


class AxleIndex:
    """Resolve the axle names of messages against the fleet of the configuration."""

    def __init__(self, fleet: Fleet) -> None:
        self.names = list(fleet.names)
        self.ids = axle_ids(fleet)
        self.global_index = {axle_id: j for j, axle_id in enumerate(self.ids)}
        self.vehicle_of = np.asarray(fleet.vehicle, dtype=np.int64)
        self.n_axles_of = np.bincount(self.vehicle_of, minlength=len(self.names))
        #: per axle: whether it belongs to a traffic slot (a static load of 0 is allowed)
        self.slot_axle = np.array([bool(SLOT_NAME.fullmatch(self.names[v]))
                                   for v in self.vehicle_of], dtype=bool)
        self._cache: Dict[tuple, AxleGroup] = {}

    def group(self, names: Sequence[str]) -> AxleGroup:
        """
        Return the :class:`AxleGroup` of a list of axle names (cached per list).

        Raises
        ------
        Rejected
            ``unknown_truck`` for a vehicle or axle not in the configuration, ``malformed``
            when a vehicle's axles are not all present.

        """
        key = tuple(names)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        axles = np.empty(len(key), dtype=np.int64)
        for i, axle_id in enumerate(key):
            j = self.global_index.get(axle_id)
            if j is None:
                vehicle = split_axle_id(axle_id)[0]
                what = 'axle' if vehicle in self.names else 'truck'
                raise Rejected(UNKNOWN_TRUCK, f'unknown {what} {axle_id!r}')
            axles[i] = j
        vehicles = np.unique(self.vehicle_of[axles])
        counts = np.bincount(self.vehicle_of[axles], minlength=len(self.names))
        short = [self.names[v] for v in vehicles if counts[v] != self.n_axles_of[v]]
        if short:
            raise Rejected(MALFORMED, f'not all axles of {", ".join(short)}')
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[key] = AxleGroup(vehicles, axles)
        return self._cache[key]


def group_of(index: AxleIndex, axles: np.ndarray) -> AxleGroup:
    """
    Return the axle group of fleet axle indices (checked: unknown axles, incomplete vehicles).

    Raises
    ------
    Rejected
        ``unknown_truck`` for an index outside the fleet, ``malformed`` for duplicates or a
        vehicle whose axles are not all present.

    """
    n_fleet = len(index.ids)
    if np.any(axles < 0) or np.any(axles >= n_fleet):
        raise Rejected(UNKNOWN_TRUCK, f'axle index outside the fleet of {n_fleet} axles')
    if len(np.unique(axles)) != len(axles):
        raise Rejected(MALFORMED, 'duplicate axle indices')
    return index.group([index.ids[j] for j in axles])


# --- the two messages --------------------------------------------------------------------------
@dataclass(frozen=True)
class SurfaceBlock:
    """A decoded surface block: steps ``k0 ..``, fleet axle indices, ``surf`` (K, n, 3)."""

    k0: int
    axles: np.ndarray
    surf: np.ndarray


@dataclass(frozen=True)
class AxleBlock:
    """
    A decoded axle block: rows of the consecutive steps ``k0 ..`` of one truck node's axles.

    The first ``n_states`` rows are states (x, dx/dt, contact force f after the truck took the
    step; at registration the row of step 0 with the static axle loads), the others the
    kinematics announced for the next block (f NaN).  Arrays shape ``(R, n)``.
    """

    k0: int
    n_states: int
    group: AxleGroup
    x: np.ndarray
    xdot: np.ndarray
    f: np.ndarray

    @property
    def n_rows(self) -> int:
        """Rows (consecutive steps from ``k0``)."""
        return int(self.x.shape[0])


def split_rows(data: np.ndarray, head: int, rows: int, n: int) -> tuple:
    """
    Check a block's numbers; return ``(header, axle indices, rows (R, n, 3))`` (views).

    ``data`` holds ``head`` header values, ``n`` axle indices and ``rows x n x 3`` values.

    Raises
    ------
    Rejected
        ``malformed`` for a wrong count or a header that is not step counts and indices.

    """
    data = np.asarray(data, dtype=float)
    if rows < 1 or n < 1 or data.size != head + n + rows * n * 3:
        raise Rejected(MALFORMED, f'{data.size} values for a header of {head + n} and '
                                  f'{rows} x {n} x 3')
    top = data[:head + n]
    if not math.isfinite(float(top.sum())) or (np.rint(top) != top).any() or top[0] < 0:
        raise Rejected(MALFORMED, f'header {top[:head].tolist()} / axle indices: not step '
                                  'counts and indices')
    return (top[:head].astype(np.int64), top[head:].astype(np.int64),
            data[head + n:].reshape(rows, n, 3))


def surface_block(top: np.ndarray, axles: np.ndarray, rows: np.ndarray) -> SurfaceBlock:
    """
    Check the rows of a surface block (see :func:`split_rows`).

    Raises
    ------
    Rejected
        ``non_finite`` for NaN or inf.

    """
    if not math.isfinite(float(rows.sum())):      # (NaN and inf propagate through the sum)
        raise Rejected(NON_FINITE, 'NaN or inf in a surface block')
    return SurfaceBlock(int(top[0]), axles, rows)


def axle_block(top: np.ndarray, axles: np.ndarray, rows: np.ndarray, index: AxleIndex,
               n_steps: Optional[int] = None,
               groups: Optional[Dict[bytes, AxleGroup]] = None) -> AxleBlock:
    """
    Check the rows of an axle block (see :func:`split_rows`) against the fleet of ``index``.

    ``groups`` caches the axle groups of the index lists seen (the caller's dict).

    Raises
    ------
    Rejected
        ``malformed`` (rows past ``n_steps``, state rows), ``unknown_truck``, ``non_finite``
        (NaN or inf in a position, velocity or state force) or ``negative_load`` (a static
        axle load at registration, step 0, that is not > 0; 0 is allowed on a traffic slot,
        whose parked axles carry nothing).

    """
    k0, ks = int(top[0]), int(top[1])
    if not 0 <= ks <= rows.shape[0] or (n_steps is not None and k0 + rows.shape[0] - 1
                                        > n_steps):
        raise Rejected(MALFORMED, f'{ks} state rows of {rows.shape[0]} from step {k0}'
                                  + (f' (the run has {n_steps} steps)' if n_steps else ''))
    key = axles.tobytes()
    group = groups.get(key) if groups is not None else None
    if group is None:
        group = group_of(index, axles)
        if groups is not None and len(groups) < 256:
            groups[key] = group
    x, xdot, f = rows[:, :, 0], rows[:, :, 1], rows[:, :, 2]
    if not math.isfinite(float(rows[:, :, :2].sum() + f[:ks].sum())):
        raise Rejected(NON_FINITE, 'NaN or inf in an axle block')
    if k0 == 0 and ks:
        loads = f[0]
        bad = (loads < 0.0) | ((loads == 0.0) & ~index.slot_axle[axles])
        if bad.any():
            raise Rejected(NEGATIVE_LOAD, f'static axle loads {loads.tolist()} N at '
                                          'registration (must be > 0)')
    return AxleBlock(k0, ks, group, x, xdot, f)
