"""
In-process traffic streams: many vehicles over a long time, with per-crossing 1+IM.

:class:`TrafficStream` runs an unbounded sequence of vehicles (for instance from a
weigh-in-motion feed through :func:`vbi_twin.core.traffic.vehicles_from_records`) over the
corridor with the same kernels as :func:`vbi_twin.core.simulate.simulate`.  Only the vehicles
currently present are in the model: a vehicle enters the model just before it starts moving
(``entry_time``; until then it would stand still on rigid ground, which changes nothing) and
leaves it once its last axle is past the corridor end.  Each time the set changes, the axle
arrays are rebuilt with :func:`vbi_twin.core.vehicles.build_fleet` and the sprung-mass states
of the vehicles that stay are carried over (:class:`DynamicFleet`); the structural state
(:class:`~vbi_twin.core.stepper.BridgeStepper`) runs on untouched.  Memory stays bounded: no
history is kept beyond the current segment of at most ``max_segment_steps`` steps.

Crossings
---------
A vehicle occupies the deck from the time ``t_on`` its first axle reaches the deck to the time
``t_off`` its last axle leaves it (from its kinematics, exactly as
:func:`~vbi_twin.core.vehicles.time_off_deck`).  Its crossing window runs over the steps
``floor(t_on / dt)`` to ``ceil((t_off + free_vibration) / dt)`` (``solver.free_vibration``).
Windows that overlap are merged into one crossing, so a crossing is a time during which the
deck carries at least one axle, plus the free vibration after the last one leaves; a vehicle
that reaches the deck during that free vibration joins the crossing.  Per crossing:

- ``1+IM = max |w_dyn| / max |w_static|`` over the window, ``w`` the deck midspan deflection,
  and the same with the midspan moment ``EI w''`` (:func:`vbi_twin.core.impact.impact_factor`);
- ``w_static`` is the quasi-static sweep of the axles present, their static loads at their
  positions at every step, with the influence vectors of
  :func:`vbi_twin.core.responses.influence_vectors` (the computation of
  :func:`vbi_twin.core.responses.quasi_static`, done segment by segment);
- the contact-force extremes of the axles on the corridor, wheel lift-off, and a flag when
  1+IM exceeds ``limit`` (default 1.33).

A single vehicle alone reproduces :func:`~vbi_twin.core.simulate.simulate` of that vehicle
(same window, same kernels; only the time origin of a segment differs, a round-off effect).

Engines
-------
``'compiled'`` (default) runs each segment between events (an arrival, a departure, the end of
a crossing window, or ``max_segment_steps``) with the compiled loop
:func:`vbi_twin.core.kernels.run_steps` (the loop of
:func:`~vbi_twin.core.simulate.simulate`, from the segment's global step index) over the fixed
axle set of the segment; it honours ``solver.coupling``.  ``'step'`` drives
:class:`~vbi_twin.core.stepper.BridgeStepper` and :class:`~vbi_twin.core.stepper.FleetStepper`
one step per Python call (the interface the ROS nodes use; staggered coupling only), which is
several times slower.  Both give the same numbers to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import itertools
import logging
import math
import time
from typing import Any, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core import kernels
from vbi_twin.core.config import VbiConfig, VehicleConfig
from vbi_twin.core.crossings import (  # noqa: F401 - the crossing evaluator, re-exported
    CROSSING_COLUMNS, CrossingResult, CrossingTracker, LIMIT, QuasiStatic)
from vbi_twin.core.errors import ConfigError, DivergenceError, UnphysicalResponseError
from vbi_twin.core.guard import RESPONSE_RATIO, ResponseGuard, zero_damping_warning
from vbi_twin.core.model import build_model, Model, STEPS_PER_PERIOD
from vbi_twin.core.profiles import ProfileArrays
from vbi_twin.core.stepper import BridgeStepper, FleetStepper
from vbi_twin.core.vehicles import build_fleet, Fleet, time_off_deck

_LOG = logging.getLogger(__name__)


@dataclass
class StreamStats:
    """
    Counters of a stream.

    Attributes
    ----------
    admitted, departed : int
        Vehicles that entered and left the model.
    late : int
        Vehicles skipped because their entry time was already past (out of order).
    invalid : int
        Vehicles skipped because the time step is too coarse for their suspension.
    max_present, max_axles : int
        Most vehicles and axles in the model at once.
    steps : int
        Time steps integrated (idle time with the structure at rest is skipped).
    segments : int
        Compiled runs or step blocks.
    rebuilds : int
        Fleet rebuilds (arrivals and departures).
    crossings, flagged : int
        Crossings yielded, and those with a 1+IM above the limit.
    wall_s : float
        Wall time spent inside the stream (s).

    """

    admitted: int = 0
    departed: int = 0
    late: int = 0
    invalid: int = 0
    max_present: int = 0
    max_axles: int = 0
    steps: int = 0
    segments: int = 0
    rebuilds: int = 0
    crossings: int = 0
    flagged: int = 0
    wall_s: float = 0.0

    def as_dict(self) -> Dict[str, Any]:
        """Plain mapping of the counters."""
        return dict(self.__dict__)


def _empty_fleet() -> Fleet:
    return Fleet(np.zeros((0, 6)), np.zeros((0, 4)), np.zeros(0, dtype=np.int64), ())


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

    Attributes
    ----------
    vehicles : list of VehicleConfig
        Present vehicles, in the order of their axles in :attr:`fleet`.
    fleet : Fleet
        Their axle arrays.
    stepper : FleetStepper
        Their sprung-mass states (``stepper.z``, one row per axle).
    version : int
        Incremented at every change of the axle set.

    """

    def __init__(self, corridor_length: float, gravity: float, nm: np.ndarray,
                 profile: ProfileArrays) -> None:
        self.corridor_length = corridor_length
        self.gravity = gravity
        self.nm = nm
        self.profile = profile
        self.vehicles: List[VehicleConfig] = []
        self.fleet = _empty_fleet()
        self.stepper = FleetStepper(self.fleet, nm, profile)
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
        old = [self.stepper.z[self.axles_of(i)].copy() if i >= 0 else None for i in sources]
        fleet = (build_fleet(vehicles, self.corridor_length, self.gravity) if vehicles
                 else _empty_fleet())
        stepper = FleetStepper(fleet, self.nm, self.profile)
        for j, z in enumerate(old):
            if z is not None:
                stepper.z[np.flatnonzero(fleet.vehicle == j)] = z
        self.vehicles, self.fleet, self.stepper = vehicles, fleet, stepper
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


