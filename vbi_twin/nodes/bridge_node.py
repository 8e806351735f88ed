"""
Bridge node: the deck and approach-slab FE models and their Newmark stepper.

Lockstep protocol (one round trip per step; ``t_k = k dt``)::

    truck  -> /vbi/axles       stamp t_0: x_0, xdot_0, static axle loads    (registration)
    truck  -> /vbi/axles/next  stamp t_1, t_2: x, xdot announced ahead
    loop k = 0, 1, ...:
      bridge: surf = surface(x_k+1, xdot_k+1, x_k)     (predicted structural state at t_k+1)
      bridge -> /vbi/surface     stamp t_k+1: s, ds/dt, d2s/dt2 under every axle
      truck:  f = fleet.step(surf)                      (sprung masses to t_k+1)
      truck  -> /vbi/axles       stamp t_k+1: x, xdot, contact force f
      truck  -> /vbi/axles/next  stamp t_k+3: x, xdot announced ahead
      bridge: step(x_k+1, f)                            (structure to t_k+1)
      bridge -> /clock, /vbi/midspan, shapes, ...       stamp t_k+1
      bridge -> /vbi/steps (monitor)                   every steps_period: rows t_j..t_k+1

which is exactly the sequence of :class:`vbi_twin.core.stepper.CoupledStepper` (the staggered
scheme of ``simulate()``), so a lockstep run reproduces ``vbi-twin crossing`` to round-off.
The kinematics are announced two steps ahead so that they are never on the critical path.

Block protocol (``solver.coupling: block``, one round trip per block of ``K =
solver.block_steps`` steps; block ``b`` holds the steps ``b K + 1 .. (b + 1) K``; messages
in :mod:`vbi_twin.nodes.exchange_block`)::

    truck  -> /vbi/axles/block    state t_0 (static loads) + kinematics t_1 .. t_K
    loop over the blocks (k = b K):
      bridge: surf = predict_surfaces(x_k+1..k+K, f_k)  (K steps on scratch state, f held)
      bridge -> /vbi/surface/block  t_k+1 .. t_k+K
      truck:  f = fleet.step_block(surf)                (sprung masses to t_k+K)
      truck  -> /vbi/axles/block    states t_k+1 .. t_k+K + kinematics of the next block
      bridge: step_block(x, f)                          (structure to t_k+K)
      bridge -> /vbi/surface/block of the next block, then the outputs of the K steps

which is :func:`vbi_twin.core.kernels.run_block_steps` (``simulate()`` with the same
configuration) step for step.  The per-step topics of the staggered protocol are then
published only while something (a recorder) reads them.

Steps at which no vehicle is on (or near) the corridor
(:func:`vbi_twin.core.engagement.engaged_vehicles`) need no exchange: the bridge publishes no
surface for them and the truck nodes, which compute the road under their wheels themselves,
run ahead; their states for those steps arrive early and are taken as they come.

The bridge waits for every registered truck at each step.  A truck that makes no progress
for ``truck_timeout`` (wall s) and whose node has not reported on ``/diagnostics`` for as
long is dropped: its axles leave the model, the drop is logged and reported on
``/diagnostics``, and the run goes on.  A truck node that is alive but held back (a lagging
reader flow-controls it; a sample it sent is being repaired by DDS) is waited for up to
``truck_wait_limit``.  In ``realtime`` mode the same protocol is
paced so that the state at ``t_k`` is reached at wall time ``t0 + t_k / rate``.

Incoming messages with NaN/inf, a non-positive static axle load at registration, an unknown
truck, a stamp out of order or malformed fields are rejected and counted; the run goes on.
"""

from __future__ import annotations

import sys
import time
from typing import Dict, List, Optional, Tuple

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vbi_twin.core.engagement import corridor_extent, engaged_vehicles
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import build_model
from vbi_twin.core.responses import midspan_operators
from vbi_twin.core.stepper import BridgeStepper
from vbi_twin.nodes import exchange_block as eb
from vbi_twin.nodes import messages as m
from vbi_twin.nodes import step_block as sb
from vbi_twin.nodes.params import choice, flag, integer, number, Setting
from vbi_twin.nodes.runtime import duration, run, TwinNode

REGISTER, RUNNING, FINISHED = 'registering', 'running', 'finished'
_PHASE_PLAN, _PHASE_FORCES = 'plan', 'forces'
HARDWARE_ID = m.BRIDGE_ID
TRUCK_HARDWARE_ID = m.TRUCK_ID
#: Wall s to wait for a sample that a truck sent before a later one that has come (DDS repairs
#: a lost sample within a heartbeat period, 3 s by default, and holds the later ones back).
REPAIR_S = 10.0


