"""``vbi-twin launch --record --rrd``: the recorder node writes what independent readers decode."""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

from rrd_helpers import read_rrd

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'yang2004.yaml'


def test_launch_records_every_step(tmp_path):
    rosbags_highlevel = pytest.importorskip('rosbags.highlevel')
    out = tmp_path / 'run.mcap'
    rrd = tmp_path / 'run.rrd'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(100 + (os.getpid() + 37) % 101),
               AMENT_PREFIX_PATH=os.environ.get('AMENT_PREFIX_PATH', sys.prefix))
    cmd = ['timeout', '-k', '5', '240', sys.executable, '-m', 'vbi_twin.cli', 'launch',
           '--config', str(CONFIG), '--set', 'solver.free_vibration=0.2', '--record', str(out),
           '--rrd', str(rrd), '--quiet', '--json']
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=260)
    assert proc.returncode == 0, proc.stderr[-2000:]
    steps = int(2.7 / 1e-3)
    counts = {}
    with rosbags_highlevel.AnyReader([out]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == '/vbi/axles':
                assert len(msg.position) == 1 and msg.effort[0] > 0.0
    assert counts.get('/vbi/axles', 0) >= 0.99 * steps
    assert counts.get('/vbi/axles/next', 0) >= 0.99 * steps
    # /clock once per exchange: a block of 20 steps (the launch's default coupling)
    assert counts.get('/clock', 0) >= 0.99 * steps / 20
    assert counts.get('/vbi/midspan', 0) >= 0.99 * steps
    # the monitor's outputs too, although the recorder is a process of its own
    assert counts.get('/vbi/impact_factor/crossing') == 1
    # the recorder node's result: what the file holds, a complete end, its process healthy
    twin = json.loads(proc.stdout)['twin']
    rec = twin['recorder']
    assert rec['path'] == str(out) and rec['rrd'] == str(rrd) and rec['end'] == 'complete'
    assert rec['messages'] == counts
    assert twin['nodes']['vbi_recorder']['exit_code'] == 0
    # the rerun output: the deck midspan decimated to 100 Hz of sim time
    d = read_rrd(rrd)
    assert len(d['/midspan/deck']['t']) >= 0.9 * 2.7 * 100
    assert rec['rerun_messages']['/vbi/midspan'] >= 0.99 * steps
