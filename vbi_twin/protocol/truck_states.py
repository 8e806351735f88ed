"""
The state messages of a truck node's vehicles (``/vbi/trucks/<name>/state``), ROS-free.

A :class:`~vbi_twin.protocol.truck_vehicles.BodyState` holds the per-axle body states ``z`` of
the node's axles at one step and which vehicle owns which rows.  :class:`StateReadout` turns it
into one :class:`VehicleState` per vehicle: the body displacement, rate and acceleration above
each of its axles (joints named by axle), then, for a rigid-body vehicle, bounce (m, up +) and
pitch (rad, rear up +) of each body with their rates and accelerations (joints
``<name>/body<b>/bounce`` and ``<name>/body<b>/pitch``), recovered from the axle rows by
:func:`~vbi_twin.core.vehicle_models.body_readout`.  Configured vehicles and the vehicles of a
traffic stream on slots (named by their slot) are read the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core import vehicle_models
from vbi_twin.core.vehicle_models.readout import beam_readout

#: Readouts kept per :class:`StateReadout` before the cache is emptied (vehicles of a stream).
CACHE_SIZE = 256


@dataclass(frozen=True)
class VehicleState:
    """
    The state message of one vehicle at step ``k``.

    ``names`` the joints; ``z`` (len(names), 3): displacement (m or rad), its rate and its
    acceleration per joint.
    """

    vehicle: str
    k: int
    names: Tuple[str, ...]
    z: np.ndarray


class StateReadout:
    """
    The vehicles' states from the body states of a truck node's axles.

    Parameters
    ----------
    ids : sequence of str
        Joint name of each of the node's axles (the rows of the body states' axle index).
    tyres : bool
        ``solver.tyres`` (the axle list a vehicle's rigid-body model is built on).

    """

    def __init__(self, ids: Sequence[str], tyres: bool = False) -> None:
        self.ids = tuple(ids)
        self.tyres = bool(tyres)
        self._readouts: Dict[Tuple[str, int], tuple] = {}
        self._plans: Dict[Tuple[str, int], tuple] = {}
        self._layouts: Dict[tuple, tuple] = {}

    def readout(self, vehicle: Any) -> Optional[Tuple[Tuple[str, ...], np.ndarray]]:
        """Body joint names and map of a :class:`VehicleConfig` (None: per-axle model)."""
        return self._readout(vehicle)[0]

    def beams(self, vehicle: Any) -> Optional[Tuple[Tuple[str, ...], np.ndarray]]:
        """Walking-beam joint names and map of a :class:`VehicleConfig` (None: no beam)."""
        return self._readout(vehicle)[1]

    def _readout(self, vehicle: Any) -> tuple:
        key = (vehicle.name, id(vehicle))
        if key not in self._readouts:
            if len(self._readouts) >= CACHE_SIZE:
                self._readouts.clear()
            body = vehicle_models.body_readout(vehicle, self.tyres)
            beams = beam_readout(vehicle, self.tyres) if body is not None else None
            # the vehicle is kept with its maps: its id is not reused while cached
            self._readouts[key] = (vehicle, (body, beams))
        return self._readouts[key][1]

    def _plan(self, name: str, axles: Sequence[int], vehicle: Any) -> tuple:
        """``(vehicle, joints, maps)`` of one vehicle's message (cached by name and vehicle)."""
        key = (name, id(vehicle))
        plan = self._plans.get(key)
        if plan is None:
            if len(self._plans) >= CACHE_SIZE:
                self._plans.clear()
            ro, bo = self._readout(vehicle)
            joints = tuple(self.ids[a] for a in axles)
            maps = None
            if ro is not None:
                joints += tuple(f'{name}/{j}' for j in ro[0])
                if bo is not None:
                    joints += tuple(f'{name}/{j}' for j in bo[0])
                maps = (ro[1], None if bo is None else bo[1])
            # the vehicle is kept with its plan: its id is not reused while cached
            plan = self._plans[key] = (vehicle, joints, maps)
        return plan

    def _layout(self, body: Any, wheels: bool) -> tuple:
        """
        Where each vehicle's rows of ``body`` go in one array of all the messages' rows.

        ``(gather, axle_dst, rows, vehicles, groups)``: the body-state rows read, the rows
        their axle rows go to, the rows in all, ``(name, joints, start, stop)`` of each
        message and, for the vehicles whose maps have one shape, ``(dst, src, maps, column)``
        to compute their body (column 0) or beam (column 3) rows in one product.  Cached by
        the vehicles (a stream's change at block boundaries).
        """
        key = (wheels,) + tuple((name, id(v)) for name, _, _, v in body.vehicles)
        lay = self._layouts.get(key)
        if lay is not None:
            return lay
        if len(self._layouts) >= CACHE_SIZE:
            self._layouts.clear()
        gather, axle_dst, vehicles, keep = [], [], [], []
        groups: Dict[tuple, Tuple[list, list, list]] = {}
        rows = g = 0
        for name, zrows, axles, vehicle in body.vehicles:
            keep.append(vehicle)
            _, joints, maps = self._plan(name, axles, vehicle)
            nz = len(zrows)
            src = np.arange(g, g + nz)
            gather.append(np.asarray(zrows, dtype=np.int64))
            axle_dst.append(np.arange(rows, rows + nz))
            start, rows, g = rows, rows + nz, g + nz
            for mp, col in ((maps or (None, None))[0], 0), ((maps or (None, None))[1], 3):
                if mp is None or (col == 3 and not wheels):   # no wheel states: no beams
                    continue
                grp = groups.setdefault((mp.shape, col), ([], [], []))
                grp[0].append(np.arange(rows, rows + mp.shape[0]))
                grp[1].append(src)
                grp[2].append(mp)
                rows += mp.shape[0]
            vehicles.append((name, joints[:rows - start], start, rows))
        empty = np.zeros(0, dtype=np.int64)
        lay = (np.concatenate(gather) if gather else empty,
               np.concatenate(axle_dst) if axle_dst else empty, rows, tuple(vehicles),
               [(np.concatenate(d), np.array(sr), np.array(ms), col)
                for (_, col), (d, sr, ms) in groups.items()], keep)
        self._layouts[key] = lay        # (the vehicles kept: their ids are not reused)
        return lay

    def states(self, body: Any) -> List[VehicleState]:
        """One :class:`VehicleState` per vehicle of ``body`` (a ``BodyState``)."""
        gather, axle_dst, rows, vehicles, groups, _ = self._layout(body, body.z.shape[1] >= 6)
        zg = body.z[gather]
        out = np.empty((rows, 3))
        out[axle_dst] = zg[:, :3]
        for dst, src, maps, col in groups:
            # each vehicle's map on its own rows only (a NaN stays in its vehicle)
            out[dst] = np.matmul(maps, zg[src, col:col + 3]).reshape(-1, 3)
        return [VehicleState(name, body.k, joints, out[a:b]) for name, joints, a, b in vehicles]
