"""
A reader of the exchange topics started before the twin (a viewer) does not break its start.

A truck node registers by sending step 0 once; it must send it to the bridge itself, not to
the first reader of ``/vbi/axles/block`` it sees (a matched count cannot tell them apart: a
viewer's subscription made the count while the bridge's was not matched yet, and the bridge
never saw the truck register).  Here a node of the test process subscribes to the block
topics (as ``vbi-twin foxglove`` does) before each launch; every run must register its truck
and finish, in realtime mode (where the truck runs ahead) and lockstep.  The race needs the
bridge's subscription to be discovered late, so a run without the fix passes most of the
time: this is a guard, not a reproduction.
"""

import json
import os
from pathlib import Path
import subprocess
import sys
import time

import pytest

from vbi_twin import topics as tp

pytestmark = pytest.mark.integration

CONFIG = str(Path(__file__).resolve().parents[1] / 'config' / 'yang2004.yaml')


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_a_reader_of_the_blocks_before_the_launch(ros_domain_id, mode):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    from vbi_twin.nodes import messages as m
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    seen = {tp.AXLES_BLOCK: 0, tp.SURFACE_BLOCK: 0}
    try:
        viewer = rclpy.create_node('vbi_test_viewer', context=ctx)
        for topic in seen:
            viewer.create_subscription(Float64MultiArray, topic,
                                       lambda msg, t=topic: seen.__setitem__(t, seen[t] + 1),
                                       m.EXCHANGE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(viewer)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_DOMAIN_ID=str(ros_domain_id))
        proc = subprocess.Popen(
            [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--config', CONFIG, '--set',
             'solver.free_vibration=0.2', '--mode', mode, '--json', '--quiet',
             '--start-timeout', '60'], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        while proc.poll() is None:
            ex.spin_once(timeout_sec=0.05)
        out, err = proc.communicate()
    finally:
        ctx.try_shutdown()
    assert proc.returncode == 0, err[-3000:]
    res = json.loads(out)
    assert res['twin']['complete'] and not res['twin']['dropped']
    if mode == 'realtime':
        assert seen[tp.AXLES_BLOCK] > 10 and seen[tp.SURFACE_BLOCK] > 10   # it did read them
    # (a lockstep run of this beam is over in well under a second of wall time, often before
    # the launched nodes and the viewer have discovered each other: only its start and end
    # are checked)
