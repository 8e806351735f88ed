"""
Truck node: simulates the sprung masses of one or more vehicles of the configuration.

It registers with the bridge (``/vbi/axles`` at t = 0 with the static axle loads, and the
kinematics of steps 1 and 2 on ``/vbi/axles/next``), then answers every ``/vbi/surface``
message for step k with the axle state and contact forces at t_k on ``/vbi/axles`` and the
kinematics of step k + 2 on ``/vbi/axles/next`` (see :mod:`vbi_twin.nodes.bridge_node`).
Steps at which none of its vehicles is on (or near) the corridor
(:func:`vbi_twin.core.engagement.engaged_vehicles`) need no surface from the bridge: the node
computes the road under its wheels itself and goes on without waiting (it runs ahead).
The body states of each vehicle go to ``/vbi/trucks/<name>/state`` every ``state_period``.

With ``solver.coupling: block`` the same happens once per block of ``solver.block_steps``
steps on ``/vbi/surface/block`` and ``/vbi/axles/block`` (the states of the block and the
kinematics of the next one in one message); ``/vbi/axles`` and ``/vbi/axles/next`` are then
published only while a recorder reads them.

Several truck nodes can run at once, each with its own ``vehicle_subset``.

With ``traffic_file`` or ``traffic_topic`` set, the node simulates a traffic stream instead:
the configuration's vehicles are then slots (``slot00``, ...; ``vbi-twin launch --traffic``
writes them) that the vehicles of the feed take while they are in the model
(:mod:`vbi_twin.nodes.traffic_source`, :mod:`vbi_twin.core.slots`).
"""

from __future__ import annotations

import sys
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vbi_twin.core.engagement import corridor_extent, engaged_vehicles
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import build_model
from vbi_twin.core.stepper import BridgeStepper, FleetStepper
from vbi_twin.core.vehicles import Fleet
from vbi_twin.nodes import exchange_block as eb
from vbi_twin.nodes import messages as m
from vbi_twin.nodes.messages import RCLError
from vbi_twin.nodes.params import choice, flag, integer, names, number, Setting, text
from vbi_twin.nodes.runtime import run, TwinNode

HARDWARE_ID = m.TRUCK_ID
#: Steps by which the kinematics are announced ahead of the state.
LOOKAHEAD = 2
#: Steps run ahead (off the corridor) per callback before the node lets its executor in.
RUN_AHEAD_BATCH = 100


