"""
The bridge's side of the coupling protocol: a state machine fed messages and the wall clock.

One exchange per block of ``K`` steps (``K = solver.block_steps`` for the ``block`` coupling,
``K = 1`` for ``staggered``: :func:`vbi_twin.core.kernels.predict_surfaces` with one step is
the staggered surface).  Block ``b`` holds the steps ``b K + 1 .. min((b + 1) K, n)``::

    truck  -> axles     state t_0 (static loads) + kinematics t_1 .. t_K      (registration)
    loop over the blocks (k = b K):
      bridge: surf = predict_surfaces(x_k+1..k+K, f_k)   (K steps on scratch state, f held)
      bridge -> SendSurface(k + 1, axles, surf)
      truck:  f = fleet.step_block(surf)                  (sprung masses to t_k+K)
      truck  -> axles     states t_k+1 .. t_k+K + kinematics of the next block
      bridge: step_block(x, f)                            (structure to t_k+K)
      bridge -> SendSurface of the next block, then Outputs of the K steps

which is :func:`vbi_twin.core.kernels.run_block_steps` step for step.  A block in which no
vehicle is on (or near) the corridor (:func:`vbi_twin.core.engagement.engaged_vehicles`)
needs no exchange: no surface is sent, the trucks compute the road under their wheels
themselves and their states arrive early.

The bridge waits for every truck at each block.  A truck that makes no progress for
``truck_timeout`` wall s and has not reported itself alive for as long is dropped (its axles
leave the model); one that reports itself alive is waited for up to ``truck_wait_limit``; one
whose report says it has sent what is missing (a sample being repaired) up to
:data:`~vbi_twin.protocol.bridge_drops.REPAIR_S` (:mod:`~vbi_twin.protocol.bridge_drops`).  A
truck not registered within ``start_timeout`` is dropped; with no truck registered, or every
truck dropped, the run fails.  In realtime mode the block ending at step
``e`` is taken at ``t0 + e dt / rate``, unless paused (:mod:`~vbi_twin.protocol.bridge_pause`).

The methods take ``now`` (wall s, one monotonic clock) and return the actions for the node
(:class:`SendSurface`, :class:`Outputs`, :class:`Dropped`, :class:`StateChanged`,
:class:`Rejection`, :class:`Waiting`, :class:`Registered`); nothing here reads a clock.
"""

from __future__ import annotations

from typing import Dict, Iterable, List, Optional, Tuple

import numpy as np

from vbi_twin.core.engagement import engaged_vehicles
from vbi_twin.core.errors import ConfigError
from vbi_twin.protocol.blocks import AxleBlock, AxleIndex, Rejected
from vbi_twin.protocol.bridge_drops import DropPolicy
from vbi_twin.protocol.bridge_pause import PauseControl
from vbi_twin.protocol.bridge_io import (  # noqa: F401 - the machine's inputs and outputs
    Dropped, Limits, Outputs, Registered, Rejection, RunReport, SendSurface, StateChanged,
    Waiting)
from vbi_twin.topics import DROPPED_TRUCK, OUT_OF_ORDER, REJECT_REASONS, RUN_STATES

REGISTERING, RUNNING, FINISHED, FAILED = RUN_STATES


