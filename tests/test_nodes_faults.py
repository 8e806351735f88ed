"""
Faults of the live twin end to end: bad messages, a killed truck node, a dead bridge, Ctrl-C.

The protocol's own fault cases (silent, late, out-of-order, duplicate and NaN messages, drops,
timeouts) are tested in memory in ``test_protocol_bridge.py``; these launches check that the
processes, the launcher and the reports carry them.

The real nodes run as processes (``vbi-twin launch`` in realtime mode, so that there is time
to act during the run), on this machine only and in the session's ROS domain.  Every process
started here is ended: the launcher stops its nodes, and the tests kill what they started.
"""

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from vbi_twin.core.simulate import simulate
from vbi_twin.io.config_files import load_config

ROOT = Path(__file__).resolve().parents[1]
YANG = str(ROOT / 'config' / 'yang2004.yaml')
SHORT = ['solver.free_vibration=0.2']
TWO = """
/**:
  ros__parameters:
    vehicles:
      names: [first, second]
      first: {preset: sprung_mass, speed: 10.0, start_gap: 0.0,
              axles: {offset: [0.0], body_mass: [1200.0], wheel_mass: [0.0],
                      stiffness: [500000.0], damping: [0.0]}}
      second: {preset: sprung_mass, speed: 10.0, start_gap: 0.0, entry_time: 0.5,
               axles: {offset: [0.0], body_mass: [1200.0], wheel_mass: [0.0],
                       stiffness: [500000.0], damping: [0.0]}}
"""

# Publishes four bad /vbi/axles/block messages (for the bridge) and three bad /vbi/steps blocks
# (for the monitor) once the run is 0.3 s in, then records the last bridge and monitor statuses
# seen on /diagnostics until the bridge reports 'finished'.
INJECTOR = r'''
import json, math, sys, time
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

out = sys.argv[1]
rclpy.init()
node = Node('fault_injector')
qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(Float64MultiArray, '/vbi/axles/block', qos)
pub_steps = node.create_publisher(Float64MultiArray, '/vbi/steps', qos)
seen = {'t': 0.0, 'status': {}, 'finished': False}

def on_mid(msg):
    seen['t'] = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

def on_diag(msg):
    for st in msg.status:
        values = {kv.key: kv.value for kv in st.values}
        seen['status'][st.hardware_id] = values
        if st.hardware_id == 'vbi_twin/bridge' and values.get('state') == 'finished':
            seen['finished'] = True

node.create_subscription(JointState, '/vbi/midspan', on_mid, qos)
node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos)

def axle_block(k0, axle, x, v, f):
    # one state row of one axle: header k0, 1 state row, the fleet axle index
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='step', size=1, stride=3),
                      MultiArrayDimension(label='axle', size=1, stride=3),
                      MultiArrayDimension(label='x,dx/dt,f', size=3, stride=3)]
    msg.layout.data_offset = 3
    msg.data = [float(k0), 1.0, float(axle), x, v, f]
    return msg

def steps(k, deck_w, columns=12):
    # one row: k, 9 midspan values, x and f of the one axle (12 columns)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='step', size=1, stride=columns),
                      MultiArrayDimension(label='c', size=columns, stride=columns)]
    msg.data = [float(k), deck_w] + [0.0] * (columns - 2)
    return msg

deadline = time.monotonic() + 60
while (seen['t'] < 0.3 or pub.get_subscription_count() < 1
       or pub_steps.get_subscription_count() < 1) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
bad = [
    axle_block(int(seen['t'] * 1e3), 0, math.nan, 10.0, 1e4),
    axle_block(0, 0, 0.0, 0.0, -11772.0),
    axle_block(0, 7, 0.0, 0.0, 11772.0),
    axle_block(1, 0, 0.01, 10.0, 11772.0),
]
for msg in bad:
    pub.publish(msg)
    rclpy.spin_once(node, timeout_sec=0.02)
for msg in [steps(0, 0.0), steps(10**6, math.nan), steps(10**6, 0.0, columns=11)]:
    pub_steps.publish(msg)
    rclpy.spin_once(node, timeout_sec=0.02)
while not seen['finished'] and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
end = time.monotonic() + 1.5
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
with open(out, 'w') as fh:
    json.dump(seen, fh)
node.destroy_node()
rclpy.try_shutdown()
'''

