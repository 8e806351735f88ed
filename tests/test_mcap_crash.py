"""
Crash safety of the MCAP writer: a recording process killed with SIGKILL loses at most 1 s.

A child process writes messages at about 1 kHz (log time running 1x or 5x the wall clock, as in
real-time and lockstep runs) and is killed with SIGKILL; :func:`recover` must return every
message up to at most the last second before the kill, without gaps.  A child that stops
writing keeps nothing unflushed for long (the background flush), and SIGTERM/SIGINT finish the
file when the owner closes the writer on them.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from vbi_twin.io.mcap_rosbag2 import Recording, recover

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import signal, sys, time
from vbi_twin.io.mcap_rosbag2 import Rosbag2McapWriter, cdr_encoder, close_on_signals
path, mode, speed = sys.argv[1], sys.argv[2], float(sys.argv[3])
enc = cdr_encoder('std_msgs/msg/Float64MultiArray')
w = Rosbag2McapWriter(path, flush_interval_s=1.0)
w.add_topic('/k', 'std_msgs/msg/Float64MultiArray')
if mode == 'signals':
    # as started from a terminal (a shell's background job, e.g. CI, inherits SIGINT ignored)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    close_on_signals(w)
if mode == 'ignored':
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    close_on_signals(w)
t0 = time.time()
k = 0
print('ready', flush=True)
try:
    while True:
        wall = time.time()
        log_ns = int(t0 * 1e9) + int((wall - t0) * speed * 1e9)
        msg = {'layout': {'dim': [], 'data_offset': 0}, 'data': [float(k), wall]}
        w.write('/k', enc(msg), log_ns)
        k += 1
        if mode == 'burst' and k == 500:
            print('burst done', flush=True)
            time.sleep(3600)
        time.sleep(0.001)
except KeyboardInterrupt:
    sys.exit(130)
'''


def _env():
    env = dict(os.environ)
    env.setdefault('AMENT_PREFIX_PATH', str(ROOT / '.venv'))
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _start(path, mode, speed=1.0):
    p = subprocess.Popen([sys.executable, '-c', CHILD, str(path), mode, str(speed)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                         start_new_session=True)
    line = p.stdout.readline()
    if line.strip() != 'ready':
        p.kill()
        pytest.fail('writer child did not start: ' + p.stderr.read())
    return p


def _decoded(path):
    rec = Recording(path)
    dec = rec.decoder('/k')
    return rec, [(m.log_time_ns, dec(m.data).data) for m in rec.messages()]


def test_sigkill_loses_at_most_one_second(tmp_path):
    speeds = (1.0, 5.0)                               # the two writers run side by side
    procs = [_start(tmp_path / f'killed{speed}.mcap', 'steady', speed) for speed in speeds]
    t_kill = {}
    try:
        time.sleep(3.2)
        for speed, p in zip(speeds, procs):
            t_kill[speed] = time.time()
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
    for speed in speeds:
        path = tmp_path / f'killed{speed}.mcap'
        broken = Recording(path)
        assert not broken.complete
        fixed = tmp_path / f'fixed{speed}.mcap'
        rep = recover(path, fixed)
        rec, msgs = _decoded(fixed)
        assert rec.complete and rep.messages == len(msgs) > 1000
        ks = [int(d[0]) for _, d in msgs]
        assert ks == list(range(len(ks))), 'recovered messages must be a gap-free prefix'
        log_last, (_, wall_last) = msgs[-1]
        lost_wall = t_kill[speed] - wall_last
        lost_log = lost_wall * speed
        print(f'speed {speed}: recovered {len(ks)} messages, lost the last {lost_wall:.3f} s '
              f'of wall time = {lost_log:.3f} s of log time')
        assert 0.0 <= lost_wall <= 1.0, speed
        assert lost_log <= 1.0, speed


def test_idle_writer_flushes_in_the_background(tmp_path):
    path = tmp_path / 'idle.mcap'
    p = _start(path, 'burst')
    try:
        assert p.stdout.readline().strip() == 'burst done'
        time.sleep(1.2)  # > flush interval: the background thread must have closed the chunk
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    rec = Recording(path)
    assert not rec.complete
    assert rec.report.messages == 500


@pytest.mark.parametrize('sig,code', [(signal.SIGTERM, 128 + 15), (signal.SIGINT, 130)])
def test_clean_stop_finishes_the_file(tmp_path, sig, code):
    from rosbags.highlevel import AnyReader
    path = tmp_path / 'stopped.mcap'
    p = _start(path, 'signals')
    try:
        time.sleep(0.5)
        os.kill(p.pid, sig)
        rc = p.wait(timeout=10)
        assert rc == code, p.stderr.read()[-3000:]
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    rec, msgs = _decoded(path)
    assert rec.complete, rec.report.describe()
    assert rec.rosbag2_metadata()['message_count'] == len(msgs) > 100
    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == len(msgs)


def test_an_ignored_sigint_stays_ignored_and_sigterm_still_finishes(tmp_path):
    """A writer whose process ignores SIGINT (a background job) keeps writing through it."""
    path = tmp_path / 'ignored.mcap'
    p = _start(path, 'ignored')
    try:
        time.sleep(0.5)
        os.kill(p.pid, signal.SIGINT)
        time.sleep(0.5)
        assert p.poll() is None, p.stderr.read()[-3000:]    # still recording
        os.kill(p.pid, signal.SIGTERM)
        rc = p.wait(timeout=10)
        assert rc == 128 + 15, p.stderr.read()[-3000:]
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    rec, msgs = _decoded(path)
    assert rec.complete, rec.report.describe()
    ks = [int(d[0]) for _, d in msgs]
    assert ks == list(range(len(ks))) and len(ks) > 200
