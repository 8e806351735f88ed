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

    def states(self, body: Any) -> List[VehicleState]:
        """One :class:`VehicleState` per vehicle of ``body`` (a ``BodyState``)."""
        out = []
        for name, zrows, axles, vehicle in body.vehicles:
            z = body.z[zrows, :3]
            joints = tuple(self.ids[a] for a in axles)
            ro, bo = self._readout(vehicle)
            rows = [z]
            if ro is not None:
                rows.append(ro[1] @ z)
                joints += tuple(f'{name}/{n}' for n in ro[0])
            if bo is not None and body.z.shape[1] >= 6:
                rows.append(bo[1] @ body.z[zrows, 3:6])
                joints += tuple(f'{name}/{n}' for n in bo[0])
            z = np.vstack(rows) if len(rows) > 1 else z
            out.append(VehicleState(name, body.k, joints, z))
        return out