REASONS = ('non_finite', 'negative_load', 'unknown_truck', 'out_of_order')
#: What the monitor rejects of the injected /vbi/steps blocks (a block before its turn, a NaN
#: deck value, a row of the wrong width).
MONITOR_REASONS = ('out_of_order', 'non_finite', 'malformed')


class Launch:
    """A ``vbi-twin launch`` process whose stderr is read line by line in a thread."""

    def __init__(self, args, domain):
        cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--json', '--domain-id',
               str(domain), '--log-level', 'info', *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, start_new_session=True)
        self.lines = []
        self.out = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._out_reader = threading.Thread(target=self._read_out, daemon=True)
        self._out_reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line)

    def _read_out(self):
        self.out.append(self.proc.stdout.read())

    def wait_for(self, pattern, timeout=60.0):
        """Return the first match of ``pattern`` in stderr, waiting up to ``timeout`` s."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                hit = rx.search(line)
                if hit:
                    return hit
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.02)
        raise AssertionError(f'no {pattern!r} in stderr:\n' + ''.join(self.lines))

    def pid(self, node):
        return int(self.wait_for(rf'started {node} \(pid (\d+)\)').group(1))

    def finish(self, timeout=90):
        """Wait for the launcher; return (exit code, parsed JSON or None, stderr)."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'the launcher did not end within {timeout} s:\n'
                                 + ''.join(self.lines[-60:])) from None
        finally:
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._reader.join(timeout=5)
        self._out_reader.join(timeout=5)
        try:
            res = json.loads(''.join(self.out))
        except ValueError:
            res = None
        return self.proc.returncode, res, ''.join(self.lines)


def alive(pid):
    """Whether a process exists (and is not a zombie)."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            return fh.read().split(')')[-1].split()[0] != 'Z'
    except OSError:
        return False


def node_pids(launch):
    return {n: launch.pid(n) for n in re.findall(r'started (\w+) \(pid', ''.join(launch.lines))}


def block(sets):
    """Return ``sets`` with the launch's default coupling (blocks of 20 steps)."""
    return [*sets, 'solver.coupling=block', 'solver.block_steps=20']


def test_bad_messages_rejected_counted_and_reported(ros_domain_id, tmp_path):
    """End to end: decoded, counted by reason (the machine's cases are in memory), reported."""
    script = tmp_path / 'inject.py'
    script.write_text(INJECTOR)
    seen_file = tmp_path / 'seen.json'
    run = Launch(['--config', YANG, '--set', SHORT[0], '--mode', 'realtime', '--coupling',
                  'block'], ros_domain_id)
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    injector = subprocess.Popen([sys.executable, str(script), str(seen_file)], env=env)
    try:
        rc, res, err = run.finish()
        injector.wait(timeout=30)
    finally:
        if injector.poll() is None:
            injector.kill()
            injector.wait()
    assert rc == 0, err
    tw = res['twin']
    for reason in REASONS:
        assert tw['rejected'][reason] == 1, (reason, tw['rejected'])
    assert sum(tw['rejected'].values()) == len(REASONS)
    for reason in MONITOR_REASONS:
        assert tw['monitor_rejected'][reason] == 1, (reason, tw['monitor_rejected'])
    assert sum(tw['monitor_rejected'].values()) == len(MONITOR_REASONS)
    # the twin kept running, undisturbed: realtime lockstep gives the in-process numbers
    ref = simulate(load_config(YANG, block(SHORT)))
    ref = ref.summary()
    assert res['steps'] == ref['steps']
    assert res['impact_factor'] == pytest.approx(ref['impact_factor'], rel=1e-9)
    assert tw['mode'] == 'realtime' and tw['lag_ms']['n'] == ref['steps'] + 1
    # ... and the counters were reported on /diagnostics by the bridge and the monitor
    seen = json.loads(seen_file.read_text())
    bridge, monitor = seen['status']['vbi_twin/bridge'], seen['status']['vbi_twin/monitor']
    for reason in REASONS:
        assert bridge[f'rejected/{reason}'] == '1'
        assert monitor[f'bridge_rejected/{reason}'] == '1'
    for reason in MONITOR_REASONS:
        assert monitor[f'rejected/{reason}'] == '1'


