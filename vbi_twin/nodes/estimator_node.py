r"""
Estimator node: the chosen parameters updated from the measurements after every crossing.

::

    measurements (a CSV file, or a measurement topic)  \\
    /vbi/crossings (the monitor, a finished crossing)   -> worker process: estimate(...)
                                                        -> /vbi/estimate (JSON, latched)
                                                           /vbi/estimate/status (typed, latched)
                                                           /diagnostics (WARN: out of band)

The measurements come from ``measurements_file`` (CSV ``t_s,<sensor names>`` on the vehicles'
clock: the file is read at start and each crossing takes the rows of its window; with
``replay`` its rows are published on ``/vbi/measurements`` as ``/clock`` reaches their time,
for the recording and the viewer) or from
``measurements_topic`` (sensor_msgs/JointState: ``name`` sensor names, ``position`` values,
stamp the time on the vehicles' clock; samples are kept until their crossing is done).  After
each complete crossing on ``/vbi/crossings`` the node builds the crossing alone (the twin's
bridge and sensors with the crossing's vehicles: the configured ones, or with
``traffic_file`` the feed's records of those names) and hands it, with the measurements of
its window, to a worker process that runs :func:`vbi_twin.core.updating.estimate`, started from
the last estimate (the window: from the crossing's first vehicle entering the corridor,
or the end of the crossing before if later, to its end); the node keeps spinning meanwhile,
and the crossings that finish while an update runs wait in a queue.  Each update is
published on ``/vbi/estimate`` (std_msgs/String: the parameters with std, reference and band,
the estimator's JSON, the whole history) and
``/vbi/estimate/status`` (diagnostic_msgs/DiagnosticStatus: ``<param>``, ``<param>/std``,
``<param>/lo``, ``<param>/hi``); both transient local.  The first ``reference_updates``
estimates set each parameter's reference; a later one outside ``reference x (1 -/+ band)`` is an
alarm: WARN on ``/diagnostics`` and on the status (ROS-free logic:
:mod:`vbi_twin.protocol.estimator_track`).

The node ends once the bridge has reported the end of the run, the monitor has left the graph
(its last crossing is in) and every queued update is done, or ``end_timeout`` wall s after the
end of the run.  Its ``result_file`` holds the history and the alarms.
"""

from __future__ import annotations

import json
import math
import sys
import time
from typing import Any, Dict, List, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from vbi_twin import topics as tp
from vbi_twin.qos import RESULTS_QOS
from vbi_twin.core.errors import ConfigError
from vbi_twin.nodes import messages as m
from vbi_twin.nodes import node_settings
from vbi_twin.nodes.estimator_queue import UpdateQueue
from vbi_twin.nodes.runtime import run, TwinNode
from vbi_twin.protocol import estimator_track as et
from vbi_twin.protocol.result_file import finite

#: Wall s between looks at the worker and at the end of the run.
POLL_PERIOD = 0.1
#: The measurement topic and /clock are read best effort (a reading never holds the bridge or a
#: data logger back, and a best-effort logger matches), keeping this many samples.
BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
_MONITOR = 'vbi_monitor'
#: Wall s the node keeps taking crossings after the monitor has left the graph.
_GONE_GRACE_S = 2.0


