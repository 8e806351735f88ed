"""
The vehicles of ``/vbi/markers``: one box per vehicle, or per body of a rigid-body vehicle.

:class:`VehicleBoxes` keeps which axle of a vehicle belongs to which body and the last pitch
of each body, and lays out the boxes of one step from the axle positions.  The configured
vehicles' bodies are known at the start (their models); a traffic slot's are those of its
current vehicle, announced on ``/vbi/traffic/vehicles`` (the JSON of
:class:`~vbi_twin.protocol.truck_vehicles.Admission`: ``slot`` and ``axle_bodies``, empty or
absent for a per-axle model), and change with it.  The pitches (rad, rear up +) come from the
truck state topics (``<name>/body<b>/pitch`` joints, a slot's under the slot's name).  Parked
axles of a slot (:data:`vbi_twin.core.slots.PARK`) are not drawn; a box no longer drawn is
deleted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Set, Tuple

import numpy as np

from vbi_twin.core.slots import PARK

#: Display size of the vehicles (m): axle sphere diameter, body height and overhang.
AXLE_D, BODY_H, BODY_OVERHANG = 1.0, 2.5, 1.0


@dataclass(frozen=True)
class Box:
    """
    One drawn body: marker id, ends ``lo < hi`` (m, road x), centre level (display m).

    ``pitch``: the body's pitch (rad, rear up +; None: not received yet).
    """

    idx: int
    lo: float
    hi: float
    z: float
    pitch: Optional[float]
    text: str


class VehicleBoxes:
    """
    The vehicles of a marker scene (module docstring).

    Parameters
    ----------
    vehicle : ndarray of int (n_axles,)
        Vehicle index of each axle.
    names : sequence of str
        Vehicle names (a traffic stream's: its slots ``slotNN``).
    axle_bodies : dict, optional
        Vehicle index -> the body of each of its axles (front to back), for the vehicles
        drawn body by body; the others are one box.

    """

    def __init__(self, vehicle: np.ndarray, names: Sequence[str],
                 axle_bodies: Optional[Dict[int, Sequence[int]]] = None) -> None:
        self.vehicle, self.names = np.asarray(vehicle, dtype=np.int64), list(names)
        self.axle_bodies = {v: np.asarray(b, dtype=np.int64)
                            for v, b in (axle_bodies or {}).items()}
        #: (vehicle index, body) -> last pitch received (rad, rear up +)
        self.pitch: Dict[Tuple[int, int], float] = {}
        self._drawn: Set[int] = set()

    def take_state(self, v: int, names: Sequence[str], positions: Sequence[float]) -> None:
        """Keep the body pitches of vehicle ``v`` from its state (``<name>/body<b>/pitch``)."""
        for joint, value in zip(names, positions):
            head, _, tail = joint.rpartition('/')
            part = head.rsplit('/', 1)[-1]
            if tail == 'pitch' and part.startswith('body'):
                try:
                    b = int(part[4:])
                except ValueError:
                    continue
                self.pitch[(v, b)] = float(value)

    def take_admission(self, doc: Any) -> Optional[int]:
        """
        Take a slot's new vehicle (a decoded ``/vbi/traffic/vehicles`` announcement).

        Returns the slot's vehicle index when the new vehicle is drawn body by body (its
        state topic is then worth reading), else None; an announcement that names no slot of
        the scene or has a malformed ``axle_bodies`` is ignored (the monitor counts it).
        """
        try:
            v = int(doc['slot'])
            bodies = [int(b) for b in (doc.get('axle_bodies') or ())]
        except (KeyError, TypeError, ValueError, AttributeError):
            return None
        if not 0 <= v < len(self.names) or any(b < 0 for b in bodies):
            return None
        for key in [key for key in self.pitch if key[0] == v]:
            del self.pitch[key]
        if not bodies or len(bodies) > int(np.count_nonzero(self.vehicle == v)):
            self.axle_bodies.pop(v, None)
            return None
        self.axle_bodies[v] = np.asarray(bodies, dtype=np.int64)
        return v

    def boxes(self, xs: np.ndarray, road: np.ndarray) -> Tuple[List[Box], List[int]]:
        """
        Return the boxes of one step and the ids of the boxes no longer drawn.

        ``xs`` the axle positions (m), ``road`` the display level under each axle (m).
        """
        out: List[Box] = []
        n = len(self.names)
        for v, name in enumerate(self.names):
            sel = np.flatnonzero(self.vehicle == v)
            sel = sel[xs[sel] != PARK]
            if not sel.size:
                continue
            of = self.axle_bodies.get(v)
            rigid = of is not None and of.size <= sel.size
            groups = ([(int(b), sel[:of.size][of == b]) for b in np.unique(of)] if rigid
                      else [(0, sel)])
            for b, rows in groups:
                lo = float(xs[rows].min()) - BODY_OVERHANG
                hi = float(xs[rows].max()) + BODY_OVERHANG
                pitch = self.pitch.get((v, b)) if rigid else None
                out.append(Box(v + n * b, lo, hi,
                               float(road[rows].mean()) + AXLE_D + BODY_H / 2, pitch,
                               f'{name}/body{b}' if rigid else name))
        ids = {bx.idx for bx in out}
        gone = sorted(self._drawn - ids)
        self._drawn = ids
        return out, gone


def axle_bodies(model: Any) -> Dict[int, Sequence[int]]:
    """Vehicle index -> the body of each of its axles, for the rigid-body vehicles."""
    from vbi_twin.core import vehicle_models
    from vbi_twin.core.vehicles import vehicle_axles
    out: Dict[int, Sequence[int]] = {}
    tyres = bool(model.config.solver.tyres)
    for v, cfg in enumerate(model.config.vehicles):
        rigid = vehicle_models.of_vehicle(cfg, vehicle_axles(cfg, tyres))
        if rigid is not None:
            out[v] = tuple(rigid.axle_body)
    return out