def test_killed_truck_is_dropped_and_the_run_goes_on(ros_domain_id, tmp_path):
    two = tmp_path / 'two.yaml'
    two.write_text(TWO)
    run = Launch(['--config', YANG, '--config', str(two), '--set', SHORT[0], '--trucks', '2',
                  '--mode', 'realtime', '--truck-timeout', '1.0'], ros_domain_id)
    truck = run.pid('vbi_truck_1')
    run.wait_for('all trucks registered')
    time.sleep(1.0)
    os.kill(truck, signal.SIGKILL)
    rc, res, err = run.finish()
    assert rc == 1, err        # a node failed; the result is printed anyway
    assert 'truck node vbi_truck_1 exited' in err
    tw = res['twin']
    assert [d['truck'] for d in tw['dropped']] == ['second']
    # dropped after the kill, long before the end (the kill lands about 1 s into the run)
    assert 0 < tw['dropped'][0]['last_step'] < tw['steps_planned'] - 500
    assert res['steps'] == tw['steps_planned']          # the bridge went on to the end
    assert not tw['complete']
    assert tw['crossings'] and not tw['crossings'][0]['complete']
    # an incomplete crossing is no exceedance: its 1+IM is taken up to the drop
    c = tw['crossings'][0]
    assert not c['exceeds_limit'] and 'truck second dropped after step' in c['incomplete_reason']
    dt = res['config']['solver']['dt']
    assert c['applied_end_s'] == pytest.approx(tw['dropped'][0]['last_step'] * dt)
    assert c['impact_factor'] < 1.33
    assert tw['nodes']['vbi_truck_0']['exit_code'] == 0
    assert not any(alive(n['pid']) for n in tw['nodes'].values())


def test_bridge_death_stops_the_rest(ros_domain_id):
    run = Launch(['--config', YANG, '--mode', 'realtime'], ros_domain_id)
    run.wait_for('all trucks registered')
    pids = node_pids(run)
    time.sleep(0.3)
    os.kill(pids['vbi_bridge'], signal.SIGKILL)
    rc, res, err = run.finish()
    assert rc == 1
    assert 'the bridge node died (exit code -9)' in err
    assert not any(alive(p) for p in pids.values())


def test_interrupt_stops_every_node(ros_domain_id):
    run = Launch(['--config', YANG, '--mode', 'realtime'], ros_domain_id)
    run.wait_for('all trucks registered')
    pids = node_pids(run)
    run.proc.send_signal(signal.SIGINT)
    rc, res, err = run.finish()
    assert rc == 130, err
    assert 'interrupted by SIGINT' in err
    assert not any(alive(p) for p in pids.values())
    # the monitor wrote what it had: a partial, unfinished run
    assert res is not None and not res['twin']['complete']
    # every node stopped quietly: no traceback, no FATAL, no failed publish; each exited 0
    for bad in ('Traceback', '[FATAL]', '[ERROR]', 'Failed to publish'):
        assert bad not in err, err
    assert all(n['exit_code'] == 0 for n in res['twin']['nodes'].values()), res['twin']['nodes']


def test_hung_bridge_is_detected_and_everything_stopped(ros_domain_id):
    """A bridge that stops running (SIGSTOP, as when DDS blocks it) is caught by its heartbeat."""
    run = Launch(['--config', YANG, '--mode', 'realtime', '--stall-timeout', '1.5',
                  '--kill-timeout', '2'], ros_domain_id)
    run.wait_for('all trucks registered')
    pids = node_pids(run)
    os.kill(pids['vbi_bridge'], signal.SIGSTOP)
    rc, res, err = run.finish()
    assert rc == 1, err
    assert 'vbi_bridge is hung (no heartbeat' in err
    # a stopped process is not asked for its stacks (SIGUSR1 would wait for its SIGCONT)
    assert f'no Python stacks: pid {pids["vbi_bridge"]} is stopped (SIGSTOP' in err
    assert not any(alive(p) for p in pids.values())
