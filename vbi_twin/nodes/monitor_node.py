"""
Monitor node: the running and per-crossing impact factor 1+IM, lift-off and faults.

It reads, in blocks of consecutive steps from the bridge (``/vbi/steps``,
:mod:`vbi_twin.nodes.step_block`), the deck midspan response with the axle positions and
contact forces that produced it, and the bridge's run status (``/vbi/bridge/status``: drops and
the end of the run).  What it does with them is
:class:`vbi_twin.protocol.monitor_side.MonitorSide`'s (crossings from
:mod:`vbi_twin.core.crossings_observed`, the quasi-static reference of the same deck model
under the static axle loads); this node wires topics, timers and files to it.

- Running 1+IM = max |dynamic| / max |quasi-static| since the start of the current crossing,
  on ``/vbi/impact_factor`` every ``publish_period`` (sim s).
- Each finished crossing: its 1+IM on ``/vbi/impact_factor/crossing``, its JSON object on
  ``/vbi/crossings``, the same typed on ``/vbi/crossings/status`` (a DiagnosticStatus, one
  KeyValue per CSV column; all three transient local, keep last 1000: a late subscriber gets
  the crossings so far) and, with ``crossings_csv``, a CSV row (the columns of
  ``vbi-twin traffic``), written as it ends.
- ``/diagnostics`` (for people and tools): WARN when a crossing's 1+IM exceeds
  ``impact_limit`` (default 1.33, the AASHTO allowance), on wheel lift-off, when a crossing is
  incomplete, with the rejection counters and dropped trucks.
- At the end of the run the monitor writes ``result_file``: the same keys as
  ``vbi-twin crossing --json`` for the whole run, plus the crossings and the faults.

With ``traffic`` the vehicles are slots of a traffic stream: the static loads of the slot axles
come on ``/vbi/traffic/loads`` and the name of the vehicle in each slot from the truck nodes'
``/vbi/traffic/vehicles`` announcements.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String

from vbi_twin import topics as tp
from vbi_twin.qos import RESULTS_QOS
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import build_model
from vbi_twin.nodes import messages as m
from vbi_twin.nodes import monitor_inputs as mi
from vbi_twin.nodes import node_settings
from vbi_twin.nodes.runtime import run, TwinNode
from vbi_twin.protocol import monitor_report as mr
from vbi_twin.protocol import run_reset as rr
from vbi_twin.protocol.monitor_side import MonitorSide

HARDWARE_ID = m.MONITOR_ID
#: Queued messages that trigger a drain (besides the 10 ms timer).
QUEUE = 256
#: Wall s the finished monitor waits for its readers (a recorder) to acknowledge its results.
RESULTS_ACK_TIMEOUT = 10.0


class MonitorNode(TwinNode):
    """Impact factor, lift-off and fault monitor of the twin."""

    SETTINGS = node_settings.MONITOR

    def __init__(self) -> None:
        super().__init__('vbi_monitor')
        s = self.settings
        model = build_model(self.cfg)
        self.warm_up(model)
        self.dt = model.dt
        self.index = m.AxleIndex(model.fleet)
        self.ids = self.index.ids
        self.state = self._side(self.cfg, model)
        self.base_cfg, self.runs, self.gate = self.cfg, rr.RunFollower(), rr.StepsGate()
        self.traffic_gate = rr.TrafficGate()    # the traffic announcements of each run
        self.run_results: List[Dict[str, Any]] = []     # of the runs over, in order
        self._resetting = False
        self.run_id = 1                        # the run of self.state
        self.q_steps: List[Float64MultiArray] = []     # queued by the callback, for the drain

        self.pub_if = self.create_publisher(Float64, m.IMPACT, m.SLOW_QOS)
        results = m.rclpy_qos(RESULTS_QOS)
        self.pub_if_crossing = self.create_publisher(Float64, m.IMPACT_CROSSING, results)
        self.pub_crossings = self.create_publisher(String, m.CROSSINGS, results)
        self.pub_crossing_status = self.create_publisher(DiagnosticStatus, tp.CROSSING_STATUS,
                                                         results)
        self.pub_diag = self.create_publisher(DiagnosticArray, m.DIAGNOSTICS, m.DIAG_QOS)
        self.crossings_csv = None
        if s['crossings_csv']:
            from vbi_twin.io.traffic import CrossingCsv
            self.crossings_csv = CrossingCsv(s['crossings_csv'], mr.LIVE_CROSSING_COLUMNS)
        if self.state.traffic:
            self.create_subscription(String, m.TRAFFIC_VEHICLES, self._on_admission,
                                     m.STEP_QOS)
            self.create_subscription(JointState, m.TRAFFIC_LOADS, self._on_plan, m.STEP_QOS,
                                     raw=True)
        self.reader = m.JointStateReader()
        self.create_subscription(Float64MultiArray, m.STEPS, self._on_steps, m.STEP_QOS)
        self.create_subscription(DiagnosticStatus, m.BRIDGE_STATUS, self._on_status,
                                 m.LATCHED_QOS)
        self.create_timer(0.1, self._poll)
        self.create_timer(0.01, self._drain)
        self.create_timer(s['diagnostics_period'], self._periodic_diagnostics)
        self.get_logger().info(f'monitoring {len(self.index.names)} trucks, 1+IM limit '
                               f'{self.state.limit:g}')

    def _side(self, cfg: Any, model: Any) -> MonitorSide:
        s = self.settings
        return MonitorSide(cfg, model, self.ids, self.index.names, s['impact_limit'],
                           traffic=bool(s['traffic']),
                           every=max(1, int(round(s['publish_period'] / model.dt))),
                           history=bool(s['history_dir']), finish_grace=s['finish_grace'])

    def _new_run(self, values: Dict[str, str]) -> None:
        """Close the run followed (kept in ``runs``); follow the bridge's new one."""
        log = self.get_logger()
        if not self.state.finished:         # (reset part way: what it has, incomplete)
            self._resetting = True
            self.state.process(time.monotonic(), force=True)
            self.state.finalize()
            self._dispatch()
            self._resetting = False
        try:
            cfg, model = rr.run_model(self.base_cfg, values)
        except ConfigError as exc:
            log.error(f'run {self.runs.run}: {exc}: monitoring it with the previous one')
            cfg, model = self.cfg, build_model(self.cfg)
        self.cfg, self.state, self.run_id = cfg, self._side(cfg, model), self.runs.run
        self.dt = self.state.dt
        log.info(f'run {self.runs.run}: a new crossing list')
        mi.new_run(self.state, self.gate, self.traffic_gate, self.run_id, self.index)

    @property
    def finished(self) -> bool:
        """Tell whether the run has ended: the result is final."""
        return self.state.finished

    @property
    def rejected(self) -> Dict[str, int]:
        """Messages rejected, by reason."""
        return self.state.rejected

    # --- incoming ------------------------------------------------------------------------------
    def _on_steps(self, msg: Float64MultiArray) -> None:
        self.q_steps.append(msg)
        if len(self.q_steps) >= QUEUE:
            self._drain()

    def _drain(self) -> None:
        """Take the queued step blocks and process the steps now complete."""
        if not self.q_steps:
            return
        queued, self.q_steps = self.q_steps, []
        mi.take_steps(self.state, self.gate, queued, len(self.ids))
        self.state.process(time.monotonic())
        self._dispatch()

    def _on_status(self, msg: DiagnosticStatus) -> None:
        """Take the bridge's run status (drops, the end of the run)."""
        self._drain()
        values = m.status_values(msg)
        verdict = self.runs.see(values)
        if verdict == rr.STALE:
            return
        if verdict == rr.NEW:
            self._new_run(values)
        self.state.on_bridge_status(values, msg.message, time.monotonic())
        self.state.process(time.monotonic())
        self._dispatch()

    def _on_admission(self, msg: String) -> None:
        """Remember the name of a vehicle that takes a slot, from its step on (traffic)."""
        mi.take_admission(self.state, self.traffic_gate, self.run_id, msg.data)
        self._dispatch()

    def _on_plan(self, raw: bytes) -> None:
        """Take the static axle loads of the slots (traffic), announced when they change."""
        mi.take_loads(self.state, self.traffic_gate, self.reader.decode, self.index, self.dt,
                      raw)
        self._dispatch()

    # --- outgoing ------------------------------------------------------------------------------
    def _dispatch(self) -> None:
        """Send what the monitor's state has to say."""
        out, self.state.outbox = self.state.outbox, []
        log = self.get_logger()
        diag = False
        for item in out:
            kind = item[0]
            if kind == 'impact':
                self._send(self.pub_if, Float64(data=float(item[2])))
            elif kind == 'crossing':
                res = item[1]
                self._send(self.pub_if_crossing, Float64(data=float(res.impact_factor)))
                self._send(self.pub_crossings, String(data=json.dumps(res.entry())))
                self._send(self.pub_crossing_status, m.crossing_status(res))
                if self.crossings_csv is not None:
                    self.crossings_csv.write(mr.live_crossing_row(res, self.run_id))
                # rclpy fixes the severity of each call site: one site per severity
                if res.exceeds_limit or not res.complete:
                    log.warning(mr.crossing_text(res))
                else:
                    log.info(mr.crossing_text(res))
            elif kind == 'log' and item[1] == 'warning':
                log.warning(item[2])
            elif kind == 'log':
                log.info(item[2])
            elif kind == 'diagnostics':
                diag = True
            elif kind == 'finished':
                self._finished()
                diag = False
        if diag:
            self._publish_diagnostics()

    def _send(self, pub: Any, msg: Any) -> None:
        if self.context.ok():            # (once stopped, what is still processed is only kept)
            pub.publish(msg)

    def _write_history(self) -> None:
        run, hist = self.run_id, self.settings['history_dir']
        mr.write_history(f'{hist}/run{run}' if hist and run > 1 else hist, self.ids,
                         self.state.history)

    def _finished(self) -> None:
        run = self.run_id
        self._write_history()
        self.run_results.append({**self.state.result(), 'run': run})
        self.write_result(self.result())
        self._publish_diagnostics()
        held = self._resetting or rr.held(self.state.bridge_values)
        if self.crossings_csv is not None and not held:
            self.crossings_csv.close()
        if self.context.ok():
            # the results a recorder holds (/diagnostics is for people: not waited for)
            m.wait_for_acks([p for p in (self.pub_crossings, self.pub_if_crossing, self.pub_if,
                                         self.pub_crossing_status)
                             if p.get_subscription_count()], RESULTS_ACK_TIMEOUT)
        if held:
            self.get_logger().info(f'run {run} over: waiting for the next')
            return
        self.gate.drop_pending()            # (no next run: what was kept for one is stale)
        self.traffic_gate.drop_pending()
        if self.settings['exit_when_done']:
            self.done = True

    def _poll(self) -> None:
        self.state.poll(time.monotonic())
        self._dispatch()

    def _periodic_diagnostics(self) -> None:
        if not self.state.finished:      # once finished, the last status has gone out
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        level, message, values = self.state.diagnostics()
        status = m.diagnostic(f'{self.status_name()}: impact factor', HARDWARE_ID, m.LEVELS[level],
                              message, values)
        stamp = m.step_stamp(self.state.steps, self.dt)
        self._send(self.pub_diag, m.diagnostic_array(stamp, [status]))

    # --- results -------------------------------------------------------------------------------
    def progress_text(self) -> str:
        """Return the steps processed, for the heartbeat file."""
        return f'{"finished" if self.state.finished else "running"} step {self.state.steps}'

    def result(self) -> Dict[str, Any]:
        """
        Return the result file's content: summary, crossings, faults of the last run.

        ``run``: its id; ``runs``: the result of every run over, in order (with ``run``).
        """
        last = self.run_results[-1] if self.run_results and self.state.finished else \
            {**self.state.result(), 'run': self.run_id}
        done = [r for r in self.run_results if r['run'] != last['run']]
        return {**last, 'runs': done + [last], 'stale_steps_blocks': self.gate.stale,
                'stale_traffic_messages': self.traffic_gate.stale}

    def finish(self, interrupted: bool) -> None:
        """Write what the monitor has when the run stopped early (interrupted)."""
        if not self.state.finished:
            try:
                self._drain()
            except Exception as exc:  # noqa: BLE001 - still write what there is
                self.get_logger().error(f'while taking the last messages: {exc}')
            self._write_history()
            self.write_result(self.result())
        if self.crossings_csv is not None:
            self.crossings_csv.close()


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``monitor_node`` / ``python -m vbi_twin.nodes.monitor_node``."""
    return run(MonitorNode, 'monitor_node', args)


if __name__ == '__main__':
    sys.exit(main())
