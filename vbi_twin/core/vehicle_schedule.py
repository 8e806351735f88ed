"""
The vehicles present in a traffic stream, and when they enter and leave the model.

- :class:`DynamicFleet`: the vehicles currently in the model, as a
  :class:`~vbi_twin.core.stepper.FleetStepper` rebuilt (sprung-mass states and contact forces
  carried over) when the set changes;
- :class:`VehicleSchedule`: when the vehicles of a time-ordered stream enter and leave a
  :class:`DynamicFleet`, per step or per block of steps (:class:`Arrival` per vehicle in);
- :func:`deck_times`: when a vehicle's first axle reaches the deck and its last axle leaves it.

The in-process :class:`~vbi_twin.core.stream.TrafficStream` and the truck node's
:class:`~vbi_twin.core.slots.SlotFleet` both use them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import itertools
import logging
import math
from typing import Iterable, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.config import VehicleConfig
from vbi_twin.core.model import STEPS_PER_PERIOD
from vbi_twin.core.profiles import ProfileArrays
from vbi_twin.core.stepper import FleetStepper
from vbi_twin.core.vehicles import build_fleet, Fleet, time_off_deck, VEH_COLUMNS

_LOG = logging.getLogger(__name__)


def _empty_fleet() -> Fleet:
    return Fleet(np.zeros((0, VEH_COLUMNS)), np.zeros((0, 4)), np.zeros(0, dtype=np.int64), ())


class DynamicFleet:
    """
    The vehicles currently in the model, as a :class:`FleetStepper` rebuilt when they change.

    Parameters
    ----------
    corridor_length : float
        Length of the corridor (m).
    gravity : float
        g (m/s^2) for the static loads.
    nm : ndarray
        Newmark constants of the structural model.
    profile : ProfileArrays
        Road profile (initial static equilibrium of arriving vehicles).
    tyres : bool
        Put every interacting axle on a tyre (``solver.tyres``,
        :func:`~vbi_twin.core.vehicles.build_fleet`).

    Attributes
    ----------
    vehicles : list of VehicleConfig
        Present vehicles, in the order of their axles in :attr:`fleet`.
    fleet : Fleet
        Their axle arrays.
    stepper : FleetStepper
        Their sprung-mass states (``stepper.z``, one row per axle).
    forces : ndarray (n_axles,)
        Contact force of each axle at the current step (N, compression +): the forces the
        block coupling holds while it predicts the next block.  An arriving vehicle starts
        with its static loads (it stands in static equilibrium); a driver that steps the
        fleet keeps the others up to date, and rebuilds carry them over.
    version : int
        Incremented at every change of the axle set.

    """

    def __init__(self, corridor_length: float, gravity: float, nm: np.ndarray,
                 profile: ProfileArrays, tyres: bool = False) -> None:
        self.corridor_length = corridor_length
        self.gravity = gravity
        self.tyres = tyres
        self.nm = nm
        self.profile = profile
        self.vehicles: List[VehicleConfig] = []
        self.fleet = _empty_fleet()
        self.stepper = FleetStepper(self.fleet, nm, profile)
        self.forces = np.zeros(0)
        self.version = 0

    @property
    def names(self) -> Tuple[str, ...]:
        """Names of the present vehicles."""
        return tuple(v.name for v in self.vehicles)

    def axles_of(self, i: int) -> np.ndarray:
        """Axle indices (rows of :attr:`fleet`) of present vehicle ``i``."""
        return np.flatnonzero(self.fleet.vehicle == i)

    def add(self, vehicle: VehicleConfig) -> None:
        """Add a vehicle (in static equilibrium at its start position)."""
        self._rebuild(self.vehicles + [vehicle], list(range(len(self.vehicles))) + [-1])

    def remove(self, indices: Sequence[int]) -> None:
        """Remove the present vehicles at ``indices``; the others keep their states."""
        drop = set(indices)
        keep = [i for i in range(len(self.vehicles)) if i not in drop]
        self._rebuild([self.vehicles[i] for i in keep], keep)

    def _rebuild(self, vehicles: List[VehicleConfig], sources: List[int]) -> None:
        old = [(self.stepper.z[self.axles_of(i)].copy(), self.forces[self.axles_of(i)].copy())
               if i >= 0 else None for i in sources]
        fleet = (build_fleet(vehicles, self.corridor_length, self.gravity, self.tyres)
                 if vehicles else _empty_fleet())
        stepper = FleetStepper(fleet, self.nm, self.profile)
        forces = fleet.static_loads.copy()
        for j, state in enumerate(old):
            if state is not None:
                rows = np.flatnonzero(fleet.vehicle == j)
                stepper.z[rows], forces[rows] = state
        self.vehicles, self.fleet, self.stepper, self.forces = vehicles, fleet, stepper, forces
        self.version += 1


def deck_times(vehicle_kin: np.ndarray, deck: Tuple[float, float]) -> Tuple[float, float]:
    """
    Return the times (s) a vehicle's first axle reaches the deck and its last axle leaves it.

    Parameters
    ----------
    vehicle_kin : ndarray (n_axles, 4)
        The vehicle's rows of ``Fleet.kin``.
    deck : (float, float)
        Road coordinates of the deck ends (m).

    """
    x0, d, v, te = vehicle_kin.T
    near = np.where(d > 0, deck[0], deck[1])
    t_on = float(np.min(te + np.maximum(d * (near - x0), 0.0) / v))
    fl = Fleet(np.zeros((len(x0), 6)), vehicle_kin, np.zeros(len(x0), dtype=np.int64), ('',))
    return t_on, time_off_deck(fl, deck[0], deck[1])


@dataclass(frozen=True)
class Arrival:
    """
    A vehicle that entered the model.

    Attributes
    ----------
    vehicle : VehicleConfig
        The vehicle as added (its name made unique among the present ones).
    t_on, t_off : float
        Times (s) its first axle reaches and its last axle leaves the deck.
    k_depart : int
        Step from which its last axle is past the corridor end (it leaves the model then).

    """

    vehicle: VehicleConfig
    t_on: float
    t_off: float
    k_depart: int


class VehicleSchedule:
    """
    When the vehicles of a time-ordered stream enter and leave a :class:`DynamicFleet`.

    A vehicle is due at step ``max(0, floor(entry_time / dt) - 1)`` (before it starts to move;
    standing on rigid ground it changes nothing) and leaves from the first step after its last
    axle has passed the corridor end.  With blocks of ``block_steps`` steps (the block
    coupling, one exchange per block) the fleet changes only at block boundaries, the steps
    ``k`` with ``k % block_steps == 0``: a vehicle enters at the last boundary at or before the
    step it is due (still standing) and leaves at the first boundary at or after its departure
    step (past the corridor), so the results do not depend on ``block_steps`` through the
    admissions.  Call :meth:`admit` and :meth:`depart` with the current step before advancing
    the fleet from it; the next steps at which something happens are :attr:`next_arrival` and
    :attr:`next_departure`.

    Parameters
    ----------
    vehicles : iterable of VehicleConfig
        Vehicles in non-decreasing ``entry_time``; a vehicle whose entry time is already past
        is skipped (``late``), as is one whose suspension the time step cannot resolve
        (``invalid``: body period below 20 steps, the check of ``build_model``).
    fleet : DynamicFleet
        The fleet to add the vehicles to and remove them from.
    dt : float
        Time step (s).
    deck : (float, float)
        Road coordinates (m) of the deck ends.
    block_steps : int, optional
        Steps per block (1: the fleet may change at every step).

    Attributes
    ----------
    present : list of Arrival
        Vehicles in the model, in the order of ``fleet.vehicles``.
    admitted, departed, late, invalid : int
        Counters.

    """

    def __init__(self, vehicles: Iterable[VehicleConfig], fleet: DynamicFleet, dt: float,
                 deck: Tuple[float, float], block_steps: int = 1) -> None:
        if block_steps < 1:
            raise ValueError(f'block_steps = {block_steps}, expected >= 1')
        self.block_steps = int(block_steps)
        self._source = iter(vehicles)
        self.fleet = fleet
        self.dt = dt
        self.deck = deck
        self.present: List[Arrival] = []
        self._next: Optional[Tuple[int, VehicleConfig]] = None
        self._exhausted = False
        self._serial = 0
        self.admitted = self.departed = self.late = self.invalid = 0

    @property
    def next_arrival(self) -> Optional[int]:
        """Step at which the next vehicle enters, None when the stream has ended."""
        nxt = self._peek()
        return None if nxt is None else nxt[0] // self.block_steps * self.block_steps

    @property
    def next_departure(self) -> Optional[int]:
        """Step from which the next present vehicle leaves, None when none is present."""
        if not self.present:
            return None
        kb = self.block_steps
        return -(-min(a.k_depart for a in self.present) // kb) * kb

    @property
    def exhausted(self) -> bool:
        """No vehicle is left to come."""
        return self._peek() is None

    def _peek(self) -> Optional[Tuple[int, VehicleConfig]]:
        if self._next is None and not self._exhausted:
            try:
                v = next(self._source)
            except StopIteration:
                self._exhausted = True
                return None
            self._next = (max(0, int(math.floor(v.entry_time / self.dt)) - 1), v)
        return self._next

    def _unusable(self, v: VehicleConfig) -> Optional[str]:
        fl = build_fleet([v], self.fleet.corridor_length, self.fleet.gravity)
        for j in range(fl.n_axles):
            mv, _, kv = fl.veh[j, :3]
            if fl.veh[j, 4] > 0 and mv > 0:
                f = math.sqrt(kv / mv) / (2 * math.pi)
                if self.dt > 1.0 / (STEPS_PER_PERIOD * f):
                    return (f'axle {j} body frequency {f:.3g} Hz needs dt <= '
                            f'{1.0 / (STEPS_PER_PERIOD * f):.3g} s')
        return None

    def admit(self, k: int) -> List[Arrival]:
        """Add to the fleet every vehicle due at step ``k`` (or in the block it starts)."""
        out: List[Arrival] = []
        kb = self.block_steps
        if k % kb:
            return out
        nxt = self._peek()
        while nxt is not None and nxt[0] <= k + kb - 1:
            self._next = None
            a = self._admit(nxt[1], k)
            if a is not None:
                out.append(a)
            nxt = self._peek()
        return out

    def _admit(self, v: VehicleConfig, k: int) -> Optional[Arrival]:
        if v.entry_time < k * self.dt - 1e-12:
            self.late += 1
            _LOG.warning('vehicle %s skipped: entry time %.4f s is before the stream time %.4f s'
                         ' (vehicles must come in time order)', v.name, v.entry_time,
                         k * self.dt)
            return None
        bad = self._unusable(v)
        if bad is not None:
            self.invalid += 1
            _LOG.warning('vehicle %s skipped: %s', v.name, bad)
            return None
        if v.name in self.fleet.names:
            self._serial += 1
            v = replace(v, name=f'{v.name}#{self._serial}')
        self.fleet.add(v)
        rows = self.fleet.fleet.kin[self.fleet.axles_of(len(self.fleet.vehicles) - 1)]
        t_on, t_off = deck_times(rows, self.deck)
        x0, d, s, te = rows.T
        far = np.where(d > 0, self.fleet.corridor_length, 0.0)
        t_leave = float(np.max(te + np.maximum(d * (far - x0), 0.0) / s))
        a = Arrival(v, t_on, t_off, int(math.ceil(t_leave / self.dt)) + 1)
        self.present.append(a)
        self.admitted += 1
        return a

    def extend(self, vehicles: Iterable[VehicleConfig]) -> None:
        """Append vehicles to the stream (a live source: the stream goes on after its end)."""
        rest = [self._next[1]] if self._next is not None else []
        self._next = None
        self._source = itertools.chain(rest, self._source, vehicles) if not self._exhausted \
            else itertools.chain(rest, vehicles)
        self._exhausted = False

    def drop_pending(self) -> int:
        """
        Drop the vehicles of the stream that have not entered yet; return how many.

        For a live source (its vehicles in memory): the stream is empty afterwards, and
        :meth:`extend` starts it again.  A lazy source (a file) is read to its end.
        """
        n = (self._next is not None) + sum(1 for _ in self._source)
        self._next, self._source, self._exhausted = None, iter(()), True
        return n

    def withdraw(self, name: str) -> None:
        """Take a present vehicle out of the fleet at once (e.g. no room for it downstream)."""
        for i, a in enumerate(self.present):
            if a.vehicle.name == name:
                self.fleet.remove([i])
                del self.present[i]
                self.admitted -= 1
                return
        raise KeyError(name)

    def depart(self, k: int) -> List[str]:
        """Remove from the fleet every vehicle whose departure step is ``k`` or earlier."""
        if k % self.block_steps:
            return []
        gone = [i for i, a in enumerate(self.present) if a.k_depart <= k]
        if not gone:
            return []
        names = [self.present[i].vehicle.name for i in gone]
        self.fleet.remove(gone)
        drop = set(gone)
        self.present = [a for i, a in enumerate(self.present) if i not in drop]
        self.departed += len(gone)
        return names
