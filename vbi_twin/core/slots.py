"""
Vehicle slots: a changing stream of vehicles on the fixed axle layout of the live twin.

The bridge node and the monitor know the vehicles of the configuration by name and axle.  A
traffic stream (vehicles that come and go) is carried on ``n`` *slots*, placeholder vehicles
``slot00``, ``slot01``, ... of ``max_axles`` axles each: a vehicle that enters takes a free
slot, its axles the first axles of the slot; the axles of a free slot (and the unused axles of
a taken one) are parked at :data:`PARK`, far off the corridor, with no load, where they change
nothing.  A slot that is released stays free for :data:`QUARANTINE` steps (and up to the
next block boundary) before it is taken again, so that no step's state and the kinematics after
it mix two vehicles in one slot.

On the block exchange (blocks of ``K`` steps) the vehicles take and leave their slots only at
block boundaries, as in the in-process stream with the same ``K``
(:class:`~vbi_twin.core.stream.VehicleSchedule`).
"""

from __future__ import annotations

from dataclasses import dataclass
import logging
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.config import AxleConfig, VehicleConfig
from vbi_twin.core.errors import ConfigError

_LOG = logging.getLogger(__name__)
#: Road coordinate (m) of a parked axle.
PARK = -1.0e4
#: Steps a released slot stays free (at least; it is taken again at a block boundary).
QUARANTINE = 4
#: Default number of axles per slot (FHWA class 13 has up to 9 axles in the TMG samples).
MAX_AXLES = 9


def slot_name(i: int) -> str:
    """Name of slot ``i`` (``slot00``, ``slot01``, ...)."""
    return f'slot{i:02d}'


def slot_vehicles(n_slots: int, max_axles: int = MAX_AXLES) -> Tuple[VehicleConfig, ...]:
    """
    Return the placeholder vehicles of the slots (the configuration's ``vehicles``).

    Each is a ``custom`` vehicle of ``max_axles`` axles 1.2 m apart with the HL93 rear-axle
    suspension (its values only give the nominal loads with which the slots register).

    Raises
    ------
    ConfigError
        If ``n_slots`` or ``max_axles`` is not in 1 .. 99.

    """
    if not 1 <= int(n_slots) <= 99:
        raise ConfigError('traffic slots', n_slots, '1 .. 99')
    if not 1 <= int(max_axles) <= 99:
        raise ConfigError('traffic max_axles', max_axles, '1 .. 99')
    axles = tuple(AxleConfig(offset=1.2 * j, body_mass=10000.0, wheel_mass=800.0,
                             stiffness=1903172.0, damping=7882.0) for j in range(max_axles))
    return tuple(VehicleConfig(preset='custom', speed=10.0, entry_time=0.0, axles=axles,
                               name=slot_name(i)) for i in range(int(n_slots)))


@dataclass
class Occupant:
    """A vehicle in a slot: its name, the first step it is there, its static axle loads (N)."""

    name: str
    slot: int
    since: int
    loads: Tuple[float, ...]


class SlotTable:
    """
    Which vehicle occupies which slot.

    Parameters
    ----------
    n_slots, max_axles : int
        Layout (see :func:`slot_vehicles`).

    """

    def __init__(self, n_slots: int, max_axles: int) -> None:
        self.n_slots = int(n_slots)
        self.max_axles = int(max_axles)
        self.occupant: List[Optional[Occupant]] = [None] * self.n_slots
        self.free_from = [0] * self.n_slots
        self.by_name: Dict[str, int] = {}
        self.overflow = 0

    def take(self, name: str, k: int, loads: Sequence[float]) -> Optional[int]:
        """
        Put vehicle ``name`` into a free slot from step ``k``; return the slot (None: no room).

        Raises
        ------
        ConfigError
            If the vehicle has more axles than a slot.

        """
        if len(loads) > self.max_axles:
            raise ConfigError('vehicle axles', len(loads), f'at most {self.max_axles} per slot')
        for i in range(self.n_slots):
            if self.occupant[i] is None and self.free_from[i] <= k:
                self.occupant[i] = Occupant(name, i, k, tuple(float(w) for w in loads))
                self.by_name[name] = i
                return i
        self.overflow += 1
        return None

    def release(self, name: str, k: int) -> int:
        """Free the slot of ``name`` from step ``k`` (taken again QUARANTINE steps later)."""
        i = self.by_name.pop(name)
        self.occupant[i] = None
        self.free_from[i] = k + QUARANTINE
        return i

    def axle_index(self, i: int, n_axles: int) -> np.ndarray:
        """Return the slot-layout indices of the first ``n_axles`` axles of slot ``i``."""
        return i * self.max_axles + np.arange(n_axles)

    @property
    def n_taken(self) -> int:
        """Number of occupied slots."""
        return sum(o is not None for o in self.occupant)


