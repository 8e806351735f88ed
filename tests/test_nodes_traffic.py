"""
The live twin runs traffic: feed files through ``vbi-twin launch --traffic`` and a live topic.

Every node is a real process (LOCALHOST discovery, the session's ROS domain).  The per-crossing
1+IM of the launched twin must equal the in-process traffic stream of the same vehicles (the
same scheme: blocks of one step, the staggered scheme), bad records are skipped and counted,
and a second run (``--runs 2``) replays a feed file to the same results.  What the truck's
protocol machine does with the slots is tested in memory (tests/test_protocol_truck.py, across
a reset tests/test_traffic_restart.py).
"""

import csv
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import textwrap

import pytest

from vbi_twin.core.stream import TrafficStream
from vbi_twin.core.traffic import vehicles_from_records
from vbi_twin.io.config_files import load_config
from vbi_twin.io.traffic import read_feed

ROOT = Path(__file__).resolve().parents[1]
CASE = str(ROOT / 'config' / 'la_son_tuy_loan.yaml')
SAMPLE = ROOT / 'config' / 'traffic' / 'sample_wim.csv'


def small_feed(path, n, extra=()):
    """Write the first ``n`` records of the sample feed (plus ``extra`` lines) to ``path``."""
    lines = [ln for ln in SAMPLE.read_text().splitlines() if not ln.startswith('#')]
    path.write_text('\n'.join(lines[:n + 1] + list(extra)) + '\n')
    return path


def launch(args, domain, timeout=240):
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--json', '--domain-id', str(domain),
           '--log-level', 'warn', '--config', CASE, *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    try:
        return proc.returncode, json.loads(proc.stdout), proc.stderr
    except ValueError:
        return proc.returncode, None, proc.stderr


def test_feed_file_crossings_equal_the_in_process_stream(ros_domain_id, tmp_path):
    # two bad lines: a missing load, and a time before the previous record
    feed = small_feed(tmp_path / 'feed.csv', 4, ['30.0,1,90.0,9,,5.0', '1.0,1,90.0,5,40;60,4.5'])
    out_csv = tmp_path / 'crossings.csv'
    # the default coupling on both sides: blocks of solver.block_steps = 20 steps
    rc, res, err = launch(['--traffic', str(feed), '--crossings', str(out_csv)], ros_domain_id)
    assert rc == 0, err[-3000:]
    tw = res['twin']
    ref = list(TrafficStream(load_config(CASE),
                             vehicles_from_records(read_feed(feed)), engine='step'))
    assert len(ref) == 4
    got = tw['crossings']
    assert [c['vehicles'] for c in got] == [sorted(r.vehicles) for r in ref]
    for c, r in zip(got, ref):
        assert c['impact_factor'] == pytest.approx(r.impact_factor, rel=1e-9)
        assert c['impact_factor_moment'] == pytest.approx(r.impact_factor_moment, rel=1e-9)
        assert c['contact_force_min_N'] == pytest.approx(r.contact_force_min_N, rel=1e-9)
        assert c['complete']
    # the CSV summary: one row per crossing, written by the monitor as they end
    with open(out_csv, newline='') as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r['impact_factor']) for r in rows] == [c['impact_factor'] for c in got]
    assert [r['run'] for r in rows] == ['1'] * len(got)         # one run (no vbi/reset)
    assert [r['exceeds_limit'] == 'True' for r in rows] == [c['impact_factor'] > 1.33
                                                            for c in got]
    # the feed counters (also on /diagnostics): 4 accepted, 2 rejected with their reasons
    traffic = tw['traffic']
    assert traffic['feed/accepted'] == 4 and traffic['feed/rejected'] == 2
    assert traffic['feed/rejected/missing'] == 1 and traffic['feed/rejected/time'] == 1
    assert traffic['traffic/admitted'] == 4 and traffic['traffic/departed'] == 4
    assert traffic['traffic/no_slot'] == 0
    # nobody on the corridor between vehicles: those steps needed no exchange
    assert tw['steps_exchanged'] < res['steps']


def test_a_feed_file_runs_again_after_a_reset(ros_domain_id, tmp_path):
    """``--runs 2``: run 2 replays the feed from its start and gives run 1's results exactly."""
    import numpy as np
    feed = tmp_path / 'feed.csv'
    feed.write_text('time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m\n'
                    '0.0,1,90.0,5,30;60,4.5\n0.4,2,80.0,9,40;60;60;55;55,5.2;1.3;9.4;1.2\n')
    out_csv = tmp_path / 'crossings.csv'
    rc, res, err = launch(['--traffic', str(feed), '--runs', '2', '--crossings', str(out_csv),
                           '--out', str(tmp_path), '--set', 'solver.free_vibration=0.2'],
                          ros_domain_id)
    assert rc == 0, err[-3000:]
    first, second = res['runs']
    assert (first['run'], second['run']) == (1, 2)
    assert first['complete'] and second['complete'], res['runs']
    assert first['crossings'] and second['crossings'] == first['crossings']
    names = sorted(v.name for v in vehicles_from_records(read_feed(feed)))
    assert sorted(n for c in second['crossings'] for n in c['vehicles']) == names
    assert second['impact_factor'] == first['impact_factor']
    h1, h2 = np.load(tmp_path / 'histories.npz'), np.load(tmp_path / 'run2' / 'histories.npz')
    assert len(h1['t']) == len(h2['t']) > 1000
    for key in ('deck_mid', 'deck_mid_static', 'contact_force', 'x'):     # (NaN: parked)
        assert np.array_equal(h1[key], h2[key], equal_nan=True), key
    with open(out_csv, newline='') as fh:
        rows = list(csv.DictReader(fh))
    assert [r['run'] for r in rows] == ['1'] * len(first['crossings']) + ['2'] * len(
        second['crossings'])
    # the counters are the last run's: the feed once, not twice
    traffic = res['twin']['traffic']
    assert traffic['feed/accepted'] == 2 and traffic['traffic/admitted'] == 2
    assert traffic['traffic/departed'] == 2 and traffic['traffic/dropped_at_reset'] == 0


