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
:mod:`vbi_twin.nodes.estimator_track`).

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
from vbi_twin.core.traffic import DEFAULT_VEHICLE_MODEL, VEHICLE_MODELS
from vbi_twin.nodes import estimator_track as et
from vbi_twin.nodes import messages as m
from vbi_twin.nodes.params import choice, flag, integer, names, number, Setting, text
from vbi_twin.nodes.runtime import run, TwinNode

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

    SETTINGS = (
        Setting('params', [''], 'configuration keys to estimate (e.g. soil1.winkler '
                'deck.modulus)', names),
        Setting('measurements_file', '', 'CSV file t_s,<sensor names> on the vehicles\' clock '
                '(empty: measurements_topic)', text),
        Setting('measurements_topic', '', 'topic of the measurements (sensor_msgs/JointState; '
                'empty: measurements_file)', text),
        Setting('traffic_file', '', 'the traffic feed of the run (its vehicles by name; '
                'empty: the configured vehicles)', text),
        Setting('traffic_format', 'auto', 'format of traffic_file', text),
        Setting('traffic_vehicle_model', DEFAULT_VEHICLE_MODEL, 'the truck node\'s '
                'traffic_vehicle_model (its vehicles as sprung masses or rigid bodies)',
                choice(*VEHICLE_MODELS)),
        Setting('traffic_start_gap', 5.0, 'the truck node\'s traffic_start_gap (m)',
                number(0.0, 1000.0)),
        Setting('band', 0.3, 'half-width of each parameter\'s band, a fraction of its '
                'reference (0.3: +-30 %)', number(0.0, 10.0, lo_open=True)),
        Setting('reference_updates', 1, 'first updates whose mean is the band\'s centre',
                integer(1, 1000)),
        Setting('noise_std', 0.0, 'measurement noise std for every sensor (SI; 0: the '
                'sensors\' noise or estimated from the residuals)', number(0.0)),
        Setting('max_iterations', 20, 'Levenberg-Marquardt iterations per update',
                integer(1, 1000)),
        Setting('workers', 1, 'processes of one update (the perturbed models)',
                integer(1, 64)),
        Setting('replay', True, 'with measurements_file: publish its rows on the '
                'measurement topic as /clock reaches their time (recorded and drawn next to '
                'the twin\'s sensors)', flag),
        Setting('worker_nice', 10, 'added to the CPU niceness of the worker process (0-19: '
                'the bridge and the trucks get the CPU first)', integer(0, 19)),
        Setting('block_steps', 0, 'steps per exchange of the live run (0: from '
                'solver.coupling and solver.block_steps)', integer(0, 100000)),
        Setting('end_timeout', 120.0, 'wall s after the end of the run after which the node '
                'exits with updates still queued', number(0.0)),
    )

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
        self.options: Dict[str, Any] = {'max_iterations': s['max_iterations'],
                                        'workers': s['workers']}
        if s['noise_std'] > 0:
            self.options['noise_std'] = s['noise_std']
        self.queue: List[Dict[str, Any]] = []
        self.prev_end = 0.0
        self.seen: set = set()
        self.skipped: List[Dict[str, Any]] = []
        self.rejected = 0
        self.current: Optional[Any] = None          # (future, job)
        self.latest: Dict[str, float] = {}
        self.pool = None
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
        self._start_pool()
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
        try:
            entry = json.loads(msg.data)
            key = int(entry['index'])
            if not math.isfinite(float(entry['end_s'])) or not isinstance(
                    entry['vehicles'], list):
                raise ValueError(f'end_s {entry["end_s"]!r}, vehicles {entry["vehicles"]!r}')
        except (ValueError, KeyError, TypeError) as exc:
            # not one of the monitor's crossings (a foreign or malformed message): counted,
            # and its index stays free for the monitor's crossing of that number
            self.rejected += 1
            self.get_logger().warning(f'a crossing on {m.CROSSINGS} that does not read '
                                      f'(index, end_s, vehicles): {exc}')
            return
        if key in self.seen:
            return
        self.seen.add(key)
        if not entry.get('complete', True):
            self._skip(entry, 'incomplete crossing')
            return
        self.queue.append(entry)
        self._next()

    # --- the worker ----------------------------------------------------------------------------
    def _job(self, entry: Dict[str, Any]) -> Optional[et.UpdateJob]:
        cfg, shift = et.crossing_config(self.base, self.vehicles, entry, self.K)
        # from the vehicles' entry (their approach over slab 1 comes before the deck window),
        # but not before the previous crossing's end
        start, end = max(shift, self.prev_end), float(entry['end_s'])
        self.prev_end = max(self.prev_end, end)
        if self.file_meas is not None:
            meas = et.window(self.file_meas, start, end, shift)
        else:
            meas = et.window(self.buffer.measurements(self.settings['measurements_topic']),
                             start, end, shift)
        if meas.t.size < 2:
            self._skip(entry, f'{meas.t.size} measurement samples in its window')
            return None
        # the first update searches around the configured values, the next ones start from
        # the last estimate (a parameter that drifts moves little between two crossings)
        options = dict(self.options, scan=not self.latest)
        return et.UpdateJob(int(entry['index']), end, et.start_values(cfg, self.latest), meas,
                            self.params, options)

    def _next(self) -> None:
        """Start the next queued update if the worker is free."""
        while self.current is None and self.queue:
            entry = self.queue.pop(0)
            try:
                job = self._job(entry)
            except ConfigError as exc:
                self._skip(entry, str(exc))
                continue
            if job is None:
                continue
            self._start_pool()
            self.current = (self.pool.submit(et.run_update, job), job)
            self.get_logger().info(f'updating from crossing {job.crossing} '
                                   f'({job.measurements.t.size} samples)')

    def _start_pool(self) -> None:
        """Start the worker process (it imports the estimator before the first crossing)."""
        if self.pool is None:
            import concurrent.futures as cf
            import multiprocessing as mp
            self.pool = cf.ProcessPoolExecutor(
                max_workers=1, mp_context=mp.get_context('spawn'),
                initializer=et.lower_priority, initargs=(self.settings['worker_nice'],))
            self.pool.submit(et.warm_worker)

    def _skip(self, entry: Dict[str, Any], why: str) -> None:
        self.skipped.append({'crossing': entry.get('index'), 'reason': why})
        self.get_logger().warning(f'crossing {entry.get("index")} not used: {why}')

    def _poll(self) -> None:
        if self.current is not None and self.current[0].done():
            fut, job = self.current
            self.current = None
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - a dead worker: the next one starts anew
                res = {'error': f'the worker failed: {exc}'}
                self.pool = None
            self._updated(job, res)
        self._next()
        self._maybe_end()

    def _updated(self, job: et.UpdateJob, res: Dict[str, Any]) -> None:
        log = self.get_logger()
        if 'error' in res:
            self.skipped.append({'crossing': job.crossing, 'reason': res['error']})
            log.error(f'update from crossing {job.crossing} failed: {res["error"]}')
            return
        up = self.track.add(job.crossing, job.t_s, res['values'], res['std'], res['wall_s'])
        self.latest = dict(up.values)
        doc = self.track.document(up, res.get('estimate'))
        self.pub_estimate.publish(String(data=json.dumps(_finite(doc))))
        values: Dict[str, object] = {'crossing': up.crossing, 'updates': len(self.track.history)}
        for p in self.params:
            lo, hi = self.track.limits(p)
            values.update({p: up.values[p], f'{p}/std': up.std[p], f'{p}/lo': lo,
                           f'{p}/hi': hi})
        warn = bool(up.out_of_band)
        level = DiagnosticStatus.WARN if warn else DiagnosticStatus.OK
        texts = [a['text'] for a in self.track.alarms if a['crossing'] == up.crossing]
        message = '; '.join(texts) if warn else (
            ', '.join(f'{p} = {up.values[p]:.4g} +- {up.std[p]:.2g}' for p in self.params))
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
        idle = self.current is None and not self.queue
        monitor_gone = self.t_gone is not None and now - self.t_gone > _GONE_GRACE_S
        late = now - self.t_over > self.settings['end_timeout']
        if (monitor_gone and idle) or late:
            if late and not idle:
                self.get_logger().warning(f'exiting {self.settings["end_timeout"]:g} s after '
                                          f'the end of the run with {len(self.queue)} '
                                          'updates queued')
            self._close()
            m.wait_for_acks([p for p in (self.pub_estimate, self.pub_status, self.pub_replay)
                             if p is not None and p.get_subscription_count()], 5.0)
            self.done = True

    def _close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = None
        self.write_result(self.result())

    def result(self) -> Dict[str, Any]:
        """Return the result file: updates, last estimate, alarms, crossings skipped."""
        tr = self.track
        last = tr.history[-1] if tr.history else None
        return {'params': list(self.params), 'band': tr.band, 'reference': tr.reference,
                'updates': len(tr.history),
                'last': tr.entry(last) if last is not None else None,
                'history': tr.document(last)['history'] if last is not None else [],
                'alarms': tr.alarms, 'skipped': self.skipped, 'rejected': self.rejected,
                'queued': len(self.queue) + (self.current is not None)}

    def progress_text(self) -> str:
        """Return the updates done, for the heartbeat file."""
        return (f'{len(self.track.history)} updates, {len(self.queue)} queued'
                + (', updating' if self.current is not None else ''))

    def finish(self, interrupted: bool) -> None:
        """Write the result when the node was stopped before the end."""
        if interrupted:
            self._close()


def _finite(obj: Any) -> Any:
    """Return ``obj`` with NaN and inf as None (JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``estimator_node`` / ``python -m vbi_twin.nodes.estimator_node``."""
    return run(EstimatorNode, 'estimator_node', args)


if __name__ == '__main__':
    sys.exit(main())
