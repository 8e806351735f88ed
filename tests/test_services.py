"""
The bridge's services and the nodes' read-only parameters, on a live twin.

``vbi-twin launch`` runs the real nodes (bridge, truck, monitor) in realtime mode on this
machine only (LOCALHOST discovery, the session's ROS domain); the test process joins the graph
as a ROS 2 user's tools do: ``ros2 param set`` (each node's ``set_parameters`` service) is
refused with a reason naming the parameter, ``vbi/pause`` stops ``/clock``, ``vbi/resume``
lets it go on, and the run's 1+IM is still that of ``simulate()`` of the same configuration.
"""

import json
from pathlib import Path
import subprocess
import sys
import time

import pytest

from vbi_twin.core.simulate import simulate
from vbi_twin.io.config_files import load_config

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
YANG = str(ROOT / 'config' / 'yang2004.yaml')
SETS = ['solver.free_vibration=1.0']
REL = 1e-9


class Client:
    """A node of the test process: /clock, the bridge's services, the nodes' parameters."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('vbi_services_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clock = []         # (wall s, sim s)
        self.node.create_subscription(Clock, '/clock', self._on_clock, 100)

    def _on_clock(self, msg):
        self.clock.append((time.monotonic(), msg.clock.sec + 1e-9 * msg.clock.nanosec))

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def ready(self, srv_type, name, timeout=10.0):
        """Return a client of service ``name`` once the service is there."""
        cli = self.node.create_client(srv_type, name)
        end = time.monotonic() + timeout
        while not cli.service_is_ready():
            assert time.monotonic() < end, f'no service {name}'
            self.spin(0.05)
        return cli

    def ask(self, cli, request, timeout=10.0):
        """Call the service of a :meth:`ready` client; return the answer."""
        end = time.monotonic() + timeout
        future = cli.call_async(request)
        while not future.done():
            assert time.monotonic() < end, f'no answer from {cli.srv_name}'
            self.executor.spin_once(timeout_sec=0.01)
        return future.result()

    def call(self, srv_type, name, request, timeout=10.0):
        cli = self.ready(srv_type, name, timeout)
        try:
            return self.ask(cli, request, timeout)
        finally:
            self.node.destroy_client(cli)

    def set_parameter(self, node, name, value):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self.call(SetParameters, f'/{node}/set_parameters', req).results[0]

    def trigger(self, name):
        from std_srvs.srv import Trigger
        return self.call(Trigger, name, Trigger.Request())

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def test_read_only_parameters_pause_and_resume(ros_domain_id, tmp_path):
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--json', '--domain-id',
           str(ros_domain_id), '--log-level', 'warn', '--config', YANG, '--set', SETS[0],
           '--mode', 'realtime', '--rate', '1', '--start-timeout', '60', '--out', str(tmp_path)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = Client()
    try:
        # (a service call before the node spins may lose its answer: wait for the run)
        end = time.monotonic() + 90.0
        while not client.clock:
            assert time.monotonic() < end and proc.poll() is None, 'the run did not start'
            client.spin(0.05)
        # every node refuses a set of a read-only parameter and says why, naming it
        for node, name, value in (('vbi_bridge', 'rate', 3.0), ('vbi_bridge', 'deck.span', 30.0),
                                  ('vbi_truck_0', 'executor', 'single'),
                                  ('vbi_monitor', 'executor', 'single')):
            result = client.set_parameter(node, name, value)
            assert not result.successful, (node, name)
            assert 'read-only' in result.reason and name in result.reason, result.reason
        # pause the run part way
        while client.clock[-1][1] < 0.5:
            assert time.monotonic() < end and proc.poll() is None, 'the run stopped early'
            client.spin(0.05)
        answer = client.trigger('/vbi/pause')
        assert answer.success, answer.message
        assert 'paused at step' in answer.message
        client.spin(0.3)                # (the clock messages under way)
        held = client.clock[-1][1]
        client.spin(2.0)
        assert client.clock[-1][1] == held          # /clock holds
        assert held < 2.0
        assert client.trigger('/vbi/pause').message.startswith('already paused')
        answer = client.trigger('/vbi/resume')
        assert answer.success and 'resumed' in answer.message, answer.message
        client.spin(1.0)
        assert client.clock[-1][1] > held + 0.5     # /clock goes on, at the wall clock's rate
        end = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < end:
            client.spin(0.1)            # (/clock to the end of the run)
        out, err = proc.communicate(timeout=60)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    res = json.loads(out)
    tw = res['twin']
    assert tw['complete'] and tw['mode'] == 'realtime' and tw['dropped'] == []
    # paced at 1x real time before and after the pause (the pause is not counted in it)
    assert tw['realtime_factor'] == pytest.approx(1.0, rel=0.05)
    # the first clock message to the last spans the sim time between them and the 2.3 s paused
    (w0, s0), (w1, s1) = client.clock[0], client.clock[-1]
    assert w1 - w0 >= (s1 - s0) / 1.05 + 2.0
    ref = simulate(load_config(YANG, SETS)).summary()
    assert res['impact_factor'] == pytest.approx(ref['impact_factor'], rel=REL)
    assert res['deck_midspan_min_m'] == pytest.approx(ref['deck_midspan_min_m'], rel=REL)


def test_the_service_names_are_relative():
    from vbi_twin.nodes import bridge_services as bsv
    assert not bsv.PAUSE.startswith('/') and not bsv.RESUME.startswith('/')