def test_rigid_slot_vehicles_publish_their_bodies_live(ros_domain_id, tmp_path):
    """WIM records built as rigid bodies: the slots' state topics carry bounce and pitch."""
    from vbi_twin.io.mcap_rosbag2 import Recording
    feed = small_feed(tmp_path / 'feed.csv', 2)
    out = tmp_path / 'run.mcap'
    rc, res, err = launch(['--traffic', str(feed), '--vehicle-model', 'rigid', '--record',
                           str(out)], ros_domain_id)
    assert rc == 0 and res['twin']['complete'], err[-3000:]
    rec = Recording(out)
    topics = [t for t in rec.topics if t.startswith('/vbi/trucks/slot') and
              t.endswith('/state') and rec.topics[t].message_count]
    assert topics, sorted(rec.topics)
    pitched = 0
    for topic in topics:
        dec = rec.decoder(topic)
        for raw in rec.messages([topic]):
            msg = dec(raw.data)
            slot = topic.split('/')[3]
            names = list(msg.name)
            assert len(msg.position) == len(names) and all(map(math.isfinite, msg.position))
            if f'{slot}/body0/pitch' in names:
                pitched += abs(msg.position[names.index(f'{slot}/body0/pitch')]) > 0.0
    assert pitched > 10
    # the announcements carry each vehicle's body of each axle (none for a sprung mass)
    dec = rec.decoder('/vbi/traffic/vehicles')
    anns = [json.loads(dec(raw.data).data) for raw in rec.messages(['/vbi/traffic/vehicles'])]
    assert 'tractor_semitrailer' in [a['model'] for a in anns]
    for a in anns:
        of = a['axle_bodies']
        if a['model'] == 'sprung_mass':
            assert of == [] and a['body_x_cg'] == []
            continue
        assert len(of) == len(a['loads_N']) and of[0] == 0 and of == sorted(of)
        assert len(a['body_x_cg']) == of[-1] + 1 == len(a['hinges']) + 1
        assert of[-1] == (a['model'] == 'tractor_semitrailer')
    # and vbi-twin to-rrd draws the slots' bodies from them
    from tests.helpers import run_cli
    code, out, err = run_cli('to-rrd', str(rec.path), str(tmp_path / 'run.rrd'), '--json')
    assert code == 0, err
    used = json.loads(out)['used']
    assert any(used.get(t) == 'bodies' for t in topics), used


PUBLISHER = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('wim_station')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    pub = node.create_publisher(String, sys.argv[1], qos)
    deadline = time.monotonic() + 60
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    for line in sys.argv[2:]:
        pub.publish(String(data=line))
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
''')


def test_live_topic_source(ros_domain_id, tmp_path):
    script = tmp_path / 'wim.py'
    script.write_text(PUBLISHER)
    records = ['0.0,1,90.0,9,40.0;60.0;60.0;55.0;55.0,5.2;1.3;9.4;1.2',
               'not,a,record',
               '0.5,2,80.0,5,30.0;60.0,4.5']
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    station = subprocess.Popen([sys.executable, str(script), '/vbi/traffic/records', *records],
                               env=env)
    try:
        rc, res, err = launch(['--traffic-topic', '--duration', '10', '--slots', '3',
                               '--mode', 'realtime', '--rate', '2'], ros_domain_id)
        station.wait(timeout=60)
    finally:
        if station.poll() is None:
            station.kill()
            station.wait()
    assert rc == 0, err[-3000:]
    tw = res['twin']
    traffic = tw['traffic']
    assert traffic['feed/accepted'] == 2 and traffic['feed/rejected'] == 1
    assert traffic['traffic/admitted'] == 2
    names = sorted(n for c in tw['crossings'] for n in c['vehicles'])
    assert len(names) == 2 and all(not n.startswith('slot') for n in names), tw['crossings']
    assert all(1.0 < c['impact_factor'] < 2.0 for c in tw['crossings'])


def test_traffic_options_are_checked(tmp_path):
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--config', CASE]
    for args, word in ((['--traffic', str(tmp_path / 'none.csv')], '--traffic'),
                       (['--traffic-topic'], '--duration'),
                       (['--traffic', str(SAMPLE), '--trucks', '2'], '--trucks')):
        proc = subprocess.run(cmd + args, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert word in proc.stderr