class BridgeNode(TwinNode):
    """The structure side of the twin (see the module docstring for the protocol)."""

    SETTINGS = (
        Setting('mode', 'lockstep', "'lockstep' (as fast as possible, deterministic) or "
                "'realtime' (paced to the wall clock x rate)", choice('lockstep', 'realtime')),
        Setting('rate', 1.0, 'realtime mode: simulated seconds per wall second',
                number(0.0, 1000.0, lo_open=True)),
        Setting('truck_timeout', 2.0, 'wall s without progress after which a truck is dropped',
                number(0.0, lo_open=True)),
        Setting('truck_wait_limit', 60.0, 'wall s without progress after which a truck is '
                'dropped although it still reports itself alive on /diagnostics (held back '
                'by a lagging reader, or waiting for a message being repaired)',
                number(0.0, lo_open=True)),
        Setting('start_timeout', 60.0, 'wall s to wait for every truck to register',
                number(0.0, lo_open=True)),
        Setting('wait_for_subscribers', 0, 'number of /vbi/steps subscribers (the monitor) to '
                'wait for before step 0 (at most start_timeout)', integer(0, 1000)),
        Setting('wait_for_midspan', 0, 'number of /vbi/midspan subscribers to wait for before '
                'step 0 besides the recorders',
                integer(0, 1000)),
        Setting('wait_for_recorders', 0, 'number of recorders (reading /vbi/midspan and /clock) '
                'to wait for before step 0, on top of wait_for_subscribers', integer(0, 1000)),
        Setting('shape_period', 0.02, 'sim s between deflected-shape and slope messages '
                '(0: every step)', number(0.0)),
        Setting('clock_period', 0.0, 'sim s between /clock messages (0: at every exchange, '
                'i.e. every step, or every block of the block coupling)',
                number(0.0)),
        Setting('steps_period', 0.01, 'sim s of steps per /vbi/steps message, the monitor\'s '
                'input (0: one step per message)', number(0.0, 10.0)),
        Setting('diagnostics_period', 1.0, 'wall s between /diagnostics messages',
                number(0.0, lo_open=True)),
        Setting('ack_timeout', 30.0, 'wall s to wait at the end for the readers (monitor, '
                'recorders) to acknowledge the last samples', number(0.0)),
        Setting('exit_when_done', True, 'exit after the last step', flag),
    )

    def __init__(self) -> None:
        super().__init__('vbi_bridge')
        s = self.settings
        self.realtime = s['mode'] == 'realtime'
        coupling = self.cfg.solver.coupling
        if coupling == 'iterated':
            raise ConfigError('solver.coupling', coupling, "'staggered' or 'block' for the nodes "
                              '(run the iterated scheme in-process)')
        #: block coupling: one exchange per K steps (K = 1 with the per-step protocol)
        self.blocks = coupling == 'block'
        self.K = self.cfg.solver.block_steps if self.blocks else 1
        model = build_model(self.cfg)
        self.model = model
        self.warm_up(model)
        self.dt = model.dt
        self.n_steps = model.n_steps
        self.stepper = BridgeStepper(model.structure, model.profile)
        fleet = model.fleet
        self.index = m.AxleIndex(fleet)
        self.extent = corridor_extent(model.structure)
        self.patch = float(model.profile.prof[4])
        self.steps_exchanged = 0
        self.ids = self.index.ids
        self.names = list(fleet.names)
        nv, nax = len(self.names), len(self.ids)
        self.n_axles = nax
        self.axle_vehicle = self.index.vehicle_of
        self.static_loads = fleet.static_loads.copy()
        # per vehicle: last step of the state / kinematics received, last progress (wall),
        # and for dropped vehicles the last step whose forces were applied
        self.last_state = [-1] * nv
        self.last_plan = [0] * nv
        self.progress = [time.monotonic()] * nv
        self.alive = [float('-inf')] * nv    # wall time of the truck node's last diagnostics
        self.vehicle_of_name = {n: v for v, n in enumerate(self.names)}
        self._waited: Dict[int, int] = {}    # vehicle -> step it was last waited for
        self.t_blocked = float('-inf')       # wall time the bridge last waited on a reader
        self.waits = 0                       # times a silent but alive truck was waited for
        self.active_list = [True] * nv
        self.n_active = nv
        # step -> number of active vehicles whose state / kinematics for it arrived
        self.n_state: Dict[int, int] = {}
        self.n_plan: Dict[int, int] = {}
        self.dropped: Dict[int, int] = {}
        self.drop_reason: Dict[int, str] = {}
        # step -> (x, f) and step -> (x, xdot) over all axles of the fleet (NaN: not received)
        # (block coupling: under the block's last step, one row per step of the block)
        self.states: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
        self.plans: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
        self._all_axles = np.arange(nax)
        self._groups: Dict[bytes, m.AxleGroup] = {}
        self._set_active()
        ops = midspan_operators(model)
        self._probes = (list(ops.names), ops.w, ops.moment)
        self._shapes = self._shape_index()
        self.rejected = {r: 0 for r in m.REJECT_REASONS}
        self.phase = REGISTER
        self.sub_phase = _PHASE_PLAN
        self.b = 0
        self.surf_k = 0
        self.surf = np.zeros((0, 4))
        self.surf_names: List[str] = []
        self.surf_step = -1
        self.t_created = time.monotonic()
        self.t_phase = self.t_created
        self.t0_wall = 0.0
        self.t_end_wall = 0.0
        self.t_surface = 0.0
        self.round_trip = np.full(self.n_steps + 1, np.nan)
        self.lag = np.full(self.n_steps + 1, np.nan)
        self._rt_k = -1
        self._clock_every = (max(1, int(round(s['clock_period'] / self.dt)))
                             if s['clock_period'] > 0 else 0)
        self._shape_every = max(1, int(round(s['shape_period'] / self.dt)))
        self.failed = ''
        self.events: List[str] = []

        self.lay_surface = m.JointStateLayout(self.active_names)
        self.lay_mid = m.JointStateLayout(self._probes[0])
        # /vbi/steps: the midspan columns of the structures in the model, and the block
        self._mid_cols = np.array([sb.midspan_column(n) - 1 for n in self._probes[0]],
                                  dtype=np.int64)
        self.block = sb.StepBlockWriter(nax, int(round(s['steps_period'] / self.dt)))
        self.reader = m.JointStateReader()
        self.pub_surface = self.create_publisher(JointState, m.SURFACE, m.EXCHANGE_QOS)
        self.pub_slope = self.create_publisher(JointState, m.SURFACE_SLOPE, m.SLOW_QOS)
        self.pub_mid = self.create_publisher(JointState, m.MIDSPAN, m.STEP_QOS)
        self.pub_steps = self.create_publisher(Float64MultiArray, m.STEPS, m.STEP_QOS)
        self.pub_clock = self.create_publisher(Clock, m.CLOCK, m.CLOCK_QOS)
        self.pub_diag = self.create_publisher(m.DiagnosticArray, m.DIAGNOSTICS, m.DIAG_QOS)
        self.pub_shape = {name: self.create_publisher(m.PolygonStamped, m.shape_topic(name),
                                                      m.SLOW_QOS)
                          for name in self._shapes}
        if self.blocks:
            self.pub_surface_block = self.create_publisher(Float64MultiArray, m.SURFACE_BLOCK,
                                                           m.EXCHANGE_QOS)
            self.create_subscription(Float64MultiArray, m.AXLES_BLOCK, self._on_axles_block,
                                     m.STEP_QOS)
        else:
            self.create_subscription(JointState, m.AXLES, self._on_axles, m.STEP_QOS,
                                     raw=True)
            self.create_subscription(JointState, m.AXLES_NEXT, self._on_next, m.STEP_QOS,
                                     raw=True)
        self.create_subscription(m.DiagnosticArray, m.DIAGNOSTICS, self._on_diagnostics,
                                 m.ALIVE_QOS)
        self.create_timer(0.05, self._poll)
        self.create_timer(s['diagnostics_period'], self._publish_diagnostics)
        self.get_logger().info(
            f'{s["mode"]} bridge: {self.n_steps} steps of {self.dt:g} s, '
            + (f'{self.K} steps per exchange, ' if self.blocks else '')
            + f'{len(self.names)} trucks ({", ".join(fleet.names)}) expected')

    # --- set-up helpers ------------------------------------------------------------------------
    def _shape_index(self) -> Dict[str, Tuple[np.ndarray, np.ndarray]]:
        """Shape message layout (node x) and free-DOF index of w per node (-1: a support)."""
        asm = self.model.structure.asm
        out = {}
        for i, spec in enumerate(asm.specs):
            ne = int(asm.geo[i, 2])
            x = np.linspace(spec.x0, spec.x0 + spec.length, ne + 1)
            dof = np.concatenate([asm.edofs[i, :ne, 0], asm.edofs[i, ne - 1:ne, 2]])
            out[spec.name] = (m.PolygonLayout(x), dof.astype(np.int64))
        return out

    def _set_active(self) -> None:
        """Axles of the vehicles not dropped, in fleet order (the order of simulate())."""
        active = np.array(self.active_list, dtype=bool)
        self.n_active = int(active.sum())
        self.active_idx = np.flatnonzero(active[self.axle_vehicle])
        self.active_names = [self.ids[j] for j in self.active_idx]
        if hasattr(self, 'lay_surface'):
            self.lay_surface = m.JointStateLayout(self.active_names)

    def _active_names(self) -> List[str]:
        return [n for v, n in enumerate(self.names) if self.active_list[v]]

    # --- incoming messages ---------------------------------------------------------------------
    def _reject(self, err: m.Rejected, topic: str) -> None:
        self.rejected[err.reason] += 1
        n = sum(self.rejected.values())
        if n <= 20 or n % 1000 == 0:
            self.get_logger().warning(f'rejected a message on {topic}: {err} ({n} so far)')
        if n <= 20:
            self._publish_diagnostics()

    def _slot(self, table: dict, k: int, rows: int = 1) -> Tuple[np.ndarray, np.ndarray]:
        """Arrays ``(rows, n_axles)`` of the steps ``k - rows + 1 .. k`` (NaN: not received)."""
        entry = table.get(k)
        if entry is None:
            entry = table[k] = (np.full((rows, self.n_axles), np.nan),
                                np.full((rows, self.n_axles), np.nan))
        return entry

    def _check_vehicles(self, g: m.AxleGroup, last: List[int], k: int, what: str) -> None:
        active = self.active_list
        for v in g.vehicle_list:
            if not active[v]:
                raise m.Rejected(m.DROPPED_TRUCK, f'truck {self.names[v]!r} was dropped')
            if last[v] != k - 1:
                raise m.Rejected(m.OUT_OF_ORDER, f'truck {self.names[v]!r}: {what} for step '
                                                 f'{k}, expected step {last[v] + 1}')

    def _count(self, table: Dict[int, int], last: List[int], k: int, g: m.AxleGroup) -> None:
        table[k] = table.get(k, 0) + len(g.vehicle_list)
        now = time.monotonic()
        for v in g.vehicle_list:
            last[v] = k
            self.progress[v] = now

    def _recount(self) -> None:
        """Recount the vehicles heard from per pending step (after a drop)."""
        act = [v for v, a in enumerate(self.active_list) if a]
        for table, last in ((self.n_state, self.last_state), (self.n_plan, self.last_plan)):
            for k in table:
                table[k] = sum(1 for v in act if last[v] >= k)

    def _on_axles(self, raw: bytes) -> None:
        try:
            msg, k, g = m.decode_axle_state(self.reader, raw, self.dt, self.index)
            eff = msg.effort
            self._check_vehicles(g, self.last_state, k, 'state')
            if k > self.surf_k and k > 0 and self._engaged_at(k, g):
                raise m.Rejected(m.OUT_OF_ORDER, f'state for step {k} before its surface')
        except m.Rejected as err:
            self._reject(err, m.AXLES)
            return
        xs, fs = self._slot(self.states, k)
        xs[0, g.axles] = msg.position
        fs[0, g.axles] = eff
        self._count(self.n_state, self.last_state, k, g)
        if k == 0:
            self._check_loads(g, eff)
        self._advance()

    def _engaged_at(self, k: int, g: m.AxleGroup, k_last: Optional[int] = None) -> bool:
        """
        Whether a vehicle of ``g`` is on the corridor at step ``k`` (.. ``k_last``), as announced.

        False while the announcement for ``k`` is not in yet (the topics are not ordered with
        respect to each other): the state is then taken as it is.
        """
        plan = self.plans.get(k if k_last is None else k_last)
        if plan is None:
            return False
        x, v = plan[0][:, g.axles], plan[1][:, g.axles]
        if np.isnan(x).any():
            return False
        return bool(engaged_vehicles(x.ravel(), v.ravel(), np.tile(self.axle_vehicle[g.axles],
                                                                   x.shape[0]),
                                     len(self.names), self.extent, self.patch, self.dt).any())

    def _check_loads(self, g: m.AxleGroup, loads: np.ndarray) -> None:
        ref = self.static_loads[g.axles]
        trucks = ', '.join(self.names[v] for v in g.vehicles)
        if np.any(np.abs(loads - ref) > 1e-6 * np.abs(ref)):
            self.get_logger().warning(
                f'trucks {trucks} registered static axle loads {loads.tolist()} N, the '
                f'configuration has {ref.tolist()} N (the monitor uses the configuration)')
        self.get_logger().info(f'registered {trucks}')

    def _on_next(self, raw: bytes) -> None:
        try:
            msg = self.reader.decode(raw)
            m.check_joint_state(msg, ('position', 'velocity'))
            k = m.stamp_step(msg, self.dt)
            g = self.index.group(msg.name)
            self._check_vehicles(g, self.last_plan, k, 'kinematics')
        except m.Rejected as err:
            self._reject(err, m.AXLES_NEXT)
            return
        xs, vs = self._slot(self.plans, k)
        xs[0, g.axles] = msg.position
        vs[0, g.axles] = msg.velocity
        self._count(self.n_plan, self.last_plan, k, g)
        self._advance()

    def _on_axles_block(self, msg: Float64MultiArray) -> None:
        """Take a truck node's states and kinematics of consecutive steps (block coupling)."""
        try:
            blk = eb.decode_axles(msg, self.index, self.n_steps, self._groups)
            g, k0, ks = blk.group, blk.k0, blk.n_states
            if ks:
                self._check_vehicles(g, self.last_state, k0, 'state')
                if k0 > self.surf_k and k0 > 0 and self._engaged_at(k0, g, k0 + ks - 1):
                    raise m.Rejected(m.OUT_OF_ORDER, f'state for step {k0} before its surface')
            if blk.n_rows > ks:
                self._check_vehicles(g, self.last_plan, k0 + ks, 'kinematics')
        except m.Rejected as err:
            self._reject(err, m.AXLES_BLOCK)
            return
        # the tables hold the rows of a block under its last step (truck and bridge blocks
        # are aligned on multiples of K); a node with every axle fills them at once
        ax, nv = g.axles, len(g.vehicle_list)
        whole = len(ax) == self.n_axles and bool(np.all(ax == self._all_axles))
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
        now = time.monotonic()
        for v in g.vehicle_list:
            if ks:
                self.last_state[v] = k0 + ks - 1
            if blk.n_rows > ks:
                self.last_plan[v] = k0 + blk.n_rows - 1
            self.progress[v] = now
        if k0 == 0 and ks:
            self._check_loads(g, blk.f[0])
        self._advance()

    def _on_diagnostics(self, msg: m.DiagnosticArray) -> None:
        """Note the trucks whose node is alive (it may have nothing to send: flow control)."""
        now = time.monotonic()
        for st in msg.status:
            if st.hardware_id != TRUCK_HARDWARE_ID:
                continue
            for name in m.status_values(st).get('vehicles', '').split(','):
                v = self.vehicle_of_name.get(name)
                if v is not None:
                    self.alive[v] = now

    def while_waiting(self, text: str) -> None:
        """Note that the bridge is held back by a lagging reader (no truck is heard meanwhile)."""
        self.t_blocked = time.monotonic()

    # --- the step machine ----------------------------------------------------------------------
    def _advance(self) -> None:
        """Do every step the received messages allow (and the pacing, in realtime mode)."""
        while True:
            if self.phase == REGISTER:
                if not self._can_start():
                    return
                self._start()
            elif self.phase == FINISHED:
                return
            elif self.sub_phase == _PHASE_PLAN:
                if not self._publish_surface():
                    return
            else:
                if not self._do_step():
                    return

    def _can_start(self) -> bool:
        if self.n_state.get(0, 0) < self.n_active:
            return False
        s = self.settings
        rec = s['wait_for_recorders']
        need, mid = s['wait_for_subscribers'], s['wait_for_midspan'] + rec
        if (self.pub_steps.get_subscription_count() < need
                or self.pub_mid.get_subscription_count() < mid
                or self.pub_clock.get_subscription_count() < rec):
            if time.monotonic() - self.t_created < s['start_timeout']:
                return False
            self.get_logger().warning(f'starting without the {need} /vbi/steps, {mid} '
                                      f'/vbi/midspan and {rec} /clock subscriber(s) waited for')
        return True

    def _start(self) -> None:
        self.t0_wall = time.perf_counter()
        self.phase = RUNNING
        self.sub_phase = _PHASE_PLAN
        self.t_phase = time.monotonic()
        self.get_logger().info(f'all trucks registered: running {self.n_steps} steps')
        st = self.stepper
        self._publish_outputs(0, st.u[None], st.v[None], *self.states[0])
        self.lag[0] = 0.0

    def _block_end(self) -> int:
        """Last step of the exchange after step ``b`` (``b + 1`` with the per-step protocol)."""
        return min(self.b + self.K, self.n_steps)

    def _publish_surface(self) -> bool:
        """Send the surface of the next step (block) once every truck's kinematics are in."""
        e = self._block_end()
        if self.n_plan.get(e, 0) < self.n_active:
            return False
        idx = self.active_idx
        b = self.b
        self.n_plan.pop(e, None)
        plan = self.plans.pop(e, None) or self._slot({}, e, e - b)    # (nothing: all dropped)
        px, pv = plan[0][:, idx], plan[1][:, idx]
        veh = np.tile(self.axle_vehicle[idx], e - b)
        if engaged_vehicles(px.ravel(), pv.ravel(), veh, len(self.names), self.extent,
                            self.patch, self.dt).any():
            x_prev, f_hold = self.states[b]
            if self.blocks:
                surf = self.stepper.predict_surfaces(px, pv, x_prev[-1, idx], f_hold[-1, idx])
                msg = eb.encode_surface(b + 1, idx, surf)
                self.t_surface = time.perf_counter()
                m.publish(self.pub_surface_block, msg, self.get_logger())
                if self.pub_surface.get_subscription_count():   # recorders: per step
                    for j in range(e - b):
                        m.publish(self.pub_surface, self.lay_surface.encode(
                            b + 1 + j, self.dt, surf[j, :, 0], surf[j, :, 1], surf[j, :, 2]),
                            self.get_logger())
            else:
                surf = self.stepper.surface(px[0], pv[0], x_prev[-1, idx])[None]
                msg = self.lay_surface.encode(e, self.dt, surf[0, :, 0], surf[0, :, 1],
                                              surf[0, :, 2])
                self.t_surface = time.perf_counter()
                m.publish(self.pub_surface, msg, self.get_logger())
            self.surf = surf[0]
            self.surf_names = self.active_names
            self.surf_step = b + 1
            self.steps_exchanged += e - b
        else:
            self.t_surface = float('nan')   # nobody on the corridor: no exchange this step
        self.surf_k = e
        self.sub_phase = _PHASE_FORCES
        self.t_phase = time.monotonic()
        return True

    def _do_step(self) -> bool:
        """Take the step (block) once every truck's forces are in (and it is due)."""
        e = self._block_end()
        if self.n_state.get(e, 0) < self.n_active:
            return False
        now = time.perf_counter()
        if self._rt_k != e:
            self._rt_k = e
            self.round_trip[e] = now - self.t_surface
        rate = self.settings['rate']
        if self.realtime and now < self.t0_wall + e * self.dt / rate:
            return False
        b0 = self.b
        xs, fs = self.states[e] if e in self.states else self._slot(self.states, e, e - b0)
        self.n_state.pop(e, None)
        idx = self.active_idx
        st = self.stepper
        if self.blocks:
            us, vs = st.step_block(xs[:, idx], fs[:, idx])
        else:
            st.step(xs[0, idx], fs[0, idx])
            us, vs = st.u[None], st.v[None]
        self.b = e
        if self.realtime:
            now = time.perf_counter()
            for k in range(b0 + 1, e + 1):
                self.lag[k] = now - (self.t0_wall + k * self.dt / rate)
        if e < self.n_steps:
            self.sub_phase = _PHASE_PLAN
            self.t_phase = time.monotonic()
            self._publish_surface()     # the critical path first, then the outputs
        self._publish_outputs(b0 + 1, us, vs, xs, fs)
        self.states.pop(b0, None)
        if e >= self.n_steps:
            self._finish_run()
            return False
        return True

    def deadline(self) -> Optional[float]:
        """Realtime mode: the wall time at which the next step is due, once its forces are in."""
        e = self._block_end()
        if self.realtime and self.phase == RUNNING and self.sub_phase == _PHASE_FORCES \
                and self.n_state.get(e, 0) >= self.n_active:
            return self.t0_wall + e * self.dt / self.settings['rate']
        return None

    def on_deadline(self) -> None:
        """Take the step that is due (if its forces are in)."""
        self._advance()

    def _publish_outputs(self, k0: int, us: np.ndarray, vs: np.ndarray, xs: np.ndarray,
                         fs: np.ndarray) -> None:
        """
        Publish the steps ``k0 ..`` reached: /vbi/steps rows, /clock, midspans, shapes.

        ``us``, ``vs`` (R, n_free): displacements and velocities at each step; ``xs``, ``fs``
        (R, n_axles): axle positions and contact forces applied (fleet order).
        """
        _, rows_w, rows_m = self._probes
        w, wdot, mom = us @ rows_w.T, vs @ rows_w.T, us @ rows_m.T
        self._add_rows(k0, w, wdot, mom, xs, fs)
        mid = self.pub_mid.get_subscription_count() > 0
        log = self.get_logger()
        for i in range(us.shape[0]):
            k = k0 + i
            if (k % self._clock_every == 0 if self._clock_every
                    else i == us.shape[0] - 1):
                m.publish(self.pub_clock, m.clock_bytes(k, self.dt), log)
            if mid:
                m.publish(self.pub_mid, self.lay_mid.encode(k, self.dt, w[i], wdot[i], mom[i]),
                          log)
            if k % self._shape_every == 0:
                u = us[i]
                for name, (lay, dof) in self._shapes.items():
                    self.pub_shape[name].publish(
                        lay.encode(k, self.dt, np.where(dof >= 0, u[np.maximum(dof, 0)], 0.0)))
                if len(self.surf) and self.surf_step > k:    # the surface of the step ahead
                    self.pub_slope.publish(m.joint_state(m.step_stamp(self.surf_step, self.dt),
                                                         self.surf_names, self.surf[:, 3]))

    def _add_rows(self, k0: int, w: np.ndarray, wdot: np.ndarray, mom: np.ndarray,
                  xs: np.ndarray, fs: np.ndarray) -> None:
        """Add steps ``k0 ..`` to the /vbi/steps block; send each block full or at the end."""
        rows = w.shape[0]
        mid = np.full((rows, sb.X0 - 1), np.nan)
        cols = self._mid_cols
        mid[:, cols], mid[:, cols + 1], mid[:, cols + 2] = w, wdot, mom
        if self.n_active < len(self.names):     # only the axles in the model, NaN for others
            idx = self.active_idx
            x, f = np.full_like(xs, np.nan), np.full_like(fs, np.nan)
            x[:, idx], f[:, idx] = xs[:, idx], fs[:, idx]
            xs, fs = x, f
        for msg in self.block.add_rows(k0, mid, xs, fs):
            m.publish(self.pub_steps, msg, self.get_logger())
        if k0 + rows - 1 >= self.n_steps:
            self._send_block()

    def _send_block(self) -> None:
        msg = self.block.take()
        if msg is not None:
            m.publish(self.pub_steps, msg, self.get_logger())

    # --- timers --------------------------------------------------------------------------------
    def _poll(self) -> None:
        """Start-up timeout, truck timeouts and the start condition (20 Hz wall timer)."""
        now = time.monotonic()
        s = self.settings
        if self.phase == REGISTER:
            if now - self.t_created > s['start_timeout']:
                for v in [v for v, a in enumerate(self.active_list)
                          if a and self.last_state[v] < 0]:
                    self._drop(v, f'not registered within start_timeout = '
                                  f'{s["start_timeout"]:g} s')
                if not self.n_active:
                    self._fail('no truck registered within start_timeout = '
                               f'{s["start_timeout"]:g} s')
                    return
            self._advance()
            return
        if self.phase == FINISHED:
            return
        k = self.b + 1
        last = self.last_plan if self.sub_phase == _PHASE_PLAN else self.last_state
        what = 'kinematics' if self.sub_phase == _PHASE_PLAN else 'forces'
        timeout, limit = s['truck_timeout'], s['truck_wait_limit']
        # a truck that sent a later message (the kinematics of k go out before the state of
        # k - 1, the state of k before the kinematics of k + 2) has sent what k needs: that
        # sample is being repaired by DDS (it comes within a few heartbeat periods)
        if self.blocks:             # (one topic: its samples come in order)
            sent = [False] * len(self.last_state)
        elif self.sub_phase == _PHASE_PLAN:
            sent = [st >= k - 1 for st in self.last_state]
        else:
            sent = [pl >= k + 2 for pl in self.last_plan]
        for v, a in enumerate(self.active_list):
            if not a or last[v] >= k:
                continue
            # (while the bridge itself waits on flow control it hears nobody)
            silent = now - max(self.progress[v], self.t_phase, self.t_blocked)
            if silent <= timeout:
                continue
            in_flight = sent[v] and silent <= max(timeout, REPAIR_S)
            if now - self.alive[v] > timeout and not in_flight:
                self._drop(v, f'no {what} for step {k} within truck_timeout = {timeout:g} s')
            elif silent > limit:
                self._drop(v, f'no {what} for step {k} within truck_wait_limit = {limit:g} s '
                              '(the truck node is alive)')
            elif self._waited.get(v) != k:
                self._waited[v] = k
                self.waits += 1
                self.get_logger().info(f'truck {self.names[v]!r} sent no {what} for step {k} '
                                       f'for {silent:.1f} s but its node is alive: waiting')
        self._advance()

    def _drop(self, v: int, reason: str) -> None:
        self.dropped[v] = int(self.last_state[v]) if self.phase != REGISTER else -1
        self.drop_reason[v] = reason
        self.active_list[v] = False
        self._set_active()
        self._recount()
        text = (f'dropped truck {self.names[v]!r} at step {self.b} '
                f'(t = {self.b * self.dt:.3f} s): {reason}')
        self.events.append(text)
        self.get_logger().warning(text)
        self._publish_diagnostics()

    def _fail(self, reason: str) -> None:
        self.failed = reason
        self.get_logger().error(reason)
        self.phase = FINISHED
        self._send_block()
        self._publish_diagnostics()
        self.exit_code = 1
        self.done = True

    def _finish_run(self) -> None:
        self.phase = FINISHED
        self.t_end_wall = time.perf_counter()
        st = self.stats()
        self.get_logger().info(
            f'finished {self.b} steps ({self.b * self.dt:.3f} s simulated) in '
            f'{st["wall_s"]:.3f} s wall: {st["realtime_factor"]:.2f} x real time; '
            f'round trip median {st["round_trip_ms"]["median"]:.3f} ms, '
            f'p99 {st["round_trip_ms"]["p99"]:.3f} ms')
        self._publish_diagnostics()
        # samples not yet acknowledged by a lagging reader (the monitor, a recorder) die with us
        # (/vbi/surface is also read by the trucks: a killed truck's reader never acknowledges)
        self.pub_surface.wait_for_all_acked(timeout=duration(5.0))
        if not m.wait_for_acks((self.pub_steps, self.pub_mid, self.pub_clock, self.pub_diag),
                               self.settings['ack_timeout']):
            self.get_logger().warning('exiting with samples not acknowledged by a reader '
                                      f'after ack_timeout = {self.settings["ack_timeout"]:g} s')
        self.write_result(self.stats())
        if self.settings['exit_when_done']:
            self.done = True

    # --- reporting -----------------------------------------------------------------------------
    def progress_text(self) -> str:
        """Return the phase and step, for the heartbeat file."""
        return f'{self.phase} step {self.b} of {self.n_steps}'

    def stats(self) -> dict:
        """Run statistics (the bridge's result file)."""
        wall = (self.t_end_wall or time.perf_counter()) - self.t0_wall if self.t0_wall else 0.0
        sim = self.b * self.dt
        rt = self.round_trip[1:self.b + 1]
        rt = rt[np.isfinite(rt)] * 1e3
        lag = self.lag[:self.b + 1]
        lag = lag[np.isfinite(lag)] * 1e3
        period_ms = 1e3 * self.dt / self.settings['rate']
        return {
            'node': self.get_fully_qualified_name(),
            'mode': self.settings['mode'],
            'rate': self.settings['rate'] if self.realtime else None,
            'state': 'failed' if self.failed else self.phase,
            'failure': self.failed,
            'steps': int(self.b),
            'steps_planned': int(self.n_steps),
            'sim_time_s': sim,
            'wall_s': wall,
            'realtime_factor': sim / wall if wall > 0 else float('nan'),
            'round_trip_ms': _quantiles(rt),
            'steps_exchanged': int(self.steps_exchanged),
            'silent_truck_waits': int(self.waits),
            'lag_ms': _quantiles(lag) if self.realtime else None,
            # the lag of each exchange's last step: how far the twin falls behind the wall
            # clock (for the block coupling the steps before it are (K - 1) dt older)
            'exchange_lag_ms': _quantiles(self._exchange_lag()) if self.realtime else None,
            # a step of a block is taken when the block's last step is due: K - 1 periods
            # after its own due time by construction (block coupling)
            'late_steps': int(np.sum(lag > self.K * period_ms)) if self.realtime else None,
            'steps_per_exchange': int(self.K),
            'trucks': list(self.names),
            'axles': len(self.ids),
            'dropped': [{'truck': self.names[v], 'last_step': last,
                         'reason': self.drop_reason[v]} for v, last in self.dropped.items()],
            'rejected': dict(self.rejected),
            'events': list(self.events),
        }

    def _exchange_lag(self) -> np.ndarray:
        """Lag (ms) behind the wall clock of the last step of every exchange taken."""
        ends = np.unique(np.minimum(np.arange(self.K, self.b + self.K, self.K), self.b))
        lag = self.lag[ends] * 1e3 if self.b else np.zeros(0)
        return lag[np.isfinite(lag)]

    def _publish_diagnostics(self) -> None:
        rej = sum(self.rejected.values())
        dropped = [self.names[v] for v in self.dropped]
        if self.failed:
            level, text = m.DiagnosticStatus.ERROR, self.failed
        else:
            level = m.DiagnosticStatus.WARN if (rej or dropped) else m.DiagnosticStatus.OK
            text = (f'{self.phase}: step {self.b}/{self.n_steps}, '
                    f'{self.n_active} trucks'
                    + (f', {len(dropped)} dropped' if dropped else '')
                    + (f', {rej} messages rejected' if rej else ''))
        values = {
            'state': 'failed' if self.failed else self.phase,
            'mode': self.settings['mode'],
            'step': self.b,
            'steps_total': self.n_steps,
            'sim_time_s': self.b * self.dt,
            'active_trucks': ','.join(self._active_names()),
            'dropped_trucks': ','.join(dropped),
        }
        for v, last in self.dropped.items():
            values[f'dropped/{self.names[v]}'] = last
        for reason, count in self.rejected.items():
            values[f'rejected/{reason}'] = count
        values['rejected_total'] = rej
        if self.phase == FINISHED and not self.failed:
            st = self.stats()
            values['wall_s'] = st['wall_s']
            values['realtime_factor'] = st['realtime_factor']
        status = m.diagnostic(f'{self.get_name()}: coupling', HARDWARE_ID, level, text, values)
        self.pub_diag.publish(m.diagnostic_array(m.step_stamp(self.b, self.dt), [status]))

    def finish(self, interrupted: bool) -> None:
        """Write the result file when the run stopped early (interrupted or failed)."""
        if interrupted or self.failed:
            if self.context.ok():        # (stopped by a signal: the context is shut down)
                try:
                    self._send_block()   # the steps taken reach the monitor
                except Exception as exc:  # noqa: BLE001 - still write the result
                    self.get_logger().error(f'sending the last steps: {exc}')
            self.write_result(self.stats())


def _quantiles(values: np.ndarray) -> dict:
    if not len(values):
        return {'median': float('nan'), 'p99': float('nan'), 'max': float('nan'), 'n': 0}
    return {'median': float(np.median(values)), 'p99': float(np.percentile(values, 99)),
            'max': float(np.max(values)), 'n': int(len(values))}


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``bridge_node`` / ``python -m vbi_twin.nodes.bridge_node``."""
    return run(BridgeNode, 'bridge_node', args)


if __name__ == '__main__':
    sys.exit(main())
