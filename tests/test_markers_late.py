"""
The live twin's results for subscribers that start late, and its markers on a live graph.

Bridge, one truck node and the monitor run as processes of their own (the launcher's plan,
realtime at twice the wall clock), the monitor kept alive after the run.  A viewer subscribed
during the run gets ``/vbi/markers`` on the 25 Hz grid of sim time with the running 1+IM.  A
subscriber created in this process after the monitor has written its result must still get
every crossing on ``/vbi/crossings``, ``/vbi/impact_factor/crossing`` and the typed
``/vbi/crossings/status`` (transient local), with the values of the monitor's result file (two
trucks, two crossings); a volatile subscriber started as late gets none.
"""

import argparse
import json
import time

import pytest

from vbi_twin import topics as tp
from vbi_twin.qos import RESULTS_QOS
from vbi_twin.commands.launch_plan import plan_nodes, write_params
from vbi_twin.commands.launch_supervise import child_env, start_node, stop_nodes
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.config_vehicles import VehicleConfig
from vbi_twin.core.crossings import CROSSING_COLUMNS

pytestmark = pytest.mark.integration

SMALL = {'deck.n_elements': 8, 'slab.n_elements': 4, 'solver.free_vibration': 0.3}


def _args(**kw):
    base = dict(trucks=1, rate=1.0, truck_timeout=5.0, start_timeout=60.0, impact_limit=1.33,
                kill_timeout=5.0, stall_timeout=60.0, executor='single', mode='lockstep',
                out=None)
    return argparse.Namespace(**{**base, **kw})


def _spin_until(ex, done, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not done():
        ex.spin_once(timeout_sec=0.1)


def test_a_late_subscriber_gets_the_crossings(tmp_path, ros_domain_id):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64, String

    from vbi_twin.nodes import messages as m
    import dataclasses
    cfg = dataclasses.replace(with_overrides(VbiConfig(), SMALL), vehicles=(
        VehicleConfig(name='first'), VehicleConfig(name='second', entry_time=4.0)))
    from visualization_msgs.msg import MarkerArray
    nodes = plan_nodes(cfg, _args(mode='realtime', rate=2.0), tmp_path)
    monitor = next(s for s in nodes if s.module == 'monitor_node')
    monitor.settings['exit_when_done'] = False
    bridge = next(s for s in nodes if s.module == 'bridge_node')
    bridge.settings['marker_exaggeration'] = 150.0
    params = write_params(cfg, nodes, tmp_path / 'params.yaml')
    env = child_env('LOCALHOST', ros_domain_id, tmp_path / 'log')
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        viewer = rclpy.create_node('vbi_test_viewer', context=ctx)
        markers = []
        viewer.create_subscription(MarkerArray, tp.MARKERS, markers.append, m.SLOW_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(viewer)
        for spec in nodes:
            start_node(spec, params, env, 'warn')
        end = time.monotonic() + 240.0
        result = None
        while time.monotonic() < end and result is None:
            ex.spin_once(timeout_sec=0.2)
            try:
                result = json.loads(open(monitor.result_file).read())
            except (OSError, ValueError):
                pass
        assert result is not None, 'the monitor wrote no result'
        # the markers of the live run: on the 25 Hz grid of sim time, in the road frame
        assert len(markers) > 50, len(markers)
        stamps = [a.markers[0].header.stamp for a in markers]
        ts = [s.sec + 1e-9 * s.nanosec for s in stamps]
        assert ts == sorted(ts) and all(abs(t * 25 - round(t * 25)) < 1e-6 for t in ts)
        assert {mk.header.frame_id for a in markers for mk in a.markers} == {tp.FRAME}
        texts = [mk.text for a in markers for mk in a.markers if mk.ns == 'text']
        assert all('x150' in t for t in texts)
        assert any('1+IM 1.' in t for t in texts)      # the monitor's running 1+IM arrived
        ex.remove_node(viewer)
        viewer.destroy_node()
        crossings = result['crossings']
        assert len(crossings) == 2                   # a keep-last-1 reader would get one
        assert monitor.proc.poll() is None           # still serving its latched results
        node = rclpy.create_node('vbi_late_reader', context=ctx)
        late = m.rclpy_qos(RESULTS_QOS)
        got = {'json': [], 'impact': [], 'status': [], 'volatile': []}
        node.create_subscription(String, tp.CROSSINGS, lambda x: got['json'].append(x), late)
        node.create_subscription(Float64, tp.IMPACT_CROSSING,
                                 lambda x: got['impact'].append(x), late)
        node.create_subscription(DiagnosticStatus, tp.CROSSING_STATUS,
                                 lambda x: got['status'].append(x), late)
        node.create_subscription(String, tp.CROSSINGS, lambda x: got['volatile'].append(x),
                                 m.SLOW_QOS)
        ex.add_node(node)
        n = len(crossings)
        _spin_until(ex, lambda: all(len(got[k]) >= n for k in ('json', 'impact', 'status')),
                    30.0)
        _spin_until(ex, lambda: False, 1.0)          # nothing more comes
        indices = [json.loads(x.data)['index'] for x in got['json']]
        assert indices == [c['index'] for c in crossings]
        assert [x.data for x in got['impact']] == pytest.approx(
            [c['impact_factor'] for c in crossings], rel=1e-12)
        assert len(got['status']) == n
        for st, c in zip(got['status'], crossings):
            values = m.status_values(st)
            assert list(values) == list(CROSSING_COLUMNS)
            assert float(values['impact_factor']) == pytest.approx(c['impact_factor'],
                                                                   rel=1e-12)
            assert float(values['deck_midspan_min_m']) == pytest.approx(
                c['deck_midspan_min_m'], rel=1e-12)
            assert values['complete'] == ('true' if c['complete'] else 'false')
        assert got['volatile'] == []                 # volatile: nothing from before
        ex.remove_node(node)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        stop_nodes(nodes, 10.0)
