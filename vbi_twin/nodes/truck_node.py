"""
Truck node: simulates the sprung masses of one or more vehicles of the configuration.

The node wires ROS to :class:`vbi_twin.protocol.truck_side.TruckSide`, the truck's side of the
block exchange (one round trip per block of ``K`` steps: ``solver.block_steps`` with
``solver.coupling: block``, 1 with ``staggered``): it registers once the bridge reads
``/vbi/axles/block``, answers every ``/vbi/surface/block`` with the block's axle states and
the next block's kinematics on ``/vbi/axles/block``, and runs ahead over the blocks in which
none of its vehicles is near the corridor.  ``/vbi/axles`` and ``/vbi/axles/next`` carry the
same rows step by step, published only while something reads them (a viewer, a recorder with
``per_step``).  The body states of each vehicle go to ``/vbi/trucks/<name>/state`` every
``state_period`` (:mod:`vbi_twin.protocol.truck_states`: per axle, then bounce and pitch of
each body of a rigid-body vehicle; a traffic stream's vehicles under their slot's name).

The node's sign of life for the bridge is ``/vbi/trucks/status`` (2 Hz wall, and while a
lagging reader holds it back); it learns the end of the run and its drops from
``/vbi/bridge/status``.  ``/diagnostics`` carries the same values, for people and tools.

Several truck nodes can run at once, each with its own ``vehicle_subset``.  With
``traffic_file`` or ``traffic_topic`` set, the node runs a traffic stream on the slots of the
configuration instead (:mod:`vbi_twin.nodes.traffic_source`, :mod:`vbi_twin.core.slots`), again
in each run the bridge starts (:mod:`vbi_twin.protocol.traffic_feed`).
"""

from __future__ import annotations

import json
import sys
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import build_model
from vbi_twin.core.stepper import FleetStepper
from vbi_twin.nodes import exchange_block as eb
from vbi_twin.nodes import messages as m
from vbi_twin.nodes import node_settings
from vbi_twin.nodes.messages import RCLError
from vbi_twin.nodes.run_end import BRIDGE
from vbi_twin.nodes.runtime import duration, run, TwinNode
from vbi_twin.protocol import run_reset as rr
from vbi_twin.protocol.truck_io import Outbox
from vbi_twin.protocol.truck_side import TruckSide
from vbi_twin.protocol.truck_states import StateReadout

#: Wall s the node waits at the end for its readers to acknowledge its last samples.
ACK_TIMEOUT = 30.0


