"""
Recording benchmarks: MCAP write cost per message and ``to-rrd`` of a 60 s session.

1. :class:`Rosbag2McapWriter.write` of pre-encoded CDR messages of the twin's types (what a
   recorder with ``raw=True`` subscriptions does), default settings (zstd chunks, 1 s crash
   bound), and, separately, the cost of encoding with ``mcap_ros2`` (tests and tools only).
2. A 60 s session of the suggested topics at the node rates (axles, surface, midspan, /clock
   and running 1+IM at 1 kHz, three shapes at 50 Hz), made by repeating the case-study
   crossing, converted with :func:`mcap_to_rrd` (the issue asks for under 10 s).

3. The recording overhead of the live twin: the lockstep case study launched with and without
   ``--record``, in alternating pairs (``--pairs``, default 3); per pair the ratio of the
   launcher's whole wall time (start to exit, what a user waits for: node start-up, the run
   and the end of the recording) and of the bridge's run alone (``wall_s``); the medians.
   With ``--record`` the launcher starts a fifth process, the recorder node.  The whole time
   is split, from the nodes' log lines, into the start (launcher start to the bridge's first
   step), the run (the bridge's steps) and the end (the bridge's last step to the launcher's
   exit); ``closed`` is the recorder's close after the bridge's last step (and, from its log
   line, when the bridge's steps were in, when the other nodes had left after the end of the
   run and how long the close took); ``cpu_s`` the CPU
   seconds of each node; the load average of the machine is printed before and after.

Usage: ``.venv/bin/python benchmarks/bench_record.py [--seconds 60] [--pairs 3] [--json]
[--no-launch | --launch-only]``.
"""

import argparse
import json
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault('AMENT_PREFIX_PATH', str(ROOT / '.venv'))