class EstimatorNode(TwinNode):
    """Updates parameters after every crossing (see the module docstring)."""

    SETTINGS = node_settings.ESTIMATOR

    def __init__(self) -> None:
        super().__init__('vbi_estimator')
        s = self.settings
        self.params = tuple(p for p in s['params'] if p)
        if not self.params:
            raise ConfigError('params', s['params'], 'at least one configuration key')
        if bool(s['measurements_file']) == bool(s['measurements_topic']):
            raise ConfigError('measurements_file', s['measurements_file'],
                              'a CSV file, or a measurements_topic (one of the two)')
        self.track = et.ParameterTrack(self.params, s['band'], s['reference_updates'])
        self.base = self.cfg
        self._check_params()
        sv = self.cfg.solver
        self.K = s['block_steps'] or (sv.block_steps if sv.coupling == 'block' else 1)
        if s['traffic_file']:
            self.vehicles = et.feed_vehicles(s['traffic_file'], s['traffic_format'], self.cfg,
                                             s['traffic_start_gap'],
                                             s['traffic_vehicle_model'])
        else:
            self.vehicles = {v.name: v for v in self.cfg.vehicles}
        self.file_meas = None
        self.buffer: Optional[et.MeasurementBuffer] = None
        self.pub_replay, self.replayed = None, 0
        if s['measurements_file']:
            from vbi_twin.io.measurements import read_measurements
            self.file_meas = read_measurements(s['measurements_file'], self.cfg.sensors)
            if s['replay']:
                self.pub_replay = self.create_publisher(JointState, tp.MEASUREMENTS,
                                                        m.STEP_QOS)
                self.create_subscription(Clock, m.CLOCK, self._on_clock, BEST_EFFORT)
        else:
            self.buffer = et.MeasurementBuffer()
            self.create_subscription(JointState, s['measurements_topic'], self._on_sample,
                                     BEST_EFFORT)
        options: Dict[str, Any] = {'max_iterations': s['max_iterations'],
                                   'workers': s['workers']}
        if s['noise_std'] > 0:
            options['noise_std'] = s['noise_std']
        self.updates = UpdateQueue(self.base, self.vehicles, self.K, self.params, options,
                                   self._measurements, s['worker_nice'], self.get_logger())
        self.run_over = False
        self.t_over = math.nan
        self.monitor_seen = False
        self.t_gone: Optional[float] = None
        self.pub_estimate = self.create_publisher(String, tp.ESTIMATE, m.LATCHED_QOS)
        self.pub_status = self.create_publisher(DiagnosticStatus, tp.ESTIMATE_STATUS,
                                                m.LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, m.DIAGNOSTICS, m.DIAG_QOS)
        # The monitor's results QoS: keep-last 1 would lose a crossing that finishes before
        # the previous one was taken (lockstep runs far faster than real time).
        self.create_subscription(String, m.CROSSINGS, self._on_crossing,
                                 m.rclpy_qos(RESULTS_QOS))
        self.create_subscription(DiagnosticStatus, m.BRIDGE_STATUS, self._on_bridge_status,
                                 m.LATCHED_QOS)
        self.create_timer(POLL_PERIOD, self._poll)
        self.updates.start_pool()
        src = s['measurements_file'] or s['measurements_topic']
        self.get_logger().info(f'estimating {", ".join(self.params)} after every crossing '
                               f'from {src} (band +-{100 * s["band"]:g} %)')

    def _check_params(self) -> None:
        """Refuse a parameter that is not a numeric key of the configuration (exit code 2)."""
        et.check_params(self.cfg, self.params, 'params')

    # --- in ------------------------------------------------------------------------------------
    def _on_sample(self, msg: JointState) -> None:
        if self.buffer is not None:
            self.buffer.add(m.stamp_seconds(msg.header.stamp), list(msg.name),
                            list(msg.position))

    def _on_clock(self, msg: Clock) -> None:
        """Publish the file's rows up to the run's time (the replay on the vehicles' clock)."""
        meas, t = self.file_meas, m.stamp_seconds(msg.clock)
        end = int(np.searchsorted(meas.t, t + 1e-9, side='right'))
        names = list(meas.values)
        if not names:
            return
        cols = np.column_stack([meas.values[n] for n in names])
        for i in range(self.replayed, end):
            ok = np.isfinite(cols[i])
            ns = int(round(float(meas.t[i]) * 1e9))
            stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            m.publish(self.pub_replay, m.joint_state(
                stamp, [n for n, k in zip(names, ok) if k], cols[i][ok]), self.get_logger())
        self.replayed = max(self.replayed, end)

    def _on_bridge_status(self, msg: DiagnosticStatus) -> None:
        if m.status_values(msg).get('state') in tp.RUN_STATES[2:] and not self.run_over:
            self.run_over, self.t_over = True, time.monotonic()

    def _on_crossing(self, msg: String) -> None:
        self.updates.offer(msg.data, m.CROSSINGS)

    def _measurements(self) -> Any:
        """Return the measurements so far: the file's, or those taken from the topic."""
        if self.file_meas is not None:
            return self.file_meas
        return self.buffer.measurements(self.settings['measurements_topic'])

    # --- the updates ---------------------------------------------------------------------------
    def _poll(self) -> None:
        done = self.updates.finished()
        if done is not None:
            self._updated(*done)
        self.updates.next()
        self._maybe_end()

    def _updated(self, job: et.UpdateJob, res: Dict[str, Any]) -> None:
        log = self.get_logger()
        if 'error' in res:
            log.error(f'update from crossing {job.crossing} failed: {res["error"]}')
            return
        up = self.track.add(job.crossing, job.t_s, res['values'], res['std'], res['wall_s'])
        self.updates.latest = dict(up.values)
        doc = self.track.document(up, res.get('estimate'))
        self.pub_estimate.publish(String(data=json.dumps(finite(doc))))
        values, message, texts = self.track.report(up)
        warn = bool(up.out_of_band)
        level = DiagnosticStatus.WARN if warn else DiagnosticStatus.OK
        name = f'{self.status_name()}: estimate'
        self.pub_status.publish(m.diagnostic(name, tp.ESTIMATOR_ID, level, message, values))
        self.pub_diag.publish(m.diagnostic_array(
            m.step_stamp(int(round(job.t_s / self.cfg.solver.dt)), self.cfg.solver.dt),
            [m.diagnostic(name, tp.ESTIMATOR_ID, level, message, values)]))
        for t in texts:
            log.warning(f'crossing {up.crossing}: {t}')
        log.info(f'crossing {up.crossing} ({res["wall_s"]:.1f} s): {message if not warn else ""}'
                 .rstrip(': '))
        if self.buffer is not None:
            self.buffer.drop_before(job.t_s - 60.0)

    # --- end -----------------------------------------------------------------------------------
    def _maybe_end(self) -> None:
        nodes = self.peer_names()
        if _MONITOR in nodes:
            self.monitor_seen = True
        if not self.run_over:
            return
        now = time.monotonic()
        if self.monitor_seen and _MONITOR not in nodes:
            # the monitor's last crossing can still be on its way when the monitor has left
            self.t_gone = now if self.t_gone is None else self.t_gone
        idle = self.updates.idle
        monitor_gone = self.t_gone is not None and now - self.t_gone > _GONE_GRACE_S
        late = now - self.t_over > self.settings['end_timeout']
        if (monitor_gone and idle) or late:
            if late and not idle:
                self.get_logger().warning(f'exiting {self.settings["end_timeout"]:g} s after '
                                          f'the end of the run with '
                                          f'{len(self.updates.queue)} updates queued')
            self._close()
            m.wait_for_acks([p for p in (self.pub_estimate, self.pub_status, self.pub_replay)
                             if p is not None and p.get_subscription_count()], 5.0)
            self.done = True

    def _close(self) -> None:
        self.updates.close()
        self.write_result(self.result())

    def result(self) -> Dict[str, Any]:
        """Return the result file: updates, last estimate, alarms, crossings skipped."""
        tr = self.track
        last = tr.history[-1] if tr.history else None
        return {'params': list(self.params), 'band': tr.band, 'reference': tr.reference,
                'updates': len(tr.history),
                'last': tr.entry(last) if last is not None else None,
                'history': tr.document(last)['history'] if last is not None else [],
                'alarms': tr.alarms, 'skipped': self.updates.skipped,
                'rejected': self.updates.rejected, 'queued': self.updates.queued}

    def progress_text(self) -> str:
        """Return the updates done, for the heartbeat file."""
        up = self.updates
        return (f'{len(self.track.history)} updates, {len(up.queue)} queued'
                + (', updating' if up.current is not None else ''))

    def finish(self, interrupted: bool) -> None:
        """Write the result when the node was stopped before the end."""
        if interrupted:
            self._close()


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``estimator_node`` / ``python -m vbi_twin.nodes.estimator_node``."""
    return run(EstimatorNode, 'estimator_node', args)


if __name__ == '__main__':
    sys.exit(main())
