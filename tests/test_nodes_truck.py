"""
The truck node on a live graph (in this process): its status topic and the bridge's status.

The node says it is alive on /vbi/trucks/status at 2 Hz before it has registered, takes a
drop of its vehicle from /vbi/bridge/status (latched) and ends when the bridge has finished.
"""

import time

from diagnostic_msgs.msg import DiagnosticStatus
import rclpy
from rclpy.executors import SingleThreadedExecutor

from vbi_twin.commands.launch_plan import NodeSpec, write_params
from vbi_twin.core.config import VbiConfig
from vbi_twin.nodes import messages as m


def spin(ex, seconds, until=lambda: False):
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds and not until():
        ex.spin_once(timeout_sec=0.05)


def test_truck_status_and_the_bridge_status(tmp_path, ros_domain_id):
    spec = NodeSpec('vbi_truck_0', 'truck_node', {'result_file': str(tmp_path / 'r.json'),
                                                  'vehicle_subset': ['truck']},
                    str(tmp_path / 'r.json'))
    params = write_params(VbiConfig(), [spec], tmp_path / 'params.yaml')
    if rclpy.ok():
        rclpy.shutdown()
    rclpy.init(args=['truck', '--ros-args', '--params-file', str(params),
                     '-r', '__node:=vbi_truck_0'])
    from vbi_twin.nodes.truck_node import TruckNode
    truck = TruckNode()
    peer = rclpy.create_node('peer')
    try:
        seen = []
        peer.create_subscription(DiagnosticStatus, m.TRUCK_STATUS,
                                 lambda s: seen.append(m.status_values(s)), m.LIVENESS_QOS)
        pub = peer.create_publisher(DiagnosticStatus, m.BRIDGE_STATUS, m.LATCHED_QOS)
        ex = SingleThreadedExecutor()
        ex.add_node(truck)
        ex.add_node(peer)
        spin(ex, 2.2)
        assert 3 <= len(seen) <= 6, seen       # 2 Hz
        assert seen[-1]['vehicles'] == 'truck' and seen[-1]['registered'] == 'false'
        assert seen[-1]['held_back'] == 'false' and seen[-1]['step'] == '-1'

        def status(**values):
            pub.publish(m.diagnostic('bridge', m.BRIDGE_ID, DiagnosticStatus.OK, '', values))

        status(state='running', step=0, **{'dropped/truck': -1})
        spin(ex, 3.0, lambda: seen[-1]['dropped'] == 'true')
        assert seen[-1]['dropped'] == 'true' and not truck.done
        status(state='finished', step=100)
        spin(ex, 3.0, lambda: truck.done)
        assert truck.done
    finally:
        truck.destroy_node()
        peer.destroy_node()
        rclpy.shutdown()
