"""
The vehicles of one truck node behind one interface: configured vehicles or traffic slots.

:class:`~vbi_twin.protocol.truck_side.TruckSide` plans, steps and reports the vehicles of its
node through these two adapters: :class:`ConfiguredVehicles` (vehicles of the configuration, a
:class:`~vbi_twin.core.stepper.FleetStepper`) and :class:`SlotVehicles` (a traffic stream on
slots, a :class:`~vbi_twin.core.slots.SlotFleet`).  Each gives the kinematics of a step, what
changes at a block boundary, and steps a block on the bridge's surfaces or the road alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.slots import slot_name
from vbi_twin.core.stepper import BridgeStepper, FleetStepper
from vbi_twin.core.vehicles import Fleet


#: A vehicle of a body state: its name, its rows of ``z``, its axles (indices into the node's
#: axles) and its configuration.
Owner = Tuple[str, np.ndarray, np.ndarray, Any]


@dataclass(frozen=True)
class BodyState:
    """
    Body states ``z`` (rows, >= 3: m up +, m/s, m/s^2) of our vehicles' axles at step ``k``.

    ``vehicles``: the vehicle of each group of rows (:data:`Owner`), read into the state
    messages by :class:`~vbi_twin.protocol.truck_states.StateReadout`.
    """

    k: int
    z: np.ndarray
    vehicles: Tuple[Owner, ...] = ()


@dataclass(frozen=True)
class Admission:
    """A vehicle of a traffic stream that took a slot (a ``/vbi/traffic/vehicles`` message)."""

    step: int
    slot: int
    vehicle: str
    loads_N: Tuple[float, ...]
    t_on: float
    t_off: float
    speed: float
    direction: int
    #: The vehicle's model (``sprung_mass``, ``rigid_truck``, ``tractor_semitrailer``, ...).
    model: str = 'sprung_mass'
    #: A rigid-body vehicle's body of each axle, front to rear (empty: per-axle model).
    axle_bodies: Tuple[int, ...] = ()
    #: Centre of mass of each body (m behind the front axle; empty: per-axle model).
    body_x_cg: Tuple[float, ...] = ()
    #: Hinge joining body ``i`` to body ``i + 1`` (m behind the front axle).
    hinges: Tuple[float, ...] = ()
    #: The run of the bridge (``vbi/reset``) the vehicle takes part in.
    run: int = 1


#: ``(axle_bodies, body_x_cg, hinges)`` of :func:`body_layout`.
Layout = Tuple[Tuple[int, ...], Tuple[float, ...], Tuple[float, ...]]


def body_layout(vehicle: Any, tyres: bool) -> Layout:
    """
    ``(axle_bodies, body_x_cg, hinges)`` of a vehicle's rigid-body model (empty: per-axle).

    What a viewer needs to draw the bodies of a traffic slot's vehicle, announced with it.
    """
    from vbi_twin.core.vehicle_models import of_vehicle
    from vbi_twin.core.vehicles import vehicle_axles
    rigid = of_vehicle(vehicle, vehicle_axles(vehicle, tyres))
    if rigid is None:
        return (), (), ()
    return (tuple(int(b) for b in rigid.axle_body),
            tuple(float(b.x_cg) for b in rigid.bodies),
            tuple(float(h) for h in rigid.hinges))


def segment_ends(cuts: Sequence[int], rows: int) -> List[int]:
    """Return the ends of the segments of a block of ``rows`` steps cut after ``cuts``."""
    return list(cuts) + ([rows] if not cuts or cuts[-1] < rows else [])


class WheelWatch:
    """
    Separations of the wheels on tyres (a wheel off the road: tyre force 0) over the run.

    Attributes
    ----------
    separations : int
        Times a wheel on a tyre left the road.
    airborne_steps : int
        Axle-steps spent off the road.
    airborne : bool
        Whether a wheel is off the road at the last step stepped.

    """

    def __init__(self, any_tyres: bool = False) -> None:
        self.separations = 0
        self.airborne_steps = 0
        self.airborne = False
        self.any_tyres = any_tyres      # reported from the start (else from the first tyre)
        self._off = np.zeros(0, dtype=bool)

    def watch(self, f: np.ndarray, tyred: np.ndarray) -> None:
        """Count the steps (rows of ``f`` (N), axle columns) with a tyred wheel in the air."""
        if f.shape[0] == 0 or not tyred.any():
            self.airborne = False
            self._off = np.zeros(f.shape[1], dtype=bool)
            return
        self.any_tyres = True
        off = (f <= 0.0) & tyred
        prev = self._off if self._off.shape == tyred.shape else np.zeros_like(tyred)
        before = np.vstack([prev[None, :], off[:-1]])
        self.separations += int(np.count_nonzero(off & ~before))
        self.airborne_steps += int(np.count_nonzero(off))
        self._off = off[-1].copy()
        self.airborne = bool(self._off.any())

    def values(self) -> dict:
        """Return the status keys of the tyres (none when no wheel rides on a tyre)."""
        if not self.any_tyres:
            return {}
        return {'tyres/separations': self.separations,
                'tyres/airborne_steps': self.airborne_steps,
                'tyres/airborne': self.airborne}


class ConfiguredVehicles:
    """The configured vehicles ``chosen`` (indices into the fleet's names)."""

    def __init__(self, model: Any, chosen: Sequence[int]) -> None:
        fleet = model.fleet
        mask = np.isin(fleet.vehicle, chosen)
        self.sub = Fleet(fleet.veh[mask], fleet.kin[mask], fleet.vehicle[mask], fleet.names)
        self.stepper = FleetStepper(self.sub, model.structure.nm, model.profile)
        self.road = BridgeStepper(model.structure, model.profile)
        self.dt = model.dt
        self.axles = np.flatnonzero(mask)
        self.vehicle = np.unique(self.sub.vehicle, return_inverse=True)[1]
        self.n_vehicles = len(chosen)
        self.static_loads = self.sub.static_loads
        self.wheels = WheelWatch(bool(self.sub.tyred.any()))
        self._owners = tuple(
            (fleet.names[v], rows, rows, model.config.vehicles[v])
            for v in sorted(chosen) for rows in [np.flatnonzero(self.sub.vehicle == v)])

    def body_state(self, k: int) -> BodyState:
        """Return the body states of the vehicles now (after step ``k``)."""
        return BodyState(k, self.stepper.z.copy(), self._owners)

    def boundary(self, e: int) -> Tuple[List[Admission], np.ndarray]:
        """Nothing changes at a block boundary: no admission, no axle."""
        return [], np.zeros(0, dtype=np.int64)

    def kinematics(self, k: int) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]:
        """Axle positions (m) and velocities (m/s) at step ``k``; no loads (None)."""
        x, xd = self.stepper.kinematics(k * self.dt)
        return x, xd, None

    def step_block(self, k0: int, rows: int, bridge: Optional[np.ndarray],
                   engaged: np.ndarray, cuts: Sequence[int]) -> tuple:
        """
        Step the sprung masses through the steps ``k0 .. k0 + rows - 1``.

        ``bridge`` (rows, n, 3): the bridge's surfaces (None: the road alone); ``cuts``: rows
        after which a :class:`BodyState` is taken.  Returns ``(x, xdot, f, bodies)``: arrays
        (rows, n) of positions (m), velocities (m/s), contact forces (N, compression +).
        """
        n = len(self.axles)
        px, pv = np.empty((rows + 1, n)), np.empty((rows + 1, n))
        for j in range(rows + 1):
            px[j], pv[j], _ = self.kinematics(k0 - 1 + j)
        surf = np.zeros((rows, n, 4))
        if bridge is None:
            for j in range(rows):
                surf[j] = self.road.surface(px[j + 1], pv[j + 1], px[j])
        else:
            surf[:, :, :3] = bridge
        # in one kernel call per segment that ends at a step of a body-state message
        parts, bodies, j0 = [], [], 0
        for j1 in segment_ends(cuts, rows):
            parts.append(self.stepper.step_block(surf[j0:j1]))
            if j1 in cuts:
                bodies.append(self.body_state(k0 + j1 - 1))
            j0 = j1
        f = np.concatenate(parts)
        self.wheels.watch(f, self.sub.tyred)
        return px[1:], pv[1:], f, bodies