def bench_write(tmp, n=20000):
    """Return µs per ``write()`` (and per encode) for a few message types."""
    from vbi_twin.io.mcap_rosbag2 import Rosbag2McapWriter, cdr_encoder
    rng = np.random.default_rng(1)

    def head(k):
        return {'stamp': {'sec': k // 1000, 'nanosec': (k % 1000) * 1_000_000},
                'frame_id': 'road'}

    cases = {
        'sensor_msgs/msg/JointState (3 axles)': lambda k: {
            'header': head(k), 'name': ['hl93/0', 'hl93/1', 'hl93/2'],
            'position': (0.0278 * k + np.array([0.0, -4.3, -8.6])).tolist(),
            'velocity': [27.8] * 3, 'effort': (1.4e5 + 5e3 * rng.standard_normal(3)).tolist()},
        'rosgraph_msgs/msg/Clock': lambda k: {'clock': head(k)['stamp']},
        'geometry_msgs/msg/PolygonStamped (41 points)': lambda k: {
            'header': head(k), 'polygon': {'points': [
                {'x': 0.825 * i, 'y': 0.0, 'z': -3e-3 * np.sin(np.pi * i / 40) * (k % 97) / 97}
                for i in range(41)]}},
    }
    out = {}
    for label, make in cases.items():
        typ = label.split(' ')[0]
        enc = cdr_encoder(typ)
        msgs = [make(k) for k in range(500)]
        t0 = time.perf_counter()
        datas = [enc(m) for m in msgs]
        enc_us = (time.perf_counter() - t0) / len(msgs) * 1e6
        path = Path(tmp) / 'write.mcap'
        with Rosbag2McapWriter(path) as w:
            w.add_topic('/t', typ)
            t0 = time.perf_counter()
            for k in range(n):
                w.write('/t', datas[k % len(datas)], 1_700_000_000_000_000_000 + k * 1_000_000)
            write_s = time.perf_counter() - t0
        out[label] = {'bytes': len(datas[0]), 'write_us': write_s / n * 1e6,
                      'encode_us': enc_us, 'file_bytes_per_msg': path.stat().st_size / n}
    return out


def bench_to_rrd(tmp, seconds):
    """Synthesize a session of ``seconds`` of sim time and convert it; return timings."""
    from vbi_twin.core.config import VbiConfig
    from vbi_twin.core.model import build_model
    from vbi_twin.core.simulate import simulate
    from vbi_twin.io.mcap_rerun import mcap_to_rrd, write_session_mcap
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    period = float(res.t[-1] + model.dt)
    repeats = int(np.ceil(seconds / period))
    mcap = Path(tmp) / 'session.mcap'
    t0 = time.perf_counter()
    counts = write_session_mcap(mcap, res, model, repeats=repeats)
    t_write = time.perf_counter() - t0
    rrd = Path(tmp) / 'session.rrd'
    t0 = time.perf_counter()
    rep = mcap_to_rrd(mcap, rrd)
    t_conv = time.perf_counter() - t0
    return {'sim_seconds': repeats * period, 'repeats': repeats,
            'messages': int(sum(counts.values())), 'per_topic': counts,
            'mcap_bytes': mcap.stat().st_size, 'rrd_bytes': rrd.stat().st_size,
            'synthesize_s': t_write, 'to_rrd_s': t_conv, 'to_rrd_limit_s': 10.0,
            'rows': rep.rows, 'complete': rep.source.complete}


#: A node's log line: ``[INFO] [epoch s] [node]: text``.
_LOG_LINE = re.compile(r'^\[\w+\] \[(\d+\.\d+)\] \[(\w+)\]: (.*)$')
#: (name, node, start of the text) of the log lines that mark the phases of a launch.
_MARKS = (('first_step', 'vbi_bridge', 'all trucks registered'),
          ('last_step', 'vbi_bridge', 'finished '),
          ('closed', 'vbi_recorder', 'recording closed'))


#: What the recorder's closing line says of its end (s after the end of the run, and the close).
_RECORDER_TIMES = {'bridge_done': r'bridge done (\d+\.\d+) s',
                   'nodes_left': r'nodes left (\d+\.\d+) s',
                   'closing': r'closing took (\d+\.\d+) s'}


def _marks(stderr):
    """Return the epoch s of the phase marks found in the nodes' log lines."""
    out = {}
    for line in stderr.splitlines():
        hit = _LOG_LINE.match(line.strip())
        if hit is None:
            continue
        if hit.group(2) == 'vbi_recorder' and hit.group(3).startswith('recording closed'):
            for key, pattern in _RECORDER_TIMES.items():
                found = re.search(pattern, hit.group(3))
                if found:
                    out[key] = float(found.group(1))
        for name, node, head in _MARKS:
            if hit.group(2) == node and hit.group(3).startswith(head) and name not in out:
                out[name] = float(hit.group(1))
    return out


def _launch_wall(record, tmp):
    """Return the wall times (s) of a lockstep case-study launch: whole, run, phases, CPU."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', str(100 + (os.getpid() + 53) % 101))
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--json']
    if record:
        cmd += ['--record', str(Path(tmp) / 'overhead.mcap')]
    t0_epoch = time.time()
    t0 = time.perf_counter()
    out = subprocess.run(['timeout', '-k', '5', '300'] + cmd, env=env, capture_output=True,
                         text=True)
    wall = time.perf_counter() - t0
    t1_epoch = t0_epoch + wall
    if out.returncode != 0:
        tail = out.stderr.strip().splitlines()[-3:]
        sys.stderr.write(f'launch{" --record" if record else ""} failed (exit '
                         f'{out.returncode}): {" | ".join(tail)}\n')
        return None
    result = json.loads(out.stdout)
    twin = result['twin']
    res = {'wall': wall, 'run': float(result['wall_s']),
           'cpu_s': {k: v.get('cpu_s') for k, v in twin['nodes'].items()}}
    res['warnings'] = [line for line in out.stderr.splitlines() if line.startswith('[WARN]')]
    mk = _marks(out.stderr)
    if 'first_step' in mk and 'last_step' in mk:
        res.update(start=mk['first_step'] - t0_epoch, run_log=mk['last_step'] - mk['first_step'],
                   end=t1_epoch - mk['last_step'])
        if 'closed' in mk:
            res['closed'] = mk['closed'] - mk['last_step']
        res.update({k: mk[k] for k in _RECORDER_TIMES if k in mk})
    return res


def bench_record_overhead(tmp, pairs=3):
    """Lockstep case study with and without recording, alternating pairs; median ratios."""
    plain, rec, failed = [], [], 0
    load = [os.getloadavg()[0]]
    for _ in range(pairs):
        a, b = _launch_wall(False, tmp), _launch_wall(True, tmp)
        if a is None or b is None:           # a failed launch drops its pair
            failed += 1
            continue
        plain.append(a)
        rec.append(b)
    load.append(os.getloadavg()[0])
    if not plain:
        raise RuntimeError('every launch pair failed')
    pw, rw = np.array([a['wall'] for a in plain]), np.array([b['wall'] for b in rec])
    pr, rr = np.array([a['run'] for a in plain]), np.array([b['run'] for b in rec])

    def phases(runs):
        keys = ('start', 'run_log', 'end', 'closed') + tuple(_RECORDER_TIMES)
        return {k: [r[k] for r in runs if k in r] for k in keys}

    def cpu(runs):
        names = sorted({n for r in runs for n in r['cpu_s']})
        return {n: [r['cpu_s'][n] for r in runs if r['cpu_s'].get(n) is not None]
                for n in names}

    return {'pairs': len(plain), 'failed_pairs': failed, 'load_average_1min': load,
            'launch_plain_s': pw.tolist(), 'launch_record_s': rw.tolist(),
            'run_plain_s': pr.tolist(), 'run_record_s': rr.tolist(),
            'phases_plain_s': phases(plain), 'phases_record_s': phases(rec),
            'cpu_plain_s': cpu(plain), 'cpu_record_s': cpu(rec),
            'warnings': [r['warnings'] for r in plain + rec if r['warnings']],
            'launch_ratio': float(np.median(rw / pw)),
            'run_ratio': float(np.median(rr / pr))}


def main(argv=None):
    """Run the benchmarks and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--seconds', type=float, default=60.0, help='session length (sim s)')
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    ap.add_argument('--no-launch', action='store_true',
                    help='skip the recording overhead on the launched lockstep twin')
    ap.add_argument('--launch-only', action='store_true',
                    help='only the recording overhead on the launched lockstep twin')
    ap.add_argument('--pairs', type=int, default=3,
                    help='launches with and without --record, alternating (default 3)')
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        write = {} if args.launch_only else bench_write(tmp)
        conv = None if args.launch_only else bench_to_rrd(tmp, args.seconds)
        over = None if args.no_launch else bench_record_overhead(tmp, args.pairs)
    if args.json:
        sys.stdout.write(json.dumps({'write': write, 'to_rrd': conv, 'record_overhead': over},
                                    indent=2) + '\n')
        return 0
    sys.stdout.write('MCAP write cost per message (pre-encoded CDR, zstd chunks, 1 s bound)\n')
    for label, r in write.items():
        sys.stdout.write(f'  {label:46s} {r["bytes"]:5d} B  write {r["write_us"]:6.2f} us  '
                         f'(encode with mcap_ros2 {r["encode_us"]:6.1f} us)  '
                         f'{r["file_bytes_per_msg"]:6.1f} B/msg on disk\n')
    if conv:
        sys.stdout.write(
            f'to-rrd of a {conv["sim_seconds"]:.1f} s session ({conv["messages"]} messages, '
            f'{conv["mcap_bytes"] / 1e6:.1f} MB MCAP -> {conv["rrd_bytes"] / 1e6:.1f} MB rrd):'
            f' {conv["to_rrd_s"]:.2f} s (limit 10 s: '
            f'{"OK" if conv["to_rrd_s"] < 10.0 else "TOO SLOW"})\n')
    if over:
        med = (lambda key: float(np.median(over[key])))
        sys.stdout.write(
            f'lockstep case study, {over["pairs"]} alternating pairs, medians: whole launch '
            f'{med("launch_plain_s"):.2f} s without, {med("launch_record_s"):.2f} s with '
            f'--record -> x{over["launch_ratio"]:.2f} (target about x1.1: '
            f'{"OK" if over["launch_ratio"] <= 1.2 else "TOO SLOW"}); the bridge\'s run '
            f'{med("run_plain_s"):.2f} s vs {med("run_record_s"):.2f} s -> '
            f'x{over["run_ratio"]:.2f}\n')
        load = over['load_average_1min']
        sys.stdout.write(f'  load average (1 min) {load[0]:.2f} before, {load[1]:.2f} after\n')
        for what in ('plain', 'record'):
            ph = {k: float(np.median(v)) for k, v in over[f'phases_{what}_s'].items() if v}
            cpu = {k: float(np.median(v)) for k, v in over[f'cpu_{what}_s'].items() if v}
            sys.stdout.write(
                f'  {what:6s} medians: start {ph.get("start", float("nan")):.2f} s, run '
                f'{ph.get("run_log", float("nan")):.2f} s, end {ph.get("end", float("nan")):.2f}'
                f' s' + (f' (recording closed {ph["closed"]:.2f} s after the last step)'
                         if 'closed' in ph else '')
                + ''.join(f', {k} {ph[k]:.2f} s' for k in _RECORDER_TIMES if k in ph)
                + '; CPU s '
                + ', '.join(f'{k} {v:.2f}' for k, v in cpu.items()) + '\n')
    return 0 if conv is None or conv['to_rrd_s'] < 10.0 else 1


if __name__ == '__main__':
    sys.exit(main())
