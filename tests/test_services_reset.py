"""
``vbi/reset`` and ``vbi/load_config`` on a live twin (lockstep, this machine only).

``vbi-twin launch --runs 2`` calls ``vbi/reset`` itself at the end of run 1: the second run's
1+IM and midspan history equal the first's exactly.  With ``--serve`` the test process calls
the services as a ROS 2 user does: files that do not load, bad values and a configuration that
changes the vehicles are refused with the reason (the twin keeps its configuration), a good
file is taken, and the run a reset then starts has the 1+IM of ``simulate()`` of that
configuration.
"""

import json
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import pytest

from test_services import Client
from vbi_twin.core.simulate import simulate
from vbi_twin.io.config_files import load_config

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
YANG = str(ROOT / 'config' / 'yang2004.yaml')
SETS = ['solver.free_vibration=0.2']
REL = 1e-9
STIFFER = '/**:\n  ros__parameters:\n    deck: {modulus: 4.0e10}\n'


def launch(domain, *more):
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--json', '--domain-id',
           str(domain), '--log-level', 'warn', '--config', YANG, '--set', SETS[0],
           '--start-timeout', '60', *more]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize('namespace', [None, 'north'])
def test_reset_gives_a_second_identical_run(ros_domain_id, tmp_path, namespace):
    more = ['--namespace', namespace] if namespace else []
    proc = launch(ros_domain_id, '--runs', '2', '--out', str(tmp_path), *more)
    out, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    res = json.loads(out)
    first, second = res['runs']
    assert (first['run'], second['run']) == (1, 2)
    assert first['complete'] and second['complete']
    assert second['impact_factor'] == first['impact_factor']
    assert res['impact_factor'] == second['impact_factor']
    h1, h2 = np.load(tmp_path / 'histories.npz'), np.load(tmp_path / 'run2' / 'histories.npz')
    assert len(h1['t']) == len(h2['t']) > 100
    for key in ('deck_mid', 'deck_moment', 'contact_force', 'x'):
        assert np.array_equal(h1[key], h2[key]), key
    ref = simulate(load_config(YANG, SETS)).summary()
    assert first['impact_factor'] == pytest.approx(ref['impact_factor'], rel=REL)


def _bridge_status(client):
    from diagnostic_msgs.msg import DiagnosticStatus
    from vbi_twin.nodes import messages as m
    seen = []
    client.node.create_subscription(DiagnosticStatus, '/vbi/bridge/status',
                                    lambda msg: seen.append(m.status_values(msg)),
                                    m.LATCHED_QOS)
    return seen


def _load(client, path):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    req = SetParameters.Request(parameters=[
        Parameter('config_file', value=str(path)).to_parameter_msg()])
    return client.call(SetParameters, '/vbi/load_config', req).results[0]


def test_load_config_changes_the_next_run(ros_domain_id, tmp_path):
    stiffer = tmp_path / 'stiffer.yaml'
    stiffer.write_text(STIFFER)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    deck: {modulus: -1.0}\n')
    other = tmp_path / 'other.yaml'
    other.write_text('/**:\n  ros__parameters:\n    vehicles:\n      names: [hl93]\n'
                     '      hl93: {preset: hl93}\n')
    proc = launch(ros_domain_id, '--serve', '--runs', '2')
    client = Client()
    try:
        seen = _bridge_status(client)
        end = time.monotonic() + 120.0
        while not (seen and seen[-1].get('state') == 'finished'):
            assert time.monotonic() < end and proc.poll() is None, 'run 1 did not end'
            client.spin(0.05)
        assert seen[-1]['hold'] == 'true' and seen[-1]['run'] == '1'
        for path, words in ((tmp_path / 'missing.yaml', 'missing.yaml'),
                            (bad, 'deck.modulus'), (other, 'vehicles of the running twin')):
            result = _load(client, path)
            assert not result.successful and 'refused' in result.reason, result.reason
            assert words in result.reason, result.reason
        # the same check through the parameter (ros2 param set /vbi_bridge config_file ...)
        result = client.set_parameter('vbi_bridge', 'config_file', str(bad))
        assert not result.successful and 'deck.modulus' in result.reason
        result = _load(client, stiffer)
        assert result.successful, result.reason
        assert 'vbi/reset starts a run with it' in result.reason
        answer = client.trigger('/vbi/reset')
        assert answer.success and 'run 2 starts at step 0' in answer.message, answer.message
        out, err = proc.communicate(timeout=120)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    first, second = json.loads(out)['runs']
    ref1 = simulate(load_config(YANG, SETS)).summary()
    ref2 = simulate(load_config([YANG, str(stiffer)], SETS)).summary()
    assert abs(ref2['impact_factor'] - ref1['impact_factor']) > 1e-4
    assert first['impact_factor'] == pytest.approx(ref1['impact_factor'], rel=REL)
    assert second['impact_factor'] == pytest.approx(ref2['impact_factor'], rel=REL)
    assert second['deck_midspan_min_m'] == pytest.approx(ref2['deck_midspan_min_m'], rel=REL)


def test_a_reset_part_way_starts_the_run_again(ros_domain_id):
    """Realtime: run 1 stopped part way (kept, incomplete); run 2 is the whole run."""
    from std_srvs.srv import Trigger
    proc = launch(ros_domain_id, '--serve', '--runs', '2', '--mode', 'realtime', '--rate', '1')
    client = Client()
    try:
        end = time.monotonic() + 90.0
        while not client.clock:
            assert time.monotonic() < end and proc.poll() is None, 'run 1 did not start'
            client.spin(0.05)
        reset = client.ready(Trigger, '/vbi/reset')      # (matched before it is needed)
        while client.clock[-1][1] < 0.8:
            assert time.monotonic() < end and proc.poll() is None, 'run 1 did not go on'
            client.spin(0.01)
        # on a loaded machine this process may see the bridge's /clock only a second or two
        # into the run: the reset then comes later than 0.8 s, but promptly after this time
        seen = client.clock[-1][1]
        answer = client.ask(reset, Trigger.Request())
        assert answer.success and '(running): run 2 starts at step 0' in answer.message
        out, err = proc.communicate(timeout=60)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    res = json.loads(out)
    first, second = res['runs']
    assert not first['complete'] and 0.8 <= first['steps'] * 1e-3 < seen + 0.5
    assert second['complete'] and second['steps'] == res['twin']['steps_planned']
    ref = simulate(load_config(YANG, SETS)).summary()
    assert second['impact_factor'] == pytest.approx(ref['impact_factor'], rel=REL)
    assert second['deck_midspan_min_m'] == pytest.approx(ref['deck_midspan_min_m'], rel=REL)
    assert sum(res['twin']['rejected'].values()) == 0
    assert sum(res['twin']['monitor_rejected'].values()) == 0
