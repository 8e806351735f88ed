"""
Recorder node: the live twin's topics into an MCAP file and/or a rerun recording.

``mcap`` (a path) records the twin's topics from raw subscriptions, in rosbag2's layout
(:class:`vbi_twin.io.ros_record.TopicRecorder`), with the configuration stored for
``vbi-twin replay --resimulate``: the topics the twin's nodes publish are subscribed when the
node starts, with the QoS they are offered with (:func:`vbi_twin.io.ros_record.twin_topics`:
the fixed topics, the shapes, the vehicles' state topics of the configuration), so that the
bridge and the trucks, which wait for the recorder's readers, find them matched as soon as
their publishers exist; with ``wait_for_monitor`` (the launcher sets 1) ``/vbi/steps`` is read
only once the monitor's result topics are matched, so that the bridge, which waits for the
``/vbi/steps`` readers, starts only when the recording gets the monitor's results; other
topics on the graph (``/vbi/*``, ``/clock``, ``/diagnostics``) are found by discovery.  The
per-step outputs (``/vbi/axles``, ``/vbi/axles/next``, ``/vbi/surface``, ``/vbi/midspan``,
``/vbi/sensors``: published only while something reads them) are left out unless
``per_step`` is true: their values are in the block topics (``/vbi/axles/block``,
``/vbi/surface/block``, ``/vbi/sensors/block``) and ``/vbi/steps``, which every reader of
recordings expands into per-step series (:mod:`vbi_twin.io.mcap_rerun.blocks`).  ``rerun``
(``FILE.rrd``, ``connect[=URL]`` or ``serve[=PORT]``) logs the deflections, contact forces,
shapes, 1+IM, the virtual and measured sensors and the estimates to rerun
(:class:`vbi_twin.io.mcap_rerun.RerunTopicSink`).

The node ends by itself when the run is over (:mod:`vbi_twin.nodes.run_end`): the bridge has
reported ``finished`` or ``failed`` on ``/vbi/bridge/status`` (or, from a bridge that publishes
no status topic, on ``/diagnostics``), it has left the graph (or its steps are in the
recording, ``/vbi/steps`` up to the step it reported, and a second has passed), and the truck
nodes and the monitor have left; it then takes what is still queued in its subscriptions and
closes the recordings.
``end_timeout`` after the end of the run it closes them anyway.  ``result_file`` gets the
messages recorded per topic.  ``nice`` lowers the process's CPU priority once its readers
exist (the launcher sets 10): the recorder takes what the twin publishes as the cores allow,
and the lockstep exchange between the bridge and the trucks, which is what sets the pace, is
served first.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String

from vbi_twin.core.errors import ConfigError
from vbi_twin.io.ros_record import (
    DERIVED_TOPICS, drain_subscription, mcap_sink, PER_STEP_TOPICS, record_patterns, rerun_sink,
    twin_topics)
from vbi_twin.nodes import messages as m
from vbi_twin.nodes.params import flag, integer, number, Setting, text
from vbi_twin.nodes.run_end import COMPLETE, EndRule, RunEnd, status_step
from vbi_twin.nodes.runtime import run, TwinNode
from vbi_twin import topics as tp
from vbi_twin.topics import ESTIMATE, MEASUREMENTS, SENSORS_BLOCK, SLAB_CONTACT

#: Wall s between looks at the graph for topics that are not subscribed up front.
DISCOVER_PERIOD = 0.25
#: Wall s between judgements of the end of the run.
POLL_PERIOD = 0.05
#: The monitor's result topics (``wait_for_monitor``).
MONITOR_RESULTS = (m.IMPACT, m.IMPACT_CROSSING, m.CROSSINGS)


class RecorderNode(TwinNode):
    """Records the twin's topics until the run is over."""

    SETTINGS = (
        Setting('mcap', '', 'MCAP file to record every twin topic to (empty: none)', text),
        Setting('rerun', '', "rerun destination: 'FILE.rrd', 'connect[=URL]' or "
                "'serve[=PORT]' (empty: none)", text),
        Setting('per_step', False, 'record the per-step outputs /vbi/axles, /vbi/axles/next, '
                '/vbi/surface, /vbi/midspan and /vbi/sensors too (false: the block topics and '
                '/vbi/steps, which hold the same values; the nodes then publish no per-step '
                'messages)', flag),
        Setting('wait_for_monitor', 0, 'monitors whose results (/vbi/impact_factor, '
                '/vbi/impact_factor/crossing, /vbi/crossings) must reach the recording before '
                'it reads /vbi/steps, whose readers the bridge waits for before step 0',
                integer(0, 1000)),
        Setting('end_timeout', 30.0, 'wall s after the end of the run after which the '
                'recordings are closed whatever is still on the graph', number(0.0)),
        Setting('estimate_params', '', 'rerun: the parameters the estimator updates, '
                'space-separated (a view each; empty: none)', text),
        Setting('exit_when_done', True, 'exit once the recordings are closed', flag),
        Setting('nice', 0, 'added to the CPU niceness of the process (0-19: a lower priority, '
                'so that the bridge and the trucks get the CPU first; the reliable topics are '
                'flow-controlled, nothing is lost)', integer(0, 19)),
    )

    def __init__(self) -> None:
        super().__init__('vbi_recorder')
        s = self.settings
        if not (s['mcap'] or s['rerun']):
            raise ConfigError('mcap', '', "a path, or a 'rerun' destination (nothing to record)")
        self.end = RunEnd(EndRule(s['end_timeout']))
        self.verdict = ''
        self.t_sim = 0.0
        self.forwarded: Dict[str, int] = {}
        self.model = None
        self.viewer = None
        self._viewer_subs: List[Any] = []
        if s['rerun']:
            from vbi_twin.core.model import build_model
            self.model = build_model(self.cfg)
            self.viewer = rerun_sink(self, s['rerun'], s['estimate_params'].split())
            self._subscribe_viewer()
        self.recorder = None
        if s['mcap']:
            per_step = s['per_step']
            # the full names under the node's namespace: what the recording holds
            res = self.resolved
            topics = [(res(name), typ, m.rclpy_qos(qos)) for name, typ, qos in
                      twin_topics([v.name for v in self.cfg.vehicles], per_step)
                      if self._records(name)]
            self.recorder = mcap_sink(self, s['mcap'], DISCOVER_PERIOD, topics=topics,
                                      patterns=record_patterns(self.get_namespace()),
                                      exclude=tuple(res(t) for t in DERIVED_TOPICS + (
                                          () if per_step else PER_STEP_TOPICS)),
                                      defer=(res(m.STEPS),) if s['wait_for_monitor'] else ())
            self.recorder.watch(res(m.STEPS), self._on_steps_raw)
        self._own = [
            self.create_subscription(DiagnosticStatus, m.BRIDGE_STATUS, self._on_bridge_status,
                                     m.LATCHED_QOS)]
        if self.viewer is not None:     # the rerun event log
            self._own.append(self.create_subscription(DiagnosticArray, m.DIAGNOSTICS,
                                                      self._on_diagnostics, m.DIAG_QOS))
        self.create_timer(POLL_PERIOD, self._poll)
        what = [x for x in (s['mcap'], s['rerun'] and f'rerun {s["rerun"]}') if x]
        # (once its readers exist: the bridge and the trucks wait for them before step 0)
        if s['nice']:
            os.nice(s['nice'])
        self.get_logger().info(f'recording to {" and ".join(what)}')

    def _records(self, topic: str) -> bool:
        """Whether ``topic`` is recorded: a global one (``/diagnostics``) only un-namespaced."""
        return self.get_namespace() == '/' or tp.relative(topic) != topic

    # --- rerun ---------------------------------------------------------------------------------
    def _subscribe_viewer(self) -> None:
        """Subscribe to what the rerun sink draws (decoded messages)."""
        # every one read keep-all (reliable, as offered): a viewer that lags, at its lower CPU
        # priority, holds a keep-all writer back and takes the rest from its history instead
        # of overwriting the samples it has not taken yet (keep-last 1000)
        topics = [(m.MIDSPAN, JointState, m.STEP_QOS), (m.AXLES, JointState, m.STEP_QOS),
                  (m.SURFACE, JointState, m.STEP_QOS),
                  (m.SURFACE_SLOPE, JointState, m.STEP_QOS),
                  (m.IMPACT, Float64, m.STEP_QOS), (m.IMPACT_CROSSING, Float64, m.STEP_QOS),
                  (SLAB_CONTACT, JointState, m.STEP_QOS),
                  (SENSORS_BLOCK, Float64MultiArray, m.STEP_QOS),
                  (MEASUREMENTS, JointState, m.ALIVE_QOS),     # (any logger's offer)
                  (ESTIMATE, String, m.LATCHED_QOS)]
        topics += [(m.shape_topic(n), m.PolygonStamped, m.STEP_QOS)
                   for n in ('deck', 'slab1', 'slab2') if self.model.structure.has(n)]
        # the rigid bodies: the vehicles' (or slots') states and the slots' announcements
        topics += [(m.truck_state_topic(v), JointState, m.SLOW_QOS)
                   for v in self.model.fleet.names]
        topics.append((m.TRAFFIC_VEHICLES, String, m.STEP_QOS))
        self._viewer_subs = [self.create_subscription(mtype, topic, self._forwarder(topic), qos)
                             for topic, mtype, qos in topics]

    def _forwarder(self, topic: str):
        steps = topic == m.MIDSPAN

        def forward(msg: Any) -> None:
            header = getattr(msg, 'header', None)
            if header is not None:         # (a Float64 carries no time: the latest one seen)
                self.t_sim = m.stamp_seconds(header.stamp)
                if steps and self.recorder is None:     # the bridge's steps rerun got (with
                    # an MCAP file, those in the file count: its /vbi/steps)
                    self.end.steps_recorded(int(round(self.t_sim / self.model.dt)))
            self._to_viewer(topic, msg, self.t_sim)
        return forward

    def _to_viewer(self, topic: str, msg: Any, t: float) -> None:
        if self.viewer is None:
            return
        self.forwarded[topic] = self.forwarded.get(topic, 0) + 1
        try:
            self.viewer.on_message(topic, msg, t)
        except Exception as exc:  # noqa: BLE001 - a failing viewer must not stop the recording
            self.get_logger().error(f'rerun failed on {topic}: {exc}; no more rerun output')
            self._close_viewer()

    def _close_viewer(self) -> None:
        viewer, self.viewer = self.viewer, None
        if viewer is not None:
            try:
                viewer.close()
            except Exception as exc:  # noqa: BLE001 - report and go on closing the MCAP file
                self.get_logger().error(f'closing the rerun recording: {exc}')

    # --- end of run ----------------------------------------------------------------------------
    def _on_bridge_status(self, msg: DiagnosticStatus) -> None:
        values = m.status_values(msg)
        if values.get('hold') == 'true':
            return      # the bridge waits for vbi/reset: the recording goes on with its runs
        self.end.bridge_status(values.get('state', ''), status_step(values))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        if self.viewer is not None:
            self._to_viewer(m.DIAGNOSTICS, msg, m.stamp_seconds(msg.header.stamp))

    def _on_steps_raw(self, data: bytes) -> None:
        """Note the last step of a recorded /vbi/steps block (column 0 of its last row)."""
        try:
            msg = deserialize_message(data, Float64MultiArray)
            dims = msg.layout.dim
            rows, cols = int(dims[0].size), int(dims[1].size)
            if rows > 0 and len(msg.data) >= rows * cols:
                self.end.steps_recorded(int(msg.data[(rows - 1) * cols]))
        except Exception:  # noqa: BLE001 - a malformed block: the bridge's departure decides
            pass

    def _poll(self) -> None:
        if self.verdict:
            return
        rec = self.recorder
        if rec is not None and rec.deferred and all(
                rec.publisher_count(self.resolved(t)) >= self.settings['wait_for_monitor']
                for t in MONITOR_RESULTS):
            rec.subscribe_deferred()        # the bridge may start now
            self.get_logger().info('the monitor\'s results are matched: reading /vbi/steps')
        nodes = self.peer_names()
        verdict = self.end.update(time.monotonic(), nodes)
        if verdict is None:
            return
        self.verdict = verdict
        if verdict != COMPLETE:
            self.get_logger().warning(
                f'closing the recordings {self.settings["end_timeout"]:g} s after the end of '
                f'the run, still on the graph: {self.end.waiting_for(nodes)}')
        self._close()
        if self.settings['exit_when_done']:
            self.done = True

    def _close(self) -> None:
        t0 = time.monotonic()
        try:
            for sub in self._viewer_subs:      # what is queued for rerun goes in too
                if self.viewer is None:
                    break
                name = tp.strip_namespace(sub.topic_name, self.get_namespace())
                drain_subscription(sub, lambda msg, info, f=self._forwarder(name): f(msg))
        except Exception as exc:  # noqa: BLE001 - stopped by a signal: the context is shut down
            self.get_logger().warning(f'taking the last queued messages for rerun: {exc}')
        self._close_viewer()
        if self.recorder is not None:
            self.recorder.close()             # (it takes what is queued first)
        res = self.result()
        counts = res['messages'] or res['rerun_messages']
        self.get_logger().info(f'recording closed ({res["end"]}): {sum(counts.values())} '
                               f'messages on {len(counts)} topics ({self.end.timing()}; '
                               f'closing took {time.monotonic() - t0:.2f} s)')
        self.write_result(res)

    def result(self) -> Dict[str, Any]:
        """Return the result file's content: destinations and messages per topic."""
        rec = self.recorder
        return {
            'mcap': self.settings['mcap'], 'rerun': self.settings['rerun'],
            'messages': rec.recorded if rec is not None else {},
            'rerun_messages': dict(sorted(self.forwarded.items())),
            'end': self.verdict or 'stopped',
        }

    def progress_text(self) -> str:
        """Return the messages recorded so far, for the heartbeat file."""
        n = sum(self.recorder.counts.values()) if self.recorder is not None else 0
        return f'{"closed" if self.verdict else "recording"} {n} messages'

    def finish(self, interrupted: bool) -> None:
        """Close the recordings when the node was stopped before the end of the run."""
        if not self.verdict:
            self._close()


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``recorder_node`` / ``python -m vbi_twin.nodes.recorder_node``."""
    return run(RecorderNode, 'recorder_node', args)


if __name__ == '__main__':
    sys.exit(main())