class TruckNode(TwinNode):
    """Vehicle side of the twin for the vehicles in ``vehicle_subset``."""

    SETTINGS = (
        Setting('vehicle_subset', ['*'], "names of the vehicles this node simulates ('*': all "
                'vehicles of vehicles.names)', names),
        Setting('state_period', 0.01, 'sim s between /vbi/trucks/<name>/state messages '
                '(0: every step, negative: none)', number()),
        Setting('wait_for_subscribers', 1, 'number of /vbi/axles subscribers (the bridge) to '
                'wait for before registering',
                integer(0, 1000)),
        Setting('wait_for_monitor', 0, 'number of monitors to wait for on the traffic topics '
                '(/vbi/traffic/vehicles and /vbi/traffic/loads) before registering',
                integer(0, 1000)),
        Setting('wait_for_recorders', 0, 'number of recorders (reading /vbi/axles and '
                '/vbi/axles/next) to wait for too', integer(0, 1000)),
        Setting('exit_when_done', True, "exit when the bridge reports 'finished'", flag),
        Setting('traffic_file', '', 'feed of vehicle records (CSV or TMG W records) to run '
                'on the slots (empty: the configured vehicles)', text),
        Setting('traffic_format', 'auto', 'format of traffic_file',
                choice('auto', 'csv', 'tmg', 'tmg-pipe')),
        Setting('traffic_topic', '', 'live source: std_msgs/String topic of records, one CSV '
                'line per vehicle (empty: none)', text),
        Setting('traffic_start_gap', 5.0, 'rigid road (m) before the corridor at which a '
                'feed vehicle enters', number(0.0, 1e4)),
        Setting('pace_rate', 0.0, 'run ahead of the bridge at most rate x the wall time since '
                'registration (0: unpaced; for realtime runs)', number(0.0)),
    )

    def __init__(self) -> None:
        super().__init__('vbi_truck')
        s = self.settings
        coupling = self.cfg.solver.coupling
        if coupling == 'iterated':
            raise ConfigError('solver.coupling', coupling, "'staggered' or 'block' for the nodes "
                              '(run the iterated scheme in-process)')
        if coupling == 'block' and (s['traffic_file'] or s['traffic_topic']):
            raise ConfigError('solver.coupling', coupling, "'staggered' with a traffic stream")
        #: block coupling: one exchange per K steps (see exchange_block)
        self.blocks = coupling == 'block'
        self.K = self.cfg.solver.block_steps if self.blocks else 1
        model = build_model(self.cfg)
        self.warm_up(model)
        self.dt = model.dt
        fleet = model.fleet
        subset = list(fleet.names) if s['vehicle_subset'] == ['*'] else s['vehicle_subset']
        unknown = [v for v in subset if v not in fleet.names]
        if unknown or len(set(subset)) != len(subset):
            raise ConfigError('vehicle_subset', subset, 'distinct names among vehicles.names: '
                              + ', '.join(fleet.names))
        chosen = [fleet.names.index(v) for v in subset]
        mask = np.isin(fleet.vehicle, chosen)
        self.sub = Fleet(fleet.veh[mask], fleet.kin[mask], fleet.vehicle[mask], fleet.names)
        self.stepper = FleetStepper(self.sub, model.structure.nm, model.profile)
        # the road alone: the bridge's surface kernel with the structures at rest
        self.road = BridgeStepper(model.structure, model.profile)
        self.n_steps = model.n_steps
        self.extent = corridor_extent(model.structure)
        self.patch = float(model.profile.prof[4])
        self.local_vehicle = np.unique(self.sub.vehicle, return_inverse=True)[1]
        self.n_local = len(chosen)
        self.steps_ahead = 0
        self.traffic = None
        if s['traffic_file'] or s['traffic_topic']:
            from vbi_twin.nodes.traffic_source import TrafficSource
            self.traffic = TrafficSource(self, model, s)
            self._state_every = 0       # slots, not vehicles: no per-vehicle state topics
        self.t_registered = 0.0
        self._x_prev = np.zeros(0)      # positions at the last step taken (set at registration)
        all_ids = m.axle_ids(fleet)
        self.axle_idx = np.flatnonzero(mask)     # fleet index of our axles
        self.ids = [all_ids[j] for j in self.axle_idx]
        self.vehicles = [fleet.names[v] for v in sorted(chosen)]
        self.rows = {fleet.names[v]: np.flatnonzero(self.sub.vehicle == v) for v in chosen}
        self._state_layout = {v: m.JointStateLayout([self.ids[r] for r in rows])
                              for v, rows in self.rows.items()}
        self.block_plan = (1, np.zeros((0, len(self.ids))), np.zeros((0, len(self.ids))))
        self.k = -1
        self.registered = False
        self.dropped = False
        self.rejected = {r: 0 for r in m.REJECT_REASONS}
        self._index: Dict[tuple, np.ndarray] = {}
        self._surf = np.zeros((len(self.ids), 4))
        self.plans: Dict[int, tuple] = {}
        if not hasattr(self, '_state_every'):
            self._state_every = (max(1, int(round(s['state_period'] / self.dt)))
                                 if s['state_period'] >= 0 else 0)
        self.t_created = time.monotonic()

        self.lay = m.JointStateLayout(self.ids)
        self.reader = m.JointStateReader()
        self.pub_axles = self.create_publisher(JointState, m.AXLES, m.STEP_QOS)
        self.pub_next = self.create_publisher(JointState, m.AXLES_NEXT, m.STEP_QOS)
        # a traffic stream's loads for the monitor, sent when they change (see _announce)
        self.pub_loads = (self.create_publisher(JointState, m.TRAFFIC_LOADS, m.STEP_QOS)
                          if self.traffic is not None else None)
        self._loads_sent: Optional[np.ndarray] = None
        self._loads_k = 0
        self.pub_state = {v: self.create_publisher(JointState, m.truck_state_topic(v),
                                                   m.SLOW_QOS) for v in self.vehicles}
        self.pub_diag = self.create_publisher(DiagnosticArray, m.DIAGNOSTICS, m.DIAG_QOS)
        if self.blocks:
            self.pub_block = self.create_publisher(Float64MultiArray, m.AXLES_BLOCK,
                                                   m.STEP_QOS)
            self.sub_surface = self.create_subscription(
                Float64MultiArray, m.SURFACE_BLOCK, self._on_surface_block, m.EXCHANGE_QOS)
        else:
            self.sub_surface = self.create_subscription(
                JointState, m.SURFACE, self._on_surface, m.EXCHANGE_QOS, raw=True)
        self.create_subscription(DiagnosticArray, m.DIAGNOSTICS, self._on_diagnostics,
                                 m.DIAG_QOS)
        self.create_timer(0.05, self._poll)
        # also the bridge's sign of life for a truck that has nothing to send (truck_timeout)
        self.create_timer(0.5, self._publish_diagnostics)
        self._t_diag = 0.0
        self._wait_text = ''
        self._ahead_timer = self.create_timer(0.001, self._run_ahead)
        self._ahead_timer.cancel()
        self.get_logger().info(f'simulating {", ".join(self.vehicles)} '
                               f'({len(self.ids)} axles)')

    def _poll(self) -> None:
        """Register once the bridge (and the monitor) are matched."""
        if self.registered:
            return
        rec = self.settings['wait_for_recorders']
        need = self.settings['wait_for_subscribers']
        # a traffic stream's announcements are read by the monitor (when one is expected)
        monitor = self.settings['wait_for_monitor'] if self.traffic is not None else 0
        # the bridge reads /vbi/axles/block with the block coupling, the per-step topics else
        bridge = 1 if self.blocks else 0
        if (self.pub_axles.get_subscription_count() < need + rec - bridge
                or self.pub_next.get_subscription_count() < 1 + rec - bridge
                or (bridge and self.pub_block.get_subscription_count() < 1)
                or (monitor and (self.traffic.pub.get_subscription_count() < monitor
                                 or self.pub_loads.get_subscription_count() < monitor + rec))
                or self.sub_surface.get_publisher_count() < 1):
            return
        self.registered = True
        self.t_registered = time.monotonic()
        self.k = 0
        x, xd = self._kinematics(0)
        self._x_prev = x
        if self.blocks:
            self._send_block(0, x[None], xd[None], self.sub.static_loads[None])
        else:
            m.publish(self.pub_axles, self.lay.encode(0, self.dt, x, xd, self.sub.static_loads),
                      self.get_logger())
            for j in range(1, LOOKAHEAD + 1):
                self._announce(j)
        self._publish_states(0)
        self.get_logger().info('registered with the bridge')
        self._run_ahead()

    def _engaged(self, k: int) -> bool:
        """Whether any of our vehicles interacts with the structures at step ``k``."""
        x, xd = self.plans[k]
        eng = engaged_vehicles(x, xd, self.local_vehicle, self.n_local, self.extent,
                               self.patch, self.dt)
        self._engaged_axles = eng[self.local_vehicle]
        return bool(eng.any())

    def _engaged_block(self) -> bool:
        """Whether any of our vehicles interacts with the structures in the next block."""
        _, x, xd = self.block_plan
        veh = np.tile(self.local_vehicle, x.shape[0])
        return bool(engaged_vehicles(x.ravel(), xd.ravel(), veh, self.n_local, self.extent,
                                     self.patch, self.dt).any())

    def _run_ahead(self) -> None:
        """Take the steps that need no surface from the bridge (off the corridor), in batches."""
        self._ahead_timer.cancel()
        if not self.registered or self.dropped:
            return
        for _ in range(max(1, RUN_AHEAD_BATCH // self.K)):
            k = self.k + 1
            if self.blocks:
                e = min(self.k + self.K, self.n_steps)
                if k > self.n_steps or self._engaged_block():
                    return
                if not self._may_run(e):
                    break
                self.steps_ahead += e - self.k
                self._take_block(None)
                continue
            if k > self.n_steps or self._engaged(k):
                return
            if not self._may_run(k):
                break                   # paced: try again on the next tick
            self.steps_ahead += 1
            self._take_step(k, False)
        self._ahead_timer.reset()

    def _may_run(self, k: int) -> bool:
        """Whether step ``k`` may be taken now (``pace_rate``: not ahead of the wall clock)."""
        rate = self.settings['pace_rate']
        return rate <= 0.0 or k * self.dt <= (time.monotonic() - self.t_registered) * rate

    def _kinematics(self, k: int) -> tuple:
        """Axle positions and velocities at step ``k`` (a traffic stream admits its arrivals)."""
        if self.traffic is not None:
            x, xd, self._plan_loads = self.traffic.fleet.plan(k)
            return x, xd
        return self.stepper.kinematics(k * self.dt)

    def _announce(self, k: int) -> None:
        x, xd = self.plans[k] = self._kinematics(k)
        # a traffic stream also announces the static loads of the vehicles in the slots
        loads = self._plan_loads if self.traffic is not None else None
        msg = self.lay.encode(k, self.dt, x, xd, loads)
        m.publish(self.pub_next, msg, self.get_logger())
        if loads is not None and (self._loads_sent is None or k >= self.n_steps
                                  or k - self._loads_k >= m.LOADS_EVERY
                                  or not np.array_equal(loads, self._loads_sent)):
            m.publish(self.pub_loads, msg, self.get_logger())
            self._loads_sent = np.array(loads, copy=True)
            self._loads_k = k

    def _reject(self, err: m.Rejected, topic: str) -> None:
        self.rejected[err.reason] += 1
        n = sum(self.rejected.values())
        if n <= 20 or n % 1000 == 0:
            self.get_logger().warning(f'rejected a message on {topic}: {err} ({n} so far)')

    def _on_surface(self, raw: bytes) -> None:
        if not self.registered or self.dropped:
            return
        try:
            msg = self.reader.decode(raw)
            m.check_joint_state(msg, ('position', 'velocity', 'effort'))
            k = m.stamp_step(msg, self.dt)
            if 0 < k <= self.k:
                return      # a step we took without the bridge (off the corridor)
            if k != self.k + 1:
                raise m.Rejected(m.OUT_OF_ORDER, f'surface for step {k}, expected {self.k + 1}')
        except m.Rejected as err:
            self._reject(err, m.SURFACE)
            return
        idx = self._index.get(msg.name)
        if idx is None:
            where = {name: i for i, name in enumerate(msg.name)}
            if not all(a in where for a in self.ids):
                self.dropped = True
                self.get_logger().error(f'the bridge no longer simulates our axles at step {k} '
                                        '(dropped): stopping')
                self._publish_diagnostics()
                return
            idx = np.array([where[a] for a in self.ids], dtype=np.int64)
            self._index.clear()
            self._index[msg.name] = idx
        surf = self._surf
        surf[:, 0] = msg.position[idx]
        surf[:, 1] = msg.velocity[idx]
        surf[:, 2] = msg.effort[idx]
        self._take_step(k, True)
        self._run_ahead()

    def _on_surface_block(self, msg: Float64MultiArray) -> None:
        """Take the block the bridge sent the surfaces of (block coupling); answer."""
        if not self.registered or self.dropped:
            return
        try:
            blk = eb.decode_surface(msg)
            k0 = blk.k0
            if 0 < k0 <= self.k:
                return      # a block we took without the bridge (off the corridor)
            e = min(self.k + self.K, self.n_steps)
            if k0 != self.k + 1 or blk.surf.shape[0] != e - self.k:
                raise m.Rejected(m.OUT_OF_ORDER, f'surface for steps {k0} .. '
                                                 f'{k0 + blk.surf.shape[0] - 1}, expected '
                                                 f'{self.k + 1} .. {e}')
        except m.Rejected as err:
            self._reject(err, m.SURFACE_BLOCK)
            return
        key = blk.axles.tobytes()
        idx = self._index.get(key)
        if idx is None:
            where = {int(a): i for i, a in enumerate(blk.axles)}
            if not all(int(a) in where for a in self.axle_idx):
                self.dropped = True
                self.get_logger().error(f'the bridge no longer simulates our axles at step '
                                        f'{k0} (dropped): stopping')
                self._publish_diagnostics()
                return
            idx = np.array([where[int(a)] for a in self.axle_idx], dtype=np.int64)
            self._index.clear()
            self._index[key] = idx
        self._take_block(blk.surf[:, idx, :])
        self._run_ahead()

    def _take_block(self, surf: Optional[np.ndarray]) -> None:
        """
        Step the sprung masses through the next block; send its states and the next kinematics.

        ``surf`` (K, n, 3): the bridge's surfaces; None: the road alone (no vehicle of ours on
        the corridor in the block).
        """
        k0, xs, xds = self.block_plan
        rows = xs.shape[0]
        e = k0 + rows - 1
        s4 = np.zeros((rows, len(self.ids), 4))
        if surf is None:
            for j in range(rows):
                s4[j] = self.road.surface(xs[j], xds[j], xs[j - 1] if j else self._x_prev)
        else:
            s4[:, :, :3] = surf
        self._x_prev = xs[-1]
        # in one kernel call per segment that ends at a step of a /vbi/trucks/<name>/state
        every = self._state_every
        cuts = [k - k0 + 1 for k in range(k0, e + 1) if every and k % every == 0]
        parts, j0 = [], 0
        for j1 in cuts + ([rows] if not cuts or cuts[-1] < rows else []):
            parts.append(self.stepper.step_block(s4[j0:j1]))
            j0 = j1
            self._publish_states(k0 + j1 - 1)
        fs = np.concatenate(parts)
        self.k = e
        self._send_block(k0, xs, xds, fs)

    def _send_block(self, k0: int, xs: np.ndarray, xds: np.ndarray, fs: np.ndarray) -> None:
        """Send states ``k0 ..`` and the kinematics of the next block (block coupling)."""
        ks = xs.shape[0]
        e = k0 + ks - 1
        nxt = min(e + self.K, self.n_steps) - e
        n = len(self.ids)
        px, pv = np.empty((nxt, n)), np.empty((nxt, n))
        for j in range(nxt):
            px[j], pv[j] = self._kinematics(e + 1 + j)
        self.block_plan = (e + 1, px, pv)
        if nxt:
            xs, xds = np.concatenate((xs, px)), np.concatenate((xds, pv))
            fs = np.concatenate((fs, np.full((nxt, n), np.nan)))
        m.publish(self.pub_block, eb.encode_axles(k0, self.axle_idx, xs, xds, fs, ks),
                  self.get_logger())
        # the per-step topics, for recorders
        if self.pub_axles.get_subscription_count():
            for j in range(ks):
                m.publish(self.pub_axles, self.lay.encode(k0 + j, self.dt, xs[j], xds[j],
                                                          fs[j]), self.get_logger())
        if self.pub_next.get_subscription_count():
            for j in range(ks, xs.shape[0]):
                m.publish(self.pub_next, self.lay.encode(k0 + j, self.dt, xs[j], xds[j]),
                          self.get_logger())

    def _take_step(self, k: int, from_bridge: bool) -> None:
        """
        Step the sprung masses to ``t_k``; publish the state and the plan of ``k + 2``.

        ``from_bridge``: ``self._surf`` holds the bridge's surface for step ``k``; otherwise
        the road alone is under the wheels (no vehicle on the corridor).
        """
        if self.traffic is not None:
            self._engaged(k)
            self.plans.pop(k)
            x, xd, f = self.traffic.fleet.step(k, self._surf[:, :3] if from_bridge else None,
                                               self._engaged_axles)
        else:
            if not from_bridge:
                x, xd = self.plans[k]
                self._surf[:] = self.road.surface(x, xd, self._x_prev)
            f = self.stepper.step(self._surf)
            x, xd = self.plans.pop(k)     # the kinematics announced for this step
        self._x_prev = x
        m.publish(self.pub_axles, self.lay.encode(k, self.dt, x, xd, f), self.get_logger())
        self._announce(k + LOOKAHEAD)
        self.k = k
        self._publish_states(k)

    def _publish_states(self, k: int) -> None:
        if not self._state_every or k % self._state_every:
            return
        z = self.stepper.z
        for v, rows in self.rows.items():
            self.pub_state[v].publish(self._state_layout[v].encode(k, self.dt, z[rows, 0],
                                                                   z[rows, 1], z[rows, 2]))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.hardware_id == m.BRIDGE_ID and m.status_values(st).get('state') \
                    in ('finished', 'failed'):
                if self.settings['exit_when_done'] and self.registered:
                    self.get_logger().info(f'bridge {m.status_values(st)["state"]}: exiting')
                    self.done = True

    def while_waiting(self, text: str) -> None:
        """Tell the bridge (on /diagnostics) that a lagging reader holds this truck back."""
        if time.monotonic() - self._t_diag >= 0.25:
            self._wait_text = text
            try:
                self._publish_diagnostics()
            finally:
                self._wait_text = ''

    def _publish_diagnostics(self) -> None:
        self._t_diag = time.monotonic()
        rej = sum(self.rejected.values())
        if self.dropped:
            level, text = DiagnosticStatus.ERROR, f'dropped by the bridge at step {self.k}'
        elif not self.registered:
            level, text = DiagnosticStatus.OK, 'waiting for the bridge'
        else:
            level = DiagnosticStatus.WARN if rej else DiagnosticStatus.OK
            text = f'step {self.k}' + (f', {rej} messages rejected' if rej else '')
            if self._wait_text:
                text += f', {self._wait_text}'
        values = {'vehicles': ','.join(self.vehicles), 'axles': len(self.ids), 'step': self.k,
                  'registered': self.registered, 'dropped': self.dropped}
        for reason, count in self.rejected.items():
            values[f'rejected/{reason}'] = count
        if self.traffic is not None:
            values.update(self.traffic.values())
            skipped = self.traffic.rejected
            if skipped and level == DiagnosticStatus.OK:
                level = DiagnosticStatus.WARN
                text += f', {skipped} feed records/vehicles skipped'
        status = m.diagnostic(f'{self.get_name()}: trucks', HARDWARE_ID, level, text, values)
        self.pub_diag.publish(m.diagnostic_array(m.step_stamp(max(self.k, 0), self.dt),
                                                 [status]))

    def finish(self, interrupted: bool) -> None:
        """Let the readers take the last states (unless interrupted); write the result file."""
        if not interrupted and rclpy.ok():
            # samples not yet acknowledged by a lagging reader (the monitor) die with us
            try:
                m.wait_for_acks((self.pub_axles, self.pub_next), 30.0)
            except RCLError:
                pass
        self.write_result({'node': self.get_fully_qualified_name(), 'vehicles': self.vehicles,
                           'step': self.k, 'steps_ahead': self.steps_ahead,
                           'traffic': self.traffic.values() if self.traffic else None,
                           'dropped': self.dropped,
                           'rejected': dict(self.rejected)})


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``truck_node`` / ``python -m vbi_twin.nodes.truck_node``."""
    return run(TruckNode, 'truck_node', args)


if __name__ == '__main__':
    sys.exit(main())
