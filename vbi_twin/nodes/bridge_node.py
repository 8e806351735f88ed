"""
Bridge node: the deck and approach-slab FE models, wired to the coupling protocol.

The protocol (registration, one exchange per block of K steps, drops, rejections, pacing, end
of run) is :class:`vbi_twin.protocol.bridge_side.BridgeProtocol`; this node only decodes what
comes in, feeds it to the machine and publishes what the machine says::

    /vbi/axles/block    -> decode -> machine -> /vbi/surface/block     (the exchange)
    /vbi/trucks/status  -> the trucks' liveness                        (drops)
    machine outputs     -> /vbi/steps (the monitor), /clock, /vbi/midspan, shapes, slopes,
                           /vbi/slabs/contact, /vbi/sensors/block (the configured sensors)
    machine state       -> /vbi/bridge/status (latched), /diagnostics (for people)
    vbi/pause, vbi/resume (std_srvs/Trigger, realtime) -> the machine's pacing
    vbi/reset, vbi/load_config -> a new run (nodes/bridge_services.py)

``/vbi/surface`` (one message per step) is published only while something reads it.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Dict, List, Optional

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vbi_twin.core.model import build_model
from vbi_twin.nodes import exchange_block as eb
from vbi_twin.nodes import messages as m
from vbi_twin.nodes import node_settings
from vbi_twin.nodes.bridge_markers import MARKER_SETTINGS
from vbi_twin.nodes.bridge_services import BridgeServices
from vbi_twin.nodes.runtime import duration, run, TwinNode
from vbi_twin.protocol import bridge_side as bs
from vbi_twin.protocol import run_reset as rr
from vbi_twin.protocol.blocks import SLOT_NAME


class BridgeNode(TwinNode):
    """The structure side of the twin (see the module docstring)."""

    SETTINGS = node_settings.BRIDGE + MARKER_SETTINGS

    def __init__(self) -> None:
        super().__init__('vbi_bridge')
        s = self.settings
        self.realtime = s['mode'] == 'realtime'
        rr.exchange_steps(self.cfg.solver)      # the nodes run staggered or block only
        self.model = model = build_model(self.cfg)
        self.warm_up(model)
        self.limits = bs.Limits(s['truck_timeout'], s['truck_wait_limit'], s['start_timeout'],
                                s['rate'] if self.realtime else 0.0)
        self.index = m.AxleIndex(model.fleet)
        self.ids, self.names = self.index.ids, list(model.fleet.names)
        self._groups: Dict[bytes, m.AxleGroup] = {}
        self._surface_layouts: Dict[bytes, m.JointStateLayout] = {}
        self.pub_surface_block = self.create_publisher(Float64MultiArray, m.SURFACE_BLOCK,
                                                       m.EXCHANGE_QOS)
        self.pub_surface = self.create_publisher(JointState, m.SURFACE, m.EXCHANGE_QOS)
        self.control = BridgeServices(self)
        self.start_run(model, 1, time.perf_counter())
        self.pub_status = self.create_publisher(m.DiagnosticStatus, m.BRIDGE_STATUS,
                                                m.LATCHED_QOS)
        self.pub_diag = self.create_publisher(m.DiagnosticArray, m.DIAGNOSTICS, m.DIAG_QOS)
        self.create_subscription(Float64MultiArray, m.AXLES_BLOCK, self._on_axles_block,
                                 m.STEP_QOS)
        self.create_subscription(m.DiagnosticStatus, m.TRUCK_STATUS, self._on_truck_status,
                                 m.LIVENESS_QOS)
        self.create_timer(0.05, self._poll)
        self.create_timer(s['diagnostics_period'], self._publish_status)
        self._publish_status()
        self.get_logger().info(
            f'{s["mode"]} bridge: {self.n_steps} steps of {self.dt:g} s, {self.K} steps per '
            f'exchange, {len(self.names)} trucks ({", ".join(self.names)}) expected')

    def start_run(self, model: Any, run: int, now: float) -> None:
        """Start run ``run`` of ``model`` at step 0, the structure at rest (vbi/reset)."""
        self.model = model
        self.K = rr.exchange_steps(model.config.solver)
        self.dt, self.n_steps = model.dt, model.n_steps
        self.proto = bs.BridgeProtocol.for_model(model, self.K, self.limits, now)
        self.proto.run = run
        self.proto.readers_ready = False    # until the readers waited for are matched
        self.out = self.control.outputs(model)
        self.block = self.out.block
        self.pub_mid, self.pub_steps, self.pub_clock = (self.out.pub_mid, self.out.pub_steps,
                                                        self.out.pub_clock)
        if run > 1:
            self._publish_status()

    # --- in: messages, liveness, timers ---
    def _on_axles_block(self, msg: Float64MultiArray) -> None:
        try:
            blk = eb.decode_axles(msg, self.index, self.n_steps, self._groups)
        except m.Rejected as err:
            self._act(self.proto.on_rejected, err)
            return
        if self.proto.state == bs.REGISTERING:     # (the registration may complete now)
            self.proto.readers_ready = self._readers_ready()
        self._act(self.proto.on_axles, blk)

    def _on_truck_status(self, st: m.DiagnosticStatus) -> None:
        values = m.status_values(st)
        step = values.get('step', '')
        step = int(step) if step.lstrip('-').isdigit() else -1
        self.proto.on_liveness(values.get('vehicles', '').split(','), step, time.perf_counter())

    def while_waiting(self, text: str) -> None:
        """Note that the bridge is held back by a lagging reader (no truck is heard meanwhile)."""
        self.proto.held_back(time.perf_counter())

    def _readers_ready(self) -> bool:
        s = self.settings
        rec = s['wait_for_recorders']
        per_step = s['wait_for_step_recorders']
        return (self.pub_steps.get_subscription_count() >= s['wait_for_subscribers']
                and self.pub_mid.get_subscription_count() >= s['wait_for_midspan'] + per_step
                and (not per_step or self.pub_surface.get_subscription_count() >= per_step)
                and self.pub_clock.get_subscription_count() >= rec
                # (the truck nodes read it too: at least one besides the recorders)
                and (not rec or self.pub_surface_block.get_subscription_count() >= rec + 1)
                and all(p.get_subscription_count() >= rec
                        for p in (self.out.pub_slope, *self.out.pub_shape.values(),
                                  *self._contact_pub())))

    def _contact_pub(self) -> tuple:
        """Return the optional recorded publishers: slab contact, virtual sensors."""
        pubs = (self.out.pub_contact,) if self.out.pub_contact is not None else ()
        return pubs + (self.out.sensors.publishers if self.out.sensors is not None else ())

    def _poll(self) -> None:
        if self.proto.state == bs.REGISTERING:
            self.proto.readers_ready = self._readers_ready()
        self._act(self.proto.poll)

    def deadline(self) -> Optional[float]:
        """Realtime mode: the wall time the next block is due at, once its forces are in."""
        return self.proto.due()

    def on_deadline(self) -> None:
        """Take the block that is due."""
        self._act(self.proto.poll)

    # --- out: what the machine says ---
    def _act(self, step: Callable[..., list], *args: Any) -> None:
        """Call the machine with ``args`` and the wall clock; carry out what it returns."""
        t = time.perf_counter()
        self._carry_out(step(*args, t))
        done = time.perf_counter()
        if done - t > 0.2:      # the bridge's own work (a kernel loaded on first use, a slow
            self.proto.held_back(done)      # reader): no truck could be heard meanwhile

    def _carry_out(self, actions: list) -> None:
        log = self.get_logger()
        for a in actions:
            if isinstance(a, bs.SendSurface):
                self._send_surface(a)
            elif isinstance(a, bs.Outputs):
                self.out.publish(a)
            elif isinstance(a, bs.Rejection):
                if a.total <= 20 or a.total % 1000 == 0:
                    log.warning(f'rejected a message on {m.AXLES_BLOCK}: {a.reason}: '
                                f'{a.detail} ({a.total} so far)')
                if a.total <= 20:
                    self._publish_status()
            elif isinstance(a, bs.Dropped):
                log.warning(a.text)
                self._publish_status()
            elif isinstance(a, bs.Waiting):
                log.info(f'truck {a.vehicle!r} sent no {a.what} for step {a.step} for '
                         f'{a.silent_s:.1f} s but its node is alive: waiting')
            elif isinstance(a, bs.Registered):
                self._registered(a)
            elif isinstance(a, bs.StateChanged):
                self._state_changed(a)

    def _registered(self, a: bs.Registered) -> None:
        trucks, ref = ', '.join(a.vehicles), a.expected
        slots = any(SLOT_NAME.fullmatch(v) for v in a.vehicles)    # loads change with the vehicle
        if not slots and np.any(np.abs(a.loads - ref) > 1e-6 * np.abs(ref)):
            self.get_logger().warning(
                f'trucks {trucks} registered static axle loads {a.loads.tolist()} N, the '
                f'configuration has {ref.tolist()} N (the monitor uses the configuration)')
        self.get_logger().info(f'registered {trucks}')

    def _state_changed(self, a: bs.StateChanged) -> None:
        log = self.get_logger()
        if a.state == bs.RUNNING:
            if not self._readers_ready():
                s = self.settings
                log.warning(f'starting without the {s["wait_for_subscribers"]} /vbi/steps, '
                            f'{s["wait_for_midspan"] + s["wait_for_step_recorders"]} '
                            '/vbi/midspan '
                            f'and {s["wait_for_recorders"]} /clock subscriber(s) waited for')
            log.info(f'all trucks registered: running {self.n_steps} steps')
        elif a.state == bs.FINISHED:
            self._finish_run()
            return
        elif a.state == bs.FAILED:
            log.error(a.reason)
            self.out.send_block()
            self.exit_code, self.done = 1, True
        self._publish_status()

    def _send_surface(self, a: bs.SendSurface) -> None:
        log = self.get_logger()
        m.publish(self.pub_surface_block, eb.encode_surface(a.k0, a.axles, a.surf), log)
        names = [self.ids[j] for j in a.axles]
        self.out.slope = (a.k0, names, a.surf[0, :, 3])
        if self.pub_surface.get_subscription_count():       # recorders: one per step
            key = a.axles.tobytes()
            lay = self._surface_layouts.get(key)
            if lay is None:
                lay = self._surface_layouts[key] = m.JointStateLayout(names)
            for j, s in enumerate(a.surf):
                m.publish(self.pub_surface, lay.encode(a.k0 + j, self.dt, s[:, 0], s[:, 1],
                                                       s[:, 2]), log)

    def _finish_run(self) -> None:
        st = self.stats()
        self.get_logger().info(
            f'finished {self.proto.b} steps ({self.proto.b * self.dt:.3f} s simulated) in '
            f'{st["wall_s"]:.3f} s wall: {st["realtime_factor"]:.2f} x real time; '
            f'round trip median {st["round_trip_ms"]["median"]:.3f} ms, '
            f'p99 {st["round_trip_ms"]["p99"]:.3f} ms')
        self._publish_status()
        # samples not yet acknowledged by a lagging reader (the monitor, a recorder) die with us
        self.pub_surface_block.wait_for_all_acked(timeout=duration(5.0))
        if not m.wait_for_acks((self.pub_steps, self.pub_mid, self.pub_clock, self.pub_diag,
                                self.pub_status, *self._contact_pub()),
                               self.settings['ack_timeout']):
            self.get_logger().warning('exiting with samples not acknowledged by a reader '
                                      f'after ack_timeout = {self.settings["ack_timeout"]:g} s')
        self.write_result(self.stats())
        if self.control.holds():
            self.get_logger().info(f'run {self.proto.run} over: holding for vbi/reset')
        elif self.settings['exit_when_done']:
            self.done = True

    # --- reporting ---
    def status_extra(self) -> dict:
        """Return more keys of ``/vbi/bridge/status`` (subclasses)."""
        return {}

    def progress_text(self) -> str:
        """Return the state and step, for the heartbeat file."""
        return f'run {self.proto.run} {self.proto.state} step {self.proto.b} of {self.n_steps}'

    def stats(self) -> dict:
        """Run statistics (the bridge's result file)."""
        return {'node': self.get_fully_qualified_name(), 'mode': self.settings['mode'],
                'rate': self.settings['rate'] if self.realtime else None,
                **self.proto.summary(time.perf_counter()),
                'trucks': list(self.names), 'axles': len(self.ids)}

    def _publish_status(self) -> None:
        """Publish the run's state on /vbi/bridge/status and, for people, on /diagnostics."""
        p = self.proto
        values = p.status()
        values['paused'] = 'true' if p.paused else 'false'
        values.update(self.control.status_values())
        values.update(self.status_extra())
        rej, dropped = sum(p.rejected.values()), [self.names[v] for v in p.dropped]
        level, text = p.status_line()
        level = m.LEVELS[level]
        name = f'{self.status_name()}: coupling'
        self.pub_status.publish(m.diagnostic(name, m.BRIDGE_ID, level, text, values))
        values.update({
            'mode': self.settings['mode'], 'sim_time_s': p.b * self.dt,
            'active_trucks': ','.join(n for v, n in enumerate(self.names) if p.active[v]),
            'dropped_trucks': ','.join(dropped), 'rejected_total': rej})
        if p.state == bs.FINISHED:
            st = self.stats()
            values['wall_s'], values['realtime_factor'] = st['wall_s'], st['realtime_factor']
        status = m.diagnostic(name, m.BRIDGE_ID, level, text, values)
        self.pub_diag.publish(m.diagnostic_array(m.step_stamp(p.b, self.dt), [status]))

    def finish(self, interrupted: bool) -> None:
        """Write the result file when the run stopped early (interrupted or failed)."""
        if interrupted or self.proto.failure:
            if self.context.ok():        # (stopped by a signal: the context is shut down)
                try:
                    self.out.send_block()   # the steps taken reach the monitor
                except Exception as exc:  # noqa: BLE001 - still write the result
                    self.get_logger().error(f'sending the last steps: {exc}')
            self.write_result(self.stats())


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``bridge_node`` / ``python -m vbi_twin.nodes.bridge_node``."""
    from vbi_twin.nodes.bridge_lifecycle import ManagedBridge   # (managed: true or not)
    return run(ManagedBridge, 'bridge_node', args)


if __name__ == '__main__':
    sys.exit(main())
