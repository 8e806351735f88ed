"""
The floor under the twin's lockstep speed: a bare rclpy round trip between two processes.

A lockstep step needs one round trip (bridge -> ``/vbi/surface`` -> truck -> ``/vbi/axles``
-> bridge).  This measures the same exchange with nothing else in it: a pinger publishes a
JointState of the case study's size (3 axles, raw CDR bytes, the twin's QoS and executor) and
a ponger in another process answers each one at once.  ``1 ms / round trip`` is then the
fastest a lockstep crossing with 1 ms steps could run on this machine right now, with the
node code and the outputs (midspan, monitor, shapes) taking no time at all.

Usage: ``python benchmarks/ros_floor.py [--n N] [--domain-id ID]``; prints the median, p99
and max round trip and the implied ceiling (x real time).  :func:`measure` is what
``bench_ros.py`` calls.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Dict, Optional

import numpy as np

PING, PONG = '/vbi_floor/ping', '/vbi_floor/pong'


def _node(role: str, n: int, out: Optional[str]) -> int:
    """Run one side of the exchange (in its own process)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    from vbi_twin.nodes import messages as m

    rclpy.init()
    node = rclpy.create_node(f'vbi_floor_{role}')
    executor = EventsExecutor()
    executor.add_node(node)
    lay = m.JointStateLayout(['hl93/0', 'hl93/1', 'hl93/2'])
    values = np.array([1.0, 2.0, 3.0])
    state = {'k': 0, 'sent': 0.0, 'done': False}
    rtt = np.full(n, np.nan)
    if role == 'pong':
        pub = node.create_publisher(JointState, PONG, m.STEP_QOS)

        def on_ping(raw: bytes) -> None:
            reader = m.JointStateReader()
            msg = reader.decode(raw)
            k = m.stamp_step(msg, 1e-3)
            pub.publish(lay.encode(k, 1e-3, msg.position, msg.velocity, msg.effort))
            state['done'] = k >= n

        node.create_subscription(JointState, PING, on_ping, m.EXCHANGE_QOS, raw=True)
    else:
        pub = node.create_publisher(JointState, PING, m.EXCHANGE_QOS)

        def send() -> None:
            state['k'] += 1
            state['sent'] = time.perf_counter()
            pub.publish(lay.encode(state['k'], 1e-3, values, values, values))

        def on_pong(raw: bytes) -> None:
            now = time.perf_counter()
            k = state['k']
            if 1 <= k <= n:
                rtt[k - 1] = now - state['sent']
            if k >= n:
                state['done'] = True
                return
            send()

        sub = node.create_subscription(JointState, PONG, on_pong, m.STEP_QOS, raw=True)
    t0 = time.monotonic()
    cpu0 = 0.0
    started = False
    while not state['done'] and rclpy.ok() and time.monotonic() - t0 < 120.0:
        executor.spin_once(timeout_sec=0.05)
        if role == 'ping' and not started and pub.get_subscription_count() \
                and sub.get_publisher_count():
            started = True
            time.sleep(0.5)     # let both ends finish matching
            cpu0 = time.process_time()
            send()
    if role == 'pong':
        time.sleep(0.5)         # the last answer must get out
    if out:
        Path(out).write_text(json.dumps({'rtt': [float(v) for v in rtt if np.isfinite(v)],
                                         'cpu_s': time.process_time() - cpu0}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if state['done'] else 1


def measure(n: int = 3000, domain: int = 230) -> Dict[str, float]:
    """
    Round trip of a bare two-process JointState ping-pong (ms quantiles and the ceiling).

    Returns a dict with ``median``, ``p99``, ``max`` (ms), ``n``, ``ceiling_x`` (1 ms
    steps: simulated s per wall s at the median round trip) and ``pinger_cpu_ms``: CPU ms
    (all threads) of the pinging process per round trip, i.e. of one publish and one take.
    """
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain))
    out = Path(os.environ.get('TMPDIR', '/tmp')) / f'vbi_floor_{os.getpid()}.json'
    me = [sys.executable, str(Path(__file__).resolve())]
    pong = subprocess.Popen(me + ['--role', 'pong', '--n', str(n)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        subprocess.run(me + ['--role', 'ping', '--n', str(n), '--out', str(out)], env=env,
                       check=True, timeout=180, stdout=subprocess.DEVNULL)
    finally:
        try:
            pong.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pong.kill()
            pong.wait()
    got = json.loads(out.read_text())
    out.unlink()
    rtt = np.array(got['rtt']) * 1e3
    med = float(np.median(rtt))
    return {'median': med, 'p99': float(np.percentile(rtt, 99)), 'max': float(rtt.max()),
            'n': int(len(rtt)), 'ceiling_x': 1.0 / med,
            'pinger_cpu_ms': 1e3 * got['cpu_s'] / max(len(rtt), 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--role', choices=('ping', 'pong'), help=argparse.SUPPRESS)
    ap.add_argument('--out', help=argparse.SUPPRESS)
    ap.add_argument('--n', type=int, default=3000, help='round trips (default 3000)')
    ap.add_argument('--domain-id', type=int, default=230)
    opts = ap.parse_args()
    if opts.role:
        return _node(opts.role, opts.n, opts.out)
    q = measure(opts.n, opts.domain_id)
    print(f'bare rclpy round trip (2 processes, EventsExecutor, raw JointState, the twin QoS): '
          f'median {q["median"]:.3f} ms, p99 {q["p99"]:.3f} ms, max {q["max"]:.3f} ms '
          f'({q["n"]} round trips); ceiling for 1 ms lockstep steps: {q["ceiling_x"]:.2f} x '
          f'real time; CPU of one publish + one take {q["pinger_cpu_ms"]:.3f} ms; load '
          f'{os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