class TruckNode(TwinNode):
    """Vehicle side of the twin for the vehicles in ``vehicle_subset``."""

    SETTINGS = node_settings.TRUCK

    def __init__(self) -> None:
        super().__init__('vbi_truck')
        s = self.settings
        sv = self.cfg.solver
        K = rr.exchange_steps(sv)
        model = build_model(self.cfg)
        self.warm_up(model)
        # and the block kernel of the sprung masses, on scratch state (a fresh install would
        # compile it in the first block, silent for longer than the bridge's truck_timeout)
        FleetStepper(model.fleet, model.structure.nm, model.profile).step_block(
            np.zeros((1, model.fleet.n_axles, 4)))
        self.dt = dt = model.dt
        fleet = model.fleet
        subset = list(fleet.names) if s['vehicle_subset'] == ['*'] else s['vehicle_subset']
        self.traffic = None
        if s['traffic_file'] or s['traffic_topic']:
            from vbi_twin.nodes.traffic_source import TrafficSource
            self.traffic = TrafficSource(self, model, s, K,
                                         lambda: self.side.earliest_entry_step())
        every = (max(1, int(round(s['state_period'] / dt))) if s['state_period'] >= 0 else 0)
        self.side = TruckSide(model, subset, K, pace_rate=s['pace_rate'],
                              slots=self.traffic.fleet if self.traffic else None,
                              state_every=every)
        side = self.side
        ids = m.axle_ids(fleet)
        self.ids = [ids[j] for j in side.axle_idx]
        self.lay = m.JointStateLayout(self.ids)
        # the state messages: axles, then bounce and pitch of each body of a rigid vehicle
        self.readout = StateReadout(self.ids, sv.tyres)
        self._state_layouts: dict = {}
        self._t_status = 0.0
        self.base_cfg, self._status_values = self.cfg, {}

        self.pub_block = self.create_publisher(Float64MultiArray, m.AXLES_BLOCK, m.STEP_QOS)
        self.pub_axles = self.create_publisher(JointState, m.AXLES, m.STEP_QOS)
        self.pub_next = self.create_publisher(JointState, m.AXLES_NEXT, m.STEP_QOS)
        self.pub_loads = self.pub_vehicles = None
        if self.traffic is not None:
            self.pub_loads = self.create_publisher(JointState, m.TRAFFIC_LOADS, m.STEP_QOS)
            self.pub_vehicles = self.create_publisher(String, m.TRAFFIC_VEHICLES, m.STEP_QOS)
        self.pub_state = {v: self.create_publisher(JointState, m.truck_state_topic(v),
                                                   m.SLOW_QOS)
                          for v in side.vehicles}
        self.pub_status = self.create_publisher(DiagnosticStatus, m.TRUCK_STATUS,
                                                m.LIVENESS_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, m.DIAGNOSTICS, m.DIAG_QOS)
        self.sub_surface = self.create_subscription(Float64MultiArray, m.SURFACE_BLOCK,
                                                    self._on_surface_block, m.EXCHANGE_QOS)
        self.create_subscription(DiagnosticStatus, m.BRIDGE_STATUS, self._on_bridge_status,
                                 m.LATCHED_QOS)
        self.create_timer(0.05, self._poll)
        self.create_timer(0.5, self._publish_status)
        self._ahead_timer = self.create_timer(0.001, self._run_ahead)
        self._ahead_timer.cancel()
        self.get_logger().info(f'simulating {", ".join(side.vehicles)} ({len(self.ids)} axles, '
                               f'{K} steps per exchange)')

    # --- wiring --------------------------------------------------------------------------------
    def _poll(self) -> None:
        """Register once the bridge (and the monitor, the recorders) are matched."""
        if self.side.registered:
            return
        s = self.settings
        need, rec = s['wait_for_subscribers'], s['wait_for_recorders']
        per_step = s['wait_for_step_recorders']
        monitor = s['wait_for_monitor'] if self.traffic is not None else 0
        bridge = min(need, 1)
        if (self.pub_block.get_subscription_count() < bridge + rec
                or self.sub_surface.get_publisher_count() < bridge
                or self.pub_axles.get_subscription_count() < need - bridge + per_step
                or self.pub_next.get_subscription_count() < per_step
                or any(p.get_subscription_count() < rec for p in self.pub_state.values())
                or (monitor and (self._vehicle_readers() < monitor
                                 or self.pub_loads.get_subscription_count() < monitor + rec))):
            return
        # the registration (step 0) is sent once: to the bridge itself, not to whichever
        # reader of the blocks came first (a viewer)
        if bridge and not (self.peer_on(self.pub_block.topic_name, BRIDGE)
                           and self.peer_on(self.sub_surface.topic_name, BRIDGE, True)):
            return
        self._dispatch(self.side.register(time.monotonic()))

    def _vehicle_readers(self) -> int:
        """Readers of the vehicle announcements but the bridge's markers (the monitors)."""
        pub = self.pub_vehicles
        n = pub.get_subscription_count()
        return n - 1 if n and self.peer_on(pub.topic_name, BRIDGE) else n

    @property
    def rejected(self) -> dict:
        """Messages rejected so far, by reason."""
        return self.side.rejected

    def _on_surface_block(self, msg: Float64MultiArray) -> None:
        try:
            blk = eb.decode_surface(msg)
        except m.Rejected as err:
            self._dispatch(self.side.reject(err.reason, err.detail))
            return
        self._dispatch(self.side.on_surface(blk, time.monotonic()))

    def _run_ahead(self) -> None:
        self._ahead_timer.cancel()
        self._dispatch(self.side.run_ahead(time.monotonic()))

    def _on_bridge_status(self, msg: DiagnosticStatus) -> None:
        self._status_values = m.status_values(msg)
        self._dispatch(self.side.on_bridge_status(self._status_values))

    def _restart(self) -> None:
        """Start the bridge's new run: the vehicles at their start, the run's configuration."""
        log, values, run = self.get_logger(), self._status_values, self.side.runs.run
        try:
            cfg, model = rr.run_model(self.base_cfg, values)
            # a traffic stream: a feed file again from its start, a live source going on
            slots = (self.traffic.restart(model, rr.exchange_steps(cfg.solver), run)
                     if self.traffic is not None else None)
        except ConfigError as exc:
            log.error(f'run {values.get(rr.RUN)}: {exc}: not taking part')
            self.side.done = True
            return
        self.cfg, self.dt = cfg, model.dt
        self.side = self.side.restarted(model, slots)
        self.readout = StateReadout(self.ids, cfg.solver.tyres)
        self._publish_status()

    def _dispatch(self, out: Outbox) -> None:
        """Publish what the protocol machine returned."""
        log = self.get_logger()
        for level, line in out.notes:
            # (one call site per severity: rclpy's logger keeps the severity of a call site)
            if level == 'error':
                log.error(line)
            elif level == 'warning':
                log.warning(line)
            else:
                log.info(line)
        for a in out.admissions:
            m.publish(self.pub_vehicles, String(data=json.dumps(a.__dict__)), log)
        axles = self.side.axle_idx
        for b in out.blocks:
            m.publish(self.pub_block, eb.encode_axles(b.k0, axles, b.x, b.xdot, b.f,
                                                      b.n_states), log)
            # the per-step topics, for recorders
            if self.pub_axles.get_subscription_count():
                for j in range(b.n_states):
                    m.publish(self.pub_axles, self.lay.encode(b.k0 + j, self.dt, b.x[j],
                                                              b.xdot[j], b.f[j]), log)
            if self.pub_next.get_subscription_count():
                for j in range(b.n_states, b.x.shape[0]):
                    m.publish(self.pub_next, self.lay.encode(b.k0 + j, self.dt, b.x[j],
                                                             b.xdot[j]), log)
        for ld in out.loads:
            m.publish(self.pub_loads, self.lay.encode(ld.k, self.dt, ld.x, ld.xdot, ld.loads),
                      log)
        for body in out.bodies:
            for st in self.readout.states(body):
                lay = self._state_layouts.get(st.names)
                if lay is None:
                    if len(self._state_layouts) > 256:
                        self._state_layouts.clear()
                    lay = self._state_layouts[st.names] = m.JointStateLayout(st.names)
                self.pub_state[st.vehicle].publish(lay.encode(st.k, self.dt, st.z[:, 0],
                                                              st.z[:, 1], st.z[:, 2]))
        if out.status:
            self._publish_status()
        if out.done and self.settings['exit_when_done']:
            self.done = True
        if out.again:
            self._ahead_timer.reset()
        if out.restart:
            self._restart()

    # --- status --------------------------------------------------------------------------------
    def while_waiting(self, text: str) -> None:
        """Tell the bridge that a lagging reader holds this truck back (it is alive)."""
        if time.monotonic() - self._t_status >= 0.25:
            self._publish_status(held_back=True)

    def _publish_status(self, held_back: bool = False) -> None:
        """Publish the status on /vbi/trucks/status and on /diagnostics."""
        self._t_status = time.monotonic()
        st = self.side.status(held_back)
        values = {**st.values(), **self.side.side.wheels.values()}   # tyres: separations
        rej = sum(n for _, n in st.rejected)
        if st.dropped:
            level, line = DiagnosticStatus.ERROR, f'dropped by the bridge at step {st.step}'
        elif not st.registered:
            level, line = DiagnosticStatus.OK, 'waiting for the bridge'
        else:
            level = DiagnosticStatus.WARN if rej else DiagnosticStatus.OK
            line = (f'step {st.step}' + (f', {rej} messages rejected' if rej else '')
                    + (', held back by a lagging reader' if held_back else ''))
        name = f'{self.status_name()}: trucks'
        self.pub_status.publish(m.diagnostic(name, m.TRUCK_ID, level, line, values))
        if self.traffic is not None:
            values.update(self.traffic.values())
            skipped = self.traffic.rejected
            if skipped and level == DiagnosticStatus.OK:
                level = DiagnosticStatus.WARN
                line += f', {skipped} feed records/vehicles skipped'
        self.pub_diag.publish(m.diagnostic_array(m.step_stamp(max(st.step, 0), self.dt),
                                                 [m.diagnostic(name, m.TRUCK_ID, level, line,
                                                               values)]))

    def finish(self, interrupted: bool) -> None:
        """Let the readers take the last states (unless interrupted); write the result file."""
        if not interrupted and rclpy.ok():
            # samples not yet acknowledged by a lagging reader (recorder, monitor) die with us;
            # the per-step topics have readers only when a recorder or a viewer reads them
            pubs = (self.pub_block, *self.pub_state.values(), self.pub_loads,
                    self.pub_vehicles, self.pub_axles, self.pub_next)
            pubs = [p for p in pubs if p is not None and p.get_subscription_count()]
            try:
                if not m.wait_for_acks(pubs, ACK_TIMEOUT):
                    late = [p.topic_name for p in pubs if not p.wait_for_all_acked(
                        timeout=duration(0.0))]
                    self.get_logger().warning(
                        f'exiting with samples on {", ".join(late)} not acknowledged by a '
                        f'reader after {ACK_TIMEOUT:g} s')
            except RCLError:
                pass
        side = self.side
        self.write_result({'node': self.get_fully_qualified_name(),
                           'vehicles': list(side.vehicles), 'step': side.k,
                           'steps_ahead': side.steps_ahead,
                           'traffic': self.traffic.values() if self.traffic else None,
                           'dropped': side.dropped, 'rejected': dict(side.rejected)})


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``truck_node`` / ``python -m vbi_twin.nodes.truck_node``."""
    return run(TruckNode, 'truck_node', args)


if __name__ == '__main__':
    sys.exit(main())