class SlotFleet:
    """
    A stream of vehicles (:class:`~vbi_twin.core.stream.VehicleSchedule`) on the slot layout.

    The truck-node side of a traffic stream on the block exchange of ``block_steps`` steps.
    At every block boundary ``e`` (after the steps up to ``e`` were taken) :meth:`boundary`
    admits the vehicles due in the next block (each takes a free slot) and lets leave those
    past the corridor, exactly as :class:`~vbi_twin.core.stream.TrafficStream` with the same
    ``block_steps``; :meth:`kinematics` gives the slot axles' positions at the steps of the
    next block, and :meth:`step_block` advances the present vehicles through it.

    Parameters
    ----------
    model : Model
        The twin's model (its ``fleet`` is the slot placeholders).
    table : SlotTable
        The slots.
    vehicles : iterable of VehicleConfig
        The stream, in non-decreasing entry time (more can be added with :meth:`extend`).
    block_steps : int
        Steps per block (1: the fleet may change at every step).

    Attributes
    ----------
    no_slot, too_many_axles : int
        Vehicles skipped because every slot was taken / because they have too many axles.

    """

    def __init__(self, model: Any, table: SlotTable, vehicles: Iterable[VehicleConfig],
                 block_steps: int = 1) -> None:
        from vbi_twin.core.stepper import BridgeStepper
        from vbi_twin.core.stream import DynamicFleet, VehicleSchedule
        self.dt = model.dt
        self.table = table
        cfg = model.config
        self.fleet = DynamicFleet(cfg.corridor_length, cfg.solver.gravity, model.structure.nm,
                                  model.profile, cfg.solver.tyres)
        self.schedule = VehicleSchedule(vehicles, self.fleet, self.dt,
                                        model.structure.span('deck'), block_steps=block_steps)
        self.road = BridgeStepper(model.structure, model.profile)
        self.n = table.n_slots * table.max_axles
        self.no_slot = 0
        self.too_many_axles = 0
        self._version = -1
        self._rows = np.zeros(0, dtype=np.int64)

    @property
    def block_steps(self) -> int:
        """Steps per block."""
        return self.schedule.block_steps

    def extend(self, vehicles: Iterable[VehicleConfig]) -> None:
        """Add vehicles at the end of the stream."""
        self.schedule.extend(vehicles)

    def drop_pending(self) -> int:
        """Drop the vehicles of the stream not admitted yet; return how many (a live reset)."""
        return self.schedule.drop_pending()

    def _layout(self) -> None:
        """Slot-layout index of every axle of the present vehicles (fleet order)."""
        if self._version == self.fleet.version:
            return
        rows = []
        fl = self.fleet.fleet
        for i, v in enumerate(self.fleet.vehicles):
            n = int(np.count_nonzero(fl.vehicle == i))
            rows.append(self.table.axle_index(self.table.by_name[v.name], n))
        self._rows = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
        self._version = self.fleet.version

    def boundary(self, e: int) -> List[Tuple[Occupant, Any]]:
        """
        Admit the vehicles due in the block after step ``e``; release those that have left.

        Called once per block boundary (``e % block_steps == 0``) before the kinematics of
        the next block are planned; nothing happens at other steps.

        Returns
        -------
        list of (Occupant, Arrival)
            The vehicles that took a slot (from step ``e`` on).

        """
        out = []
        for a in self.schedule.admit(e):
            name = a.vehicle.name
            loads = self.fleet.fleet.static_loads[self.fleet.axles_of(
                self.fleet.names.index(name))]
            try:
                slot = self.table.take(name, e, loads)
            except ConfigError as exc:
                slot = None
                self.too_many_axles += 1
                _LOG.warning('vehicle %s skipped: %s', name, exc)
            else:
                if slot is None:
                    self.no_slot += 1
                    _LOG.warning('vehicle %s skipped: all %d slots are taken at step %d',
                                 name, self.table.n_slots, e)
            if slot is None:
                self.schedule.withdraw(name)
            else:
                out.append((self.table.occupant[slot], a))
        for name in self.schedule.depart(e):
            self.table.release(name, e)
        self._layout()
        return out

    def kinematics(self, k: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Positions (m), velocities (m/s) and static loads (N) of the slot axles at step ``k``.

        For the vehicles present now (parked axles: :data:`PARK`, 0, 0).
        """
        self._layout()
        x = np.full(self.n, PARK)
        xd = np.zeros(self.n)
        loads = np.zeros(self.n)
        px, pv = self.fleet.stepper.kinematics(k * self.dt)
        x[self._rows] = px
        xd[self._rows] = pv
        loads[self._rows] = self.fleet.fleet.static_loads
        return x, xd, loads

    def step_block(self, k0: int, rows: int, bridge: Optional[np.ndarray] = None,
                   engaged: Optional[np.ndarray] = None
                   ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Advance the present vehicles from step ``k0 - 1`` through ``k0 + rows - 1``.

        Parameters
        ----------
        k0, rows : int
            First step and number of steps of the block.
        bridge : ndarray, shape (rows, n_slot_axles, 3), optional
            The bridge's surfaces ``(s, ds/dt, d2s/dt2)`` under the slot axles (None: nobody
            is on the corridor).
        engaged : ndarray of bool, shape (n_slot_axles,), optional
            Slot axles whose vehicle the planned kinematics put on the corridor in the block;
            they take the bridge's surface, every other axle the road alone (the same value
            off the corridor).  None with ``bridge``: every axle takes the bridge's.

        Returns
        -------
        x, xdot, f : ndarray, shape (rows, n_slot_axles)
            Positions (m), velocities (m/s) and contact forces (N) in the slot layout (parked
            axles: :data:`PARK`, 0, 0).

        """
        self._layout()
        stepper = self.fleet.stepper
        na = len(self._rows)
        px, pv = np.empty((rows + 1, na)), np.empty((rows + 1, na))
        for j in range(rows + 1):
            px[j], pv[j] = stepper.kinematics((k0 - 1 + j) * self.dt)
        surf = np.empty((rows, na, 4))
        for j in range(rows):
            surf[j] = self.road.surface(px[j + 1], pv[j + 1], px[j])
        if bridge is not None and na:
            use = (np.ones(na, dtype=bool) if engaged is None else engaged[self._rows])
            surf[:, use, :3] = bridge[:, self._rows[use], :]
        f = stepper.step_block(surf)
        x = np.full((rows, self.n), PARK)
        xd = np.zeros((rows, self.n))
        fs = np.zeros((rows, self.n))
        x[:, self._rows] = px[1:]
        xd[:, self._rows] = pv[1:]
        fs[:, self._rows] = f
        return x, xd, fs

    def tyred(self) -> np.ndarray:
        """Slot axles (bool, slot layout) whose present vehicle's wheel rides on a tyre."""
        self._layout()
        out = np.zeros(self.n, dtype=bool)
        out[self._rows] = self.fleet.fleet.tyred
        return out

    def counters(self) -> Dict[str, int]:
        """Admitted, departed, skipped vehicles and the slots in use."""
        sc = self.schedule
        return {'admitted': sc.admitted, 'departed': sc.departed, 'present': len(sc.present),
                'late': sc.late, 'invalid': sc.invalid, 'no_slot': self.no_slot,
                'too_many_axles': self.too_many_axles, 'slots_taken': self.table.n_taken}


def _boundary_after(k: int, kb: int) -> int:
    """Return the first multiple of ``kb`` at or after step ``k``."""
    return -(-k // kb) * kb


@dataclass(frozen=True)
class SlotPlan:
    """What a traffic run on the live twin needs: slots, axles per slot and its duration (s)."""

    n_slots: int
    max_axles: int
    duration: float
    n_vehicles: int


def plan_slots(vehicles: Iterable[VehicleConfig], corridor_length: float, dt: float,
               free_vibration: float, gravity: float = 9.81, spare: int = 1,
               block_steps: int = 1) -> SlotPlan:
    """
    Slots and duration for a known stream (a feed file) on blocks of ``block_steps`` steps.

    Each vehicle holds its slot from the block boundary at or before its admission step to
    :data:`QUARANTINE` steps after the boundary at or after its departure (it is taken again
    at the next boundary from there); the plan has the largest number held at once plus
    ``spare``, and lasts until the last vehicle has left and the structures have had
    ``free_vibration`` seconds (plus 0.5 s).

    Raises
    ------
    ConfigError
        If the stream has no vehicle.

    """
    from vbi_twin.core.vehicles import build_fleet
    events: List[Tuple[int, int]] = []
    max_axles, last, n = 1, 0, 0
    for v in vehicles:
        fl = build_fleet([v], corridor_length, gravity)
        x0, d, s, te = fl.kin.T
        far = np.where(d > 0, corridor_length, 0.0)
        t_leave = float(np.max(te + np.maximum(d * (far - x0), 0.0) / s))
        kb = int(block_steps)
        k_in = max(0, int(np.floor(v.entry_time / dt)) - 1) // kb * kb
        k_out = _boundary_after(_boundary_after(int(np.ceil(t_leave / dt)) + 1, kb)
                                + QUARANTINE, kb)
        events += [(k_in, 1), (k_out, -1)]
        max_axles = max(max_axles, fl.n_axles)
        last = max(last, k_out)
        n += 1
    if not n:
        raise ConfigError('traffic feed', 'no vehicle', 'at least one usable record')
    held = peak = 0
    for _, change in sorted(events, key=lambda e: (e[0], e[1])):
        held += change
        peak = max(peak, held)
    return SlotPlan(peak + int(spare), max_axles, last * dt + free_vibration + 0.5, n)