class TrafficStream:
    """
    Run a stream of vehicles over the corridor and yield per-crossing results.

    Composes a :class:`DynamicFleet` (the present vehicles), a :class:`VehicleSchedule` (when
    they enter and leave), a :class:`~vbi_twin.core.stepper.BridgeStepper` (the structures), a
    :class:`QuasiStatic` sweep and a :class:`CrossingTracker`; a driver that steps the
    structures elsewhere (the ROS nodes) can use those parts directly.

    Parameters
    ----------
    cfg : VbiConfig
        Structures, profile and solver; ``cfg.vehicles`` is not used.
    vehicles : iterable of VehicleConfig
        The vehicles, in non-decreasing ``entry_time`` (s); may be unbounded (a generator).
    engine : str
        ``'compiled'`` or ``'step'`` (see the module docstring).
    limit : float
        1+IM above which a crossing is flagged.
    max_segment_steps : int
        Longest segment (steps) integrated at once; bounds the memory of a segment.
    t_end : float, optional
        Stop at this time (s); open crossings are then yielded with ``complete=False``.
    model : Model, optional
        A model built from ``cfg`` (its structural part and profile are used).
    response_ratio : float
        The run stops when the deck midspan deflection exceeds this multiple of the largest
        quasi-static one seen (:class:`~vbi_twin.core.guard.ResponseGuard`).

    Attributes
    ----------
    warnings : list of str
        Warnings about the configuration (also logged), e.g. undamped structures.

    Raises
    ------
    ConfigError
        For an unknown engine, the step engine with iterated coupling, or block coupling.

    Notes
    -----
    :meth:`run` raises :class:`~vbi_twin.core.errors.DivergenceError` when the state becomes
    non-finite and :class:`~vbi_twin.core.errors.UnphysicalResponseError` when the response
    bound is exceeded, in both cases after yielding every crossing completed so far and the
    open ones with ``complete=False``.

    """

    def __init__(self, cfg: VbiConfig, vehicles: Iterable[VehicleConfig], *,
                 engine: str = 'compiled', limit: float = LIMIT,
                 max_segment_steps: int = 2000, t_end: Optional[float] = None,
                 model: Optional[Model] = None,
                 response_ratio: float = RESPONSE_RATIO) -> None:
        if engine not in ('compiled', 'step'):
            raise ConfigError('engine', engine, "'compiled' or 'step'")
        if engine == 'step' and cfg.solver.coupling != 'staggered':
            raise ConfigError('solver.coupling', cfg.solver.coupling,
                              "'staggered' with the step engine")
        if cfg.solver.coupling == 'block':
            raise ConfigError('solver.coupling', cfg.solver.coupling,
                              "'staggered' or 'iterated' for a traffic stream")
        if not (isinstance(max_segment_steps, int) and max_segment_steps >= 1):
            raise ConfigError('max_segment_steps', max_segment_steps, 'an integer >= 1')
        if not (isinstance(limit, (int, float)) and math.isfinite(limit) and limit > 0):
            raise ConfigError('limit', limit, 'a number > 0')
        if not (isinstance(response_ratio, (int, float)) and math.isfinite(response_ratio)
                and response_ratio > 1):
            raise ConfigError('response_ratio', response_ratio, 'a number > 1')
        self.cfg = cfg
        self.model = model or build_model(cfg)
        self.engine = engine
        self.limit = float(limit)
        self.max_segment_steps = max_segment_steps
        self.dt = cfg.solver.dt
        self.k_stop = None if t_end is None else int(math.ceil(t_end / self.dt - 1e-9))
        sm = self.model.structure
        self.corridor_length = cfg.corridor_length
        self.bridge = BridgeStepper(sm, self.model.profile)
        self.fleet = DynamicFleet(self.corridor_length, cfg.solver.gravity, sm.nm,
                                  self.model.profile)
        self.schedule = VehicleSchedule(vehicles, self.fleet, self.dt, sm.span('deck'))
        self.tracker = CrossingTracker(self.dt, cfg.solver.free_vibration, limit)
        self.static = QuasiStatic(self.model)
        self.guard = ResponseGuard(response_ratio)
        self.warnings: List[str] = []
        warning = zero_damping_warning(cfg.solver)
        if warning is not None:
            _LOG.warning('%s', warning)
            self.warnings.append(warning)
        self._operators = self._recorders()
        self._counts = StreamStats()
        self.iterations = 0

    @property
    def stats(self) -> StreamStats:
        """Counters of the stream so far."""
        c = self._counts
        sc = self.schedule
        return replace(c, admitted=sc.admitted, departed=sc.departed, late=sc.late,
                       invalid=sc.invalid, crossings=self.tracker.crossings,
                       flagged=self.tracker.flagged, rebuilds=self.fleet.version)

    def _recorders(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Deck-midspan deflection (row 0) and curvature left / right (rows 1, 2) operators."""
        asm = self.model.structure.asm
        xm = self.model.deck_mid
        probes = np.array([(xm, 1, 0), (xm, -1, 2), (xm, 1, 2)], dtype=float)
        return kernels.record_operators(asm.geo, asm.edofs, probes)

    # -- integration --------------------------------------------------------------------------
    def _advance_compiled(self, n: int) -> Tuple[np.ndarray, ...]:
        sm = self.model.structure
        asm, pa, sv = sm.asm, self.model.profile, self.cfg.solver
        fl = self.fleet.fleet
        b = self.bridge
        k0 = b.step_index
        nax = fl.n_axles
        out_x = np.zeros((n, nax))
        out_f = np.zeros((n, nax))
        out_w = np.zeros(n)
        out_m = np.zeros(n)
        rec_n, rec_d, rec_w = self._operators
        out_rec = np.zeros((n, 3))
        done, iters = kernels.run_steps(
            asm.geo, asm.edofs, pa.prof, pa.amp, pa.wn, pa.ph, pa.kinks, sm.m_kernel,
            sm.c_kernel, sm.k_eff_kernel, sm.nm, np.ascontiguousarray(fl.veh),
            np.ascontiguousarray(fl.kin), b.u, b.v, b.a, self.fleet.stepper.z, k0, n,
            sv.coupling == 'iterated', sv.tolerance, sv.max_iterations, rec_n, rec_d, rec_w,
            out_x, out_f, np.zeros((n, nax)), np.zeros((n, nax)), out_rec)
        out_w[:] = out_rec[:, 0]
        out_m[:] = 0.5 * self.model.deck_ei * (out_rec[:, 1] + out_rec[:, 2])
        if done < n:
            raise DivergenceError(f'the state became non-finite at t = {(k0 + done) * self.dt:.4f}'
                                  ' s')
        b.step_index += n
        self.iterations += int(iters)
        return out_x, out_f, out_w, out_m

    def _advance_step(self, n: int) -> Tuple[np.ndarray, ...]:
        b = self.bridge
        fs = self.fleet.stepper
        nax = self.fleet.fleet.n_axles
        xs = np.empty((n, nax))
        fs_out = np.empty((n, nax))
        w = np.empty(n)
        m = np.empty(n)
        rec_n, rec_d, rec_w = self._operators
        w_d, w_w = rec_d[0, :rec_n[0]], rec_w[0, :rec_n[0]]
        l_d, l_w = rec_d[1, :rec_n[1]], rec_w[1, :rec_n[1]]
        r_d, r_w = rec_d[2, :rec_n[2]], rec_w[2, :rec_n[2]]
        ei = self.model.deck_ei
        dt = self.dt
        xprev, _ = fs.kinematics(b.step_index * dt)
        for i in range(n):
            x, xd = fs.kinematics((b.step_index + 1) * dt)
            f = fs.step(b.surface(x, xd, xprev))
            b.step(x, f)
            xs[i] = x
            fs_out[i] = f
            u = b.u
            w[i] = np.dot(w_w, u[w_d])
            m[i] = 0.5 * ei * (np.dot(l_w, u[l_d]) + np.dot(r_w, u[r_d]))
            xprev = x
            if not math.isfinite(w[i]):
                raise DivergenceError(f'the state became non-finite at t = {b.t:.4f} s')
        self.iterations += n
        return xs, fs_out, w, m

    def _process(self, k0: int, xs: np.ndarray, f: np.ndarray, w: np.ndarray,
                 m: np.ndarray) -> None:
        n = len(w)
        ws, ms = self.static(xs, self.fleet.fleet.static_loads)
        if xs.shape[1]:
            on = (xs >= 0.0) & (xs <= self.corridor_length)
            fmin = np.where(on, f, np.inf).min(axis=1)
            fmax = np.where(on, f, -np.inf).max(axis=1)
        else:
            fmin = fmax = None
        self.tracker.update(k0, w, ws, m, ms, fmin, fmax)
        self._counts.steps += n
        self._counts.segments += 1
        self.guard.check(k0, self.dt, w, ws)

    def _at_rest(self) -> bool:
        b = self.bridge
        return not (b.u.any() or b.v.any() or b.a.any())

    def __iter__(self) -> Iterator[CrossingResult]:
        """Run the stream; yield each crossing as soon as its window is complete."""
        return self.run()

    def run(self) -> Iterator[CrossingResult]:
        """Run the stream; yield each crossing as soon as its window is complete."""
        advance = self._advance_compiled if self.engine == 'compiled' else self._advance_step
        sched, tracker, c = self.schedule, self.tracker, self._counts
        while True:
            t0 = time.perf_counter()
            k = self.bridge.step_index
            arrivals = sched.admit(k)
            for a in arrivals:
                tracker.add(a.vehicle.name, a.t_on, a.t_off)
            done = tracker.close(k)
            sched.depart(k)
            c.max_present = max(c.max_present, len(sched.present))
            c.max_axles = max(c.max_axles, self.fleet.fleet.n_axles)
            stop = self.k_stop is not None and k >= self.k_stop
            if stop:
                done += tracker.flush()
            finished = stop or (sched.exhausted and not sched.present and not tracker.open)
            c.wall_s += time.perf_counter() - t0
            yield from done
            if finished:
                return
            t0 = time.perf_counter()
            events = [k + self.max_segment_steps, sched.next_arrival, sched.next_departure,
                      tracker.next_end, self.k_stop]
            target = max(min(e for e in events if e is not None), k + 1)
            if not sched.present and not tracker.open and self._at_rest():
                self.bridge.step_index = target  # nothing moves until the next arrival
            else:
                try:
                    out = advance(target - k)
                except DivergenceError:  # non-finite: the segment is lost
                    yield from tracker.close(k) + tracker.flush()
                    raise
                try:
                    self._process(k, *out)
                except UnphysicalResponseError:  # the segment is accounted
                    yield from tracker.close(target) + tracker.flush()
                    raise
            c.wall_s += time.perf_counter() - t0


def stream_crossings(cfg: VbiConfig, vehicles: Iterable[VehicleConfig],
                     **options: Any) -> Iterator[CrossingResult]:
    """Shorthand for ``TrafficStream(cfg, vehicles, **options).run()``."""
    return TrafficStream(cfg, vehicles, **options).run()