class SlotVehicles:
    """The slots of a traffic stream (:class:`~vbi_twin.core.slots.SlotFleet`)."""

    def __init__(self, model: Any, slots: Any) -> None:
        self.slots = slots
        fleet = model.fleet
        self.axles = np.arange(fleet.n_axles)
        self.vehicle = np.asarray(fleet.vehicle, dtype=np.int64)
        self.n_vehicles = len(fleet.names)
        self.static_loads = None
        self.tyres = bool(model.config.solver.tyres)
        self.wheels = WheelWatch(self.tyres)

    def boundary(self, e: int) -> Tuple[List[Admission], np.ndarray]:
        """Admissions and departures at boundary ``e``; the admitted vehicles' slot axles."""
        out, idx = [], []
        table = self.slots.table
        for occ, a in self.slots.boundary(e):
            v = a.vehicle
            out.append(Admission(occ.since, occ.slot, occ.name, occ.loads, a.t_on, a.t_off,
                                 v.speed, v.direction, str(v.model),
                                 *body_layout(v, self.tyres)))
            idx.append(table.axle_index(occ.slot, len(occ.loads)))
        return out, (np.concatenate(idx) if idx else np.zeros(0, dtype=np.int64))

    def kinematics(self, k: int) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]:
        """Slot axle positions (m), velocities (m/s) and static loads (N) at step ``k``."""
        return self.slots.kinematics(k)

    def body_state(self, k: int) -> BodyState:
        """Return the body states of the present vehicles (after step ``k``), named by slot."""
        dyn, table = self.slots.fleet, self.slots.table
        owners = []
        for i, v in enumerate(dyn.vehicles):
            zrows = np.flatnonzero(dyn.fleet.vehicle == i)
            slot = table.by_name[v.name]
            owners.append((slot_name(slot), zrows,
                           table.axle_index(slot, len(zrows)), v))
        return BodyState(k, dyn.stepper.z.copy(), tuple(owners))

    def step_block(self, k0: int, rows: int, bridge: Optional[np.ndarray],
                   engaged: np.ndarray, cuts: Sequence[int]) -> tuple:
        """As :meth:`ConfiguredVehicles.step_block`: the body states named by slot."""
        parts, bodies, j0 = [], [], 0
        for j1 in segment_ends(cuts, rows):
            parts.append(self.slots.step_block(k0 + j0, j1 - j0,
                                               None if bridge is None else bridge[j0:j1],
                                               engaged))
            if j1 in cuts:
                bodies.append(self.body_state(k0 + j1 - 1))
            j0 = j1
        x, xd, f = (np.concatenate([p[i] for p in parts]) for i in range(3))
        self.wheels.watch(f, self.slots.tyred())
        return x, xd, f, bodies
