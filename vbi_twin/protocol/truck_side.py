"""
The truck's side of the block exchange, as a state machine without ROS.

One truck node simulates the sprung masses of some vehicles of the configuration (or the slots
of a traffic stream).  Block ``b`` holds the steps ``b K + 1 .. min((b + 1) K, n)`` (``K =
solver.block_steps`` for the ``block`` coupling, 1 for ``staggered``).  The exchange with the
bridge, one round trip per block::

    register:   states row of step 0 (x, xdot, static loads) + kinematics of block 0
    surface of block b (the bridge's predicted road under our axles)
        -> step the sprung masses through the block
        -> states rows of block b (x, xdot, contact force) + kinematics of block b + 1

A block in which none of our vehicles is on (or near) the corridor
(:func:`~vbi_twin.core.engagement.engaged_vehicles` over the block's kinematics) needs no
surface: the machine takes it on the road alone and goes on (it runs ahead), at most
:data:`RUN_AHEAD_BATCH` steps per call, and with ``pace_rate > 0`` not ahead of the wall clock.

The methods are fed decoded messages and the wall clock ``now`` (s, any monotonic origin) and
return an :class:`~vbi_twin.protocol.truck_io.Outbox`: what the node publishes.  The numerics
stay in :class:`~vbi_twin.core.stepper.FleetStepper` and
:class:`~vbi_twin.core.slots.SlotFleet`.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Any, Dict, Optional, Sequence

import numpy as np

from vbi_twin.core.engagement import corridor_extent, engaged_vehicles
from vbi_twin.core.errors import ConfigError
from vbi_twin.protocol import run_reset as rr
from vbi_twin.protocol.truck_io import AxleBlockOut, LoadsOut, Outbox, OutboxDraft, TruckStatus
from vbi_twin.protocol.truck_vehicles import ConfiguredVehicles, SlotVehicles
from vbi_twin.topics import (LOADS_EVERY, MALFORMED, NON_FINITE, OUT_OF_ORDER, REJECT_REASONS,
                             SURFACE_BLOCK)

#: Steps taken ahead (off the corridor) per :meth:`TruckSide.run_ahead` call.
RUN_AHEAD_BATCH = 100


class TruckSide:
    """
    The truck's side of the coupling protocol for the vehicles ``vehicles``.

    Parameters
    ----------
    model : Model
        The twin's model.
    vehicles : sequence of str
        Names of the vehicles of this node (distinct, among ``model.fleet.names``).
    block_steps : int
        K, steps per exchange (>= 1).
    slots : SlotFleet, optional
        A traffic stream on the slots (then ``vehicles`` is every slot).
    pace_rate : float
        Run ahead at most ``pace_rate`` x the wall time since registration (0: unpaced).
    state_every : int
        Steps between body states (0: none).

    Raises
    ------
    ConfigError
        For unknown or repeated names, or a traffic stream on part of the slots.

    """

    def __init__(self, model: Any, vehicles: Sequence[str], block_steps: int, *,
                 slots: Any = None, pace_rate: float = 0.0, state_every: int = 0) -> None:
        names = list(model.fleet.names)
        subset = list(vehicles)
        if any(v not in names for v in subset) or len(set(subset)) != len(subset) \
                or not subset:
            raise ConfigError('vehicle_subset', subset, 'distinct names among vehicles.names: '
                              + ', '.join(names))
        if slots is not None and sorted(subset) != sorted(names):
            raise ConfigError('vehicle_subset', subset, 'every slot with a traffic stream')
        if not (isinstance(block_steps, int) and block_steps >= 1):
            raise ConfigError('solver.block_steps', block_steps, 'an integer >= 1')
        chosen = sorted(names.index(v) for v in subset)
        self._args = (list(vehicles), block_steps, slots, pace_rate, state_every)
        self.runs = rr.RunFollower()
        self.stale = 0                  # surfaces of an earlier run, dropped
        self.side = (SlotVehicles(model, slots) if slots is not None
                     else ConfiguredVehicles(model, chosen))
        self.vehicles = tuple(names[v] for v in chosen)
        self.axle_idx = self.side.axles
        self.K = block_steps
        self.dt = model.dt
        self.n_steps = model.n_steps
        self.extent = corridor_extent(model.structure)
        self.patch = float(model.profile.prof[4])
        self.pace_rate = float(pace_rate)
        self.state_every = int(state_every)
        self.k = -1
        self.registered = self.dropped = self.done = False
        self.t_registered = 0.0
        self.steps_ahead = 0
        self.surfaces_ignored = 0
        self.rejected = {r: 0 for r in REJECT_REASONS}
        self._plan = (1, np.zeros((0, len(self.axle_idx))), np.zeros((0, len(self.axle_idx))))
        self._engaged = np.zeros(len(self.axle_idx), dtype=bool)
        self._bridge_blocks: set = set()
        self._loads_sent: Optional[np.ndarray] = None
        self._loads_k = 0
        self._index: Dict[bytes, np.ndarray] = {}

    # --- the wire ----------------------------------------------------------------------------
    def register(self, now: float) -> Outbox:
        """Send step 0 and the first block's kinematics (the node saw the bridge matched)."""
        out = OutboxDraft()
        if self.registered or self.done:
            return out.freeze()
        self.registered, self.t_registered, self.k = True, now, 0
        adm, _ = self.side.boundary(0)
        out.admissions += self._of_run(adm)
        x, xd, loads = self.side.kinematics(0)
        f = self.side.static_loads if loads is None else loads
        if self.state_every:
            out.bodies.append(self.side.body_state(0))
        self._send(0, x[None], xd[None], np.array(f, dtype=float)[None], out, boundary=False)
        out.notes.append(('info', 'registered with the bridge'))
        out.status = True
        self._run(now, out)
        return out.freeze()

    def on_surface(self, blk: Any, now: float) -> Outbox:
        """
        Take the bridge's surfaces of a block (``blk``: ``k0``, ``axles``, ``surf`` (R, n, 3)).

        A block already taken off the corridor is ignored; a block taken before (a duplicate),
        one out of order, one of the wrong shape or with NaN/inf is rejected and counted; a
        block without our axles means the bridge dropped us.
        """
        out = OutboxDraft()
        k0 = int(blk.k0)
        fresh = self.runs.run > 1 and not self._bridge_blocks
        if fresh and (not self.registered or k0 != self.k + 1):
            self.stale += 1             # (see vbi_twin.protocol.run_reset)
            return out.freeze()
        if not self.registered or self.dropped or self.done:
            return out.freeze()
        surf = np.asarray(blk.surf, dtype=float)
        if 0 < k0 <= self.k:
            if k0 in self._bridge_blocks:
                return self._reject(OUT_OF_ORDER, f'surface block from step {k0} again '
                                                  '(duplicate)', out)
            self.surfaces_ignored += 1      # a block taken on the road alone (ran ahead)
            return out.freeze()
        e = min(self.k + self.K, self.n_steps)
        if k0 != self.k + 1:
            return self._reject(OUT_OF_ORDER, f'surface block from step {k0}, expected '
                                              f'{self.k + 1}', out)
        if surf.ndim != 3 or surf.shape[0] != e - self.k or surf.shape[2] != 3:
            return self._reject(MALFORMED, f'surface block of shape {surf.shape} from step '
                                           f'{k0}, expected ({e - self.k}, n, 3)', out)
        if not math.isfinite(float(surf.sum())):
            return self._reject(NON_FINITE, f'NaN or inf in the surface block from step {k0}',
                                out)
        idx = self._our_columns(np.asarray(blk.axles, dtype=np.int64))
        if idx is None:
            self._drop(f'the bridge no longer simulates our axles at step {k0} (dropped): '
                       'stopping', out)
            return out.freeze()
        self._take(surf[:, idx, :], out)
        self._run(now, out)
        return out.freeze()

    def run_ahead(self, now: float) -> Outbox:
        """Take the next blocks that need no surface (off the corridor), one batch."""
        out = OutboxDraft()
        self._run(now, out)
        return out.freeze()

    def reject(self, reason: str, detail: str) -> Outbox:
        """Count a message the node could not decode (``reason``: a reject reason)."""
        return self._reject(reason, detail, OutboxDraft())

    def on_bridge_status(self, values: Dict[str, str]) -> Outbox:
        """Take the bridge's run status: the end of the run, drops of our vehicles."""
        out = OutboxDraft()
        verdict = self.runs.see(values)
        if verdict == rr.NEW:
            out.restart = True
            out.notes.append(('info', f'run {self.runs.run}: restarting the vehicles'))
            return out.freeze()
        if self.done or verdict == rr.STALE:
            return out.freeze()
        ours = [v for v in self.vehicles if f'dropped/{v}' in values]
        if ours and not self.dropped:
            self._drop(f'the bridge dropped {", ".join(ours)} at step '
                       f'{values[f"dropped/{ours[0]}"]}: stopping', out)
        state = values.get('state')
        if state == 'finished' and rr.held(values):
            return out.freeze()         # (the bridge waits for a reset: so do we)
        if state in ('finished', 'failed'):
            self.done = out.done = True
            out.notes.append(('info', f'bridge {state}: exiting'))
        return out.freeze()

    def restarted(self, model: Any, slots: Any = None) -> 'TruckSide':
        """
        Return the machine of the new run: the vehicles at their start, of ``model``.

        ``slots``: a traffic stream's slots of the new run
        (:meth:`vbi_twin.protocol.traffic_feed.TrafficFeed.restart`).
        """
        vehicles, _, old_slots, pace, every = self._args
        if old_slots is not None and slots is None:
            raise ValueError('a traffic stream restarts on the slots of the new run')
        new = TruckSide(model, vehicles, rr.exchange_steps(model.config.solver), slots=slots,
                        pace_rate=pace, state_every=every)
        new.runs, new.rejected, new.stale = self.runs, self.rejected, self.stale
        return new

    def status(self, held_back: bool = False) -> TruckStatus:
        """Return the status to publish (``held_back``: a lagging reader holds the node)."""
        return TruckStatus(self.vehicles, len(self.axle_idx), self.k, self.registered,
                           self.dropped, held_back, tuple(self.rejected.items()),
                           self.steps_ahead, self.runs.run, self.stale)

    def earliest_entry_step(self) -> int:
        """Return the first step at which a vehicle added to the stream now can still enter."""
        return max(self.k, 0) + 2 * self.K + 4

    # --- inside ------------------------------------------------------------------------------
    def _of_run(self, admissions: Sequence[Any]) -> list:
        """Tag the admissions with the run followed (the monitor keeps each to its run)."""
        run = self.runs.run
        return [a if a.run == run else replace(a, run=run) for a in admissions]

    def _reject(self, reason: str, detail: str, out: OutboxDraft) -> Outbox:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        n = sum(self.rejected.values())
        if n <= 20 or n % 1000 == 0:
            out.notes.append(('warning', f'rejected a message on {SURFACE_BLOCK}: {reason}: '
                                         f'{detail} ({n} so far)'))
        out.status = True
        return out.freeze()

    def _drop(self, text: str, out: OutboxDraft) -> None:
        self.dropped = True
        out.notes.append(('error', text))
        out.status = True

    def _our_columns(self, axles: np.ndarray) -> Optional[np.ndarray]:
        """Columns of our axles in a surface block (None: some are missing)."""
        key = axles.tobytes()
        idx = self._index.get(key)
        if idx is None:
            where = {int(a): i for i, a in enumerate(axles)}
            if not all(int(a) in where for a in self.axle_idx):
                return None
            idx = np.array([where[int(a)] for a in self.axle_idx], dtype=np.int64)
            self._index = {key: idx}
        return idx

    def _may_run(self, e: int, now: float) -> bool:
        rate = self.pace_rate
        return rate <= 0.0 or e * self.dt <= (now - self.t_registered) * rate

    def _run(self, now: float, out: OutboxDraft) -> None:
        """Run ahead over the blocks without a vehicle of ours on the corridor (one batch)."""
        if not self.registered or self.dropped or self.done:
            return
        for _ in range(max(1, RUN_AHEAD_BATCH // self.K)):
            if self.k >= self.n_steps or self._engaged.any():
                return
            k0, px, _ = self._plan
            if not self._may_run(k0 + px.shape[0] - 1, now):
                out.again = True            # paced: try again soon
                return
            self.steps_ahead += px.shape[0]
            self._take(None, out)
        out.again = self.k < self.n_steps and not self._engaged.any()

    def _take(self, surf: Optional[np.ndarray], out: OutboxDraft) -> None:
        """Step through the planned block (``surf``: the bridge's; None: the road alone)."""
        k0, px, _ = self._plan
        rows = px.shape[0]
        every = self.state_every
        cuts = [k - k0 + 1 for k in range(k0, k0 + rows) if every and k % every == 0]
        x, xd, f, bodies = self.side.step_block(k0, rows, surf, self._engaged, cuts)
        out.bodies += bodies
        if surf is not None:
            self._bridge_blocks.add(k0)
            if len(self._bridge_blocks) > 256:
                self._bridge_blocks.discard(min(self._bridge_blocks))
        self.k = k0 + rows - 1
        self._send(k0, x, xd, f, out)

    def _send(self, k0: int, x: np.ndarray, xd: np.ndarray, f: np.ndarray, out: OutboxDraft,
              boundary: bool = True) -> None:
        """Send the states ``k0 ..`` and the kinematics of the next block (planned here)."""
        e = k0 + x.shape[0] - 1
        if boundary:
            adm, axles = self.side.boundary(e)
            if adm:     # taken at this boundary: the state row of e is their start (no force)
                out.admissions += self._of_run(adm)
                xe, vde, _ = self.side.kinematics(e)
                x[-1, axles], xd[-1, axles] = xe[axles], vde[axles]
        rows = min(e + self.K, self.n_steps) - e
        n = len(self.axle_idx)
        px, pv = np.empty((rows, n)), np.empty((rows, n))
        loads = None
        for j in range(rows):
            px[j], pv[j], loads = self.side.kinematics(e + 1 + j)
        self._plan = (e + 1, px, pv)
        veh = np.tile(self.side.vehicle, rows)
        eng = engaged_vehicles(px.ravel(), pv.ravel(), veh, self.side.n_vehicles, self.extent,
                               self.patch, self.dt)
        self._engaged = eng[self.side.vehicle]
        if rows:
            x, xd = np.concatenate((x, px)), np.concatenate((xd, pv))
            f = np.concatenate((f, np.full((rows, n), np.nan)))
        out.blocks.append(AxleBlockOut(k0, e - k0 + 1, x, xd, f))
        if loads is not None and rows:
            self._announce_loads(e + 1, px, pv, loads, out)

    def _announce_loads(self, k1: int, px: np.ndarray, pv: np.ndarray, loads: np.ndarray,
                        out: OutboxDraft) -> None:
        """Announce the slot loads where they change, and at least every LOADS_EVERY steps."""
        if self._loads_sent is None or not np.array_equal(loads, self._loads_sent):
            out.loads.append(LoadsOut(k1, px[0], pv[0], loads))
            self._loads_sent, self._loads_k = np.array(loads, copy=True), k1
        last = k1 + px.shape[0] - 1
        while self._loads_k + LOADS_EVERY <= last or (last >= self.n_steps
                                                      and self._loads_k < last):
            k = min(self._loads_k + LOADS_EVERY, last)
            out.loads.append(LoadsOut(k, px[k - k1], pv[k - k1], loads))
            self._loads_k = k