class BridgeProtocol(RunReport, PauseControl, DropPolicy):
    """
    The bridge's side of the exchange (see the module docstring).

    Parameters
    ----------
    stepper : BridgeStepper
        The structure, stepped here (:mod:`vbi_twin.core.stepper`).
    index : AxleIndex
        The fleet of the configuration (vehicle names, axle ids, vehicle of each axle).
    static_loads : ndarray
        Static axle loads of the configuration (N), fleet order.
    n_steps, block_steps : int
        Steps of the run and steps per exchange ``K >= 1``.
    extent : tuple of float
        Road coordinates (m) of the corridor (:func:`~vbi_twin.core.engagement.corridor_extent`).
    patch : float
        Tyre patch length (m).
    limits : Limits
        Wall-clock limits and pacing.
    now : float
        Wall time (s) of creation: the start-up timeout runs from it.

    """

    def __init__(self, stepper, index, static_loads: np.ndarray, n_steps: int,
                 block_steps: int, extent: tuple, patch: float, limits: Limits,
                 now: float) -> None:
        if int(block_steps) < 1:
            raise ConfigError('solver.block_steps', block_steps, 'an integer >= 1')
        self.stepper = stepper
        self.dt = float(stepper.dt)
        self.names = list(index.names)
        self._vehicle = {n: v for v, n in enumerate(self.names)}
        self.axle_vehicle = np.asarray(index.vehicle_of, dtype=np.int64)
        self.static_loads = np.asarray(static_loads, dtype=float)
        self.n_steps, self.K = int(n_steps), int(block_steps)
        self.extent, self.patch, self.limits = extent, float(patch), limits
        nv, self.n_axles = len(self.names), len(self.axle_vehicle)
        self._all = np.arange(self.n_axles)
        self.state = REGISTERING
        self.run = 1                    # the run id (vbi/reset: :mod:`~.run_reset`)
        self.stale = 0                  # blocks of an earlier run, dropped
        self.planned = False            # the surface of the block after step b is out
        self.b = 0                      # last step taken
        # per vehicle: last step of the states / kinematics received, wall time of the last
        # message, of the last liveness report and the step it reported
        self.last_state, self.last_plan = [-1] * nv, [0] * nv
        self.progress = [now] * nv
        self.alive = [float('-inf')] * nv
        self.reported = [-1] * nv
        self.active = [True] * nv
        self._set_active()
        # the rows of a block under its last step: (x, f) states, (x, xdot) kinematics, and
        # how many active vehicles sent them
        self.states: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
        self.plans: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
        self.n_state: Dict[int, int] = {}
        self.n_plan: Dict[int, int] = {}
        self.dropped: Dict[int, int] = {}
        self.drop_reason: Dict[int, str] = {}
        self.rejected = {r: 0 for r in REJECT_REASONS}
        self.events: List[str] = []
        self.failure = ''
        self.readers_ready = True       # set by the node: the readers it waits for are there
        self.steps_exchanged = 0
        self.waits = 0
        self._waited: Dict[int, int] = {}
        self.t_created, self.t_phase, self.t_blocked = now, now, float('-inf')
        self.t0: Optional[float] = None
        self.t_end: Optional[float] = None
        self.t_surface = float('nan')
        self.round_trip = np.full(self.n_steps + 1, np.nan)
        self.lag = np.full(self.n_steps + 1, np.nan)

    @classmethod
    def for_model(cls, model, block_steps: int, limits: Limits, now: float) -> 'BridgeProtocol':
        """Return the machine of a :class:`~vbi_twin.core.model.Model` (its own stepper)."""
        from vbi_twin.core.engagement import corridor_extent
        from vbi_twin.core.stepper import BridgeStepper
        from vbi_twin.core.tensionless import contact_model_of
        return cls(BridgeStepper(model.structure, model.profile, contact_model_of(model)),
                   AxleIndex(model.fleet),
                   model.fleet.static_loads.copy(), model.n_steps, block_steps,
                   corridor_extent(model.structure), float(model.profile.prof[4]), limits, now)

    # --- what the node feeds in ----------------------------------------------------------------
    def on_axles(self, blk: AxleBlock, now: float) -> list:
        """Take a truck node's states and kinematics (a decoded, checked axle block)."""
        out: list = []
        g, k0, ks = blk.group, blk.k0, blk.n_states
        if self.run > 1 and not (k0 == 0 and ks) \
                and any(self.last_state[v] < 0 for v in g.vehicle_list):
            self.stale += 1             # sent before the truck's registration in this run
            return out
        try:
            if ks:
                self._check(g, self.last_state, k0, 'states')
                if k0 > self._surface_end() and k0 > 0 and self._engaged(k0 + ks - 1, g.axles):
                    raise Rejected(OUT_OF_ORDER, f'states for step {k0} before its surface')
            if blk.n_rows > ks:
                self._check(g, self.last_plan, k0 + ks, 'kinematics')
        except Rejected as err:
            return self.on_rejected(err)
        ax, nv = g.axles, len(g.vehicle_list)
        whole = len(ax) == self.n_axles and bool(np.all(ax == self._all))
        for table, counts, r0, r1, second in ((self.states, self.n_state, 0, ks, blk.f),
                                              (self.plans, self.n_plan, ks, blk.n_rows,
                                               blk.xdot)):
            if r1 <= r0:
                continue
            key = k0 + r1 - 1
            if whole and key not in table:
                table[key] = (blk.x[r0:r1], second[r0:r1])
            else:
                xs, ys = self._slot(table, key, r1 - r0)
                xs[:, ax], ys[:, ax] = blk.x[r0:r1], second[r0:r1]
            counts[key] = counts.get(key, 0) + nv
        for v in g.vehicle_list:
            if ks:
                self.last_state[v] = k0 + ks - 1
            if blk.n_rows > ks:
                self.last_plan[v] = k0 + blk.n_rows - 1
            self.progress[v] = now
        if k0 == 0 and ks:
            out.append(Registered(tuple(self.names[v] for v in g.vehicle_list),
                                  blk.f[0].copy(), self.static_loads[ax]))
        self._advance(now, out)
        return out

    def on_rejected(self, err: Rejected, now: Optional[float] = None) -> list:
        """Count a message rejected (here or by its decoder); return the :class:`Rejection`."""
        self.rejected[err.reason] += 1
        return [Rejection(err.reason, err.detail, sum(self.rejected.values()))]

    def on_liveness(self, vehicles: Iterable[str], step: int, now: float) -> None:
        """Note a truck node's report that it is alive and has taken steps up to ``step``."""
        for name in vehicles:
            v = self._vehicle.get(name)
            if v is not None:
                self.alive[v] = now
                self.reported[v] = max(self.reported[v], int(step))

    def held_back(self, now: float) -> None:
        """Note that the bridge itself waits on a lagging reader (no truck is heard meanwhile)."""
        self.t_blocked = now

    def poll(self, now: float) -> list:
        """Start-up timeout, truck timeouts, pacing (call it often, e.g. at 20 Hz)."""
        out: list = []
        lim = self.limits
        if self.state == REGISTERING and not self.gated:
            if now - self.t_created > lim.start_timeout:
                for v in [v for v, a in enumerate(self.active) if a and self.last_state[v] < 0]:
                    self._drop(v, 'not registered within start_timeout = '
                                  f'{lim.start_timeout:g} s', out)
                if not self.n_active:
                    self._fail('no truck registered within start_timeout = '
                               f'{lim.start_timeout:g} s', out)
                    return out
        elif self.state == RUNNING and not self.gated:
            self._check_silent(now, out)
        self._advance(now, out)
        return out

    def due(self) -> Optional[float]:
        """Realtime: the wall time the next block is due at, once its forces are in (or None)."""
        e = self._end()
        if (self.limits.rate > 0.0 and self.state == RUNNING and self.planned
                and not self.paused and self.n_state.get(e, 0) >= self.n_active
                and self.t0 is not None):
            return self.t0 + e * self.dt / self.limits.rate
        return None

    # --- the machine ---------------------------------------------------------------------------
    def _end(self) -> int:
        """Last step of the block after step ``b``."""
        return min(self.b + self.K, self.n_steps)

    def _surface_end(self) -> int:
        return self._end() if self.planned else self.b

    def _set_active(self) -> None:
        act = np.array(self.active, dtype=bool)
        self.n_active = int(act.sum())
        self.active_idx = np.flatnonzero(act[self.axle_vehicle])

    def _slot(self, table: dict, key: int, rows: int) -> Tuple[np.ndarray, np.ndarray]:
        entry = table.get(key)
        if entry is None:
            entry = table[key] = (np.full((rows, self.n_axles), np.nan),
                                  np.full((rows, self.n_axles), np.nan))
        return entry

    def _check(self, g, last: List[int], k: int, what: str) -> None:
        for v in g.vehicle_list:
            if not self.active[v]:
                raise Rejected(DROPPED_TRUCK, f'truck {self.names[v]!r} was dropped')
            if last[v] != k - 1:
                dup = ' (a duplicate)' if k <= last[v] else ''
                raise Rejected(OUT_OF_ORDER, f'truck {self.names[v]!r}: {what} for step {k}'
                                             f'{dup}, expected step {last[v] + 1}')

    def _engaged(self, key: int, axles: np.ndarray) -> bool:
        """Whether the kinematics announced for the block ending at ``key`` engage ``axles``."""
        plan = self.plans.get(key)
        if plan is None:
            return False
        x, v = plan[0][:, axles], plan[1][:, axles]
        if np.isnan(x).any():
            return False
        return bool(engaged_vehicles(x.ravel(), v.ravel(), np.tile(self.axle_vehicle[axles],
                                                                   x.shape[0]),
                                     len(self.names), self.extent, self.patch, self.dt).any())

    def _advance(self, now: float, out: list) -> None:
        while not self.gated:
            if self.state == REGISTERING:
                if not (self.n_active and self.n_state.get(0, 0) >= self.n_active
                        and (self.readers_ready
                             or now - self.t_created >= self.limits.start_timeout)):
                    return
                self._start(now, out)
            elif self.state != RUNNING:
                return
            elif not self.planned:
                if not self._plan(now, out):
                    return
            elif not self._step(now, out):
                return

    def _start(self, now: float, out: list) -> None:
        self.state, self.t0, self.t_phase = RUNNING, now, now
        self.lag[0] = 0.0
        out.append(StateChanged(RUNNING, 0))
        xs, fs = self.states[0]
        st = self.stepper
        out.append(Outputs(0, st.u[None].copy(), st.v[None].copy(), *self._masked(xs, fs),
                           st.contact_lengths()[None] if st.contact is not None else None))

    def _plan(self, now: float, out: list) -> bool:
        """Send the surfaces of the next block once every truck's kinematics are in."""
        b, e = self.b, self._end()
        if self.n_plan.get(e, 0) < self.n_active:
            return False
        idx = self.active_idx
        self.n_plan.pop(e, None)
        px, pv = (a[:, idx] for a in self.plans.pop(e))
        if engaged_vehicles(px.ravel(), pv.ravel(), np.tile(self.axle_vehicle[idx], e - b),
                            len(self.names), self.extent, self.patch, self.dt).any():
            x_prev, f_hold = self.states[b]
            surf = self.stepper.predict_surfaces(px, pv, x_prev[-1, idx], f_hold[-1, idx])
            out.append(SendSurface(b + 1, idx, surf))
            self.t_surface = now
            self.steps_exchanged += e - b
        else:
            self.t_surface = float('nan')   # nobody on the corridor: no exchange
        self.planned, self.t_phase = True, now
        return True

    def _step(self, now: float, out: list) -> bool:
        """Take the block once every truck's states are in (and, in realtime, it is due)."""
        b0, e = self.b, self._end()
        if self.n_state.get(e, 0) < self.n_active:
            return False
        if np.isnan(self.round_trip[e]):
            self.round_trip[e] = now - self.t_surface
        rate = self.limits.rate
        if rate > 0.0 and (self.paused or now < self.t0 + e * self.dt / rate):
            return False
        xs, fs = self.states[e]
        self.n_state.pop(e, None)
        idx = self.active_idx
        us, vs = self.stepper.step_block(xs[:, idx], fs[:, idx])
        self.b, self.planned, self.t_phase = e, False, now
        if rate > 0.0:
            ks = np.arange(b0 + 1, e + 1)
            self.lag[ks] = now - (self.t0 + ks * self.dt / rate)
        if e < self.n_steps:
            self._plan(now, out)        # the critical path first, then the outputs
        out.append(Outputs(b0 + 1, us, vs, *self._masked(xs, fs),
                           self.stepper.block_contact if self.stepper.contact else None))
        self.states.pop(b0, None)
        if e >= self.n_steps:
            self.state, self.t_end = FINISHED, now
            out.append(StateChanged(FINISHED, e))
            return False
        return True

    def _masked(self, xs: np.ndarray, fs: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Positions and forces with NaN for the axles not in the model (dropped trucks)."""
        if self.n_active == len(self.names):
            return xs, fs
        x, f = np.full_like(xs, np.nan), np.full_like(fs, np.nan)
        x[:, self.active_idx], f[:, self.active_idx] = xs[:, self.active_idx], \
            fs[:, self.active_idx]
        return x, f
