"""
The recorder node's end of run, in memory, and how the launcher plans and supervises it.

:class:`vbi_twin.nodes.run_end.RunEnd` is fed the node names on the graph, the bridge's state
and the idle time, as the recorder's poll does; no ROS graph, no process.
"""

import argparse
from pathlib import Path

import pytest

from vbi_twin.commands import launch
from vbi_twin.commands.launch import NodeSpec, plan_nodes, RECORDER, supervise
from vbi_twin.commands.launch_result import collect_result
from vbi_twin.core.config import VbiConfig
from vbi_twin.nodes.run_end import COMPLETE, EndRule, RunEnd, TIMED_OUT

TWIN = ['vbi_bridge', 'vbi_truck_0', 'vbi_truck_1', 'vbi_monitor', 'vbi_recorder']


def test_nothing_ends_before_the_bridge_was_seen():
    end = RunEnd(EndRule(settle_s=0.25, timeout_s=5.0))
    for now in (0.0, 10.0, 100.0):                  # a recorder started first: no timeout
        assert end.update(now, ['vbi_recorder', 'other_node'], idle_s=now) is None
    assert end.t_over is None


def test_the_recording_waits_for_every_node_then_settles():
    end = RunEnd(EndRule(settle_s=0.25, timeout_s=30.0))
    assert end.update(0.0, TWIN, 0.0) is None
    end.bridge_state('running')
    assert end.update(1.0, TWIN, 5.0) is None        # running, however idle
    end.bridge_state('finished')
    assert end.update(2.0, TWIN, 5.0) is None        # the trucks and the monitor are still here
    assert end.update(2.1, ['vbi_bridge', 'vbi_monitor', 'vbi_recorder'], 5.0) is None
    # the monitor left: the bridge said 'finished', so it may still be on the graph
    assert end.update(2.2, ['vbi_bridge', 'vbi_recorder'], 0.1) is None   # still arriving
    assert end.update(2.3, ['vbi_bridge', 'vbi_recorder'], 0.25) == COMPLETE


def test_a_bridge_that_left_without_a_final_status_ends_the_run():
    end = RunEnd(EndRule(settle_s=0.5, timeout_s=30.0))
    assert end.update(0.0, TWIN, 0.0) is None
    assert end.update(1.0, ['vbi_truck_0', 'vbi_monitor'], 1.0) is None
    assert end.t_over == 1.0                         # over from the bridge's departure
    assert end.update(1.5, ['vbi_recorder'], 0.4) is None
    assert end.update(1.6, ['vbi_recorder'], 0.5) == COMPLETE


def test_a_bridge_still_there_without_a_final_status_holds_the_recording():
    end = RunEnd(EndRule(settle_s=0.1, timeout_s=30.0))
    assert end.update(0.0, TWIN, 0.0) is None
    assert end.update(1.0, ['vbi_bridge'], 10.0) is None       # nobody said the run is over


def test_the_monitors_periodic_status_cannot_hold_the_end_once_it_left():
    """Messages every 0.15 s while the monitor is there; once it left, the end comes."""
    end = RunEnd(EndRule(settle_s=0.3, timeout_s=30.0))
    end.update(0.0, TWIN, 0.0)
    end.bridge_state('finished')
    now, verdict = 0.0, None
    while now < 3.0 and verdict is None:             # the monitor stays 2 s, publishing
        now += 0.05
        left = now >= 2.0
        idle = (now - 2.0) if left else now % 0.15
        verdict = end.update(now, ['vbi_recorder'] if left else ['vbi_monitor'], idle)
    assert verdict == COMPLETE and 2.3 - 1e-9 <= now <= 2.36


def test_a_node_that_stays_times_the_recording_out():
    end = RunEnd(EndRule(settle_s=0.1, timeout_s=5.0))
    end.update(0.0, TWIN, 0.0)
    end.bridge_state('failed')
    assert end.update(1.0, ['vbi_truck_1'], 9.0) is None
    assert end.update(5.99, ['vbi_truck_1'], 9.0) is None
    assert end.update(6.0, ['vbi_truck_1'], 9.0) == TIMED_OUT
    assert end.waiting_for(['vbi_truck_1', 'vbi_recorder', 'x']) == 'vbi_truck_1'


def test_only_final_bridge_states_count():
    end = RunEnd()
    for state in ('', 'running', 'waiting'):
        end.bridge_state(state)
    assert end.bridge_final == ''
    end.bridge_state('failed')
    end.bridge_state('finished')
    assert end.bridge_final == 'failed'


@pytest.mark.parametrize('field', ['settle_s', 'timeout_s'])
def test_end_rule_refuses_negative_or_nan_times(field):
    for bad in (-1.0, float('nan')):
        with pytest.raises(ValueError, match=field):
            EndRule(**{field: bad})


# --- the launcher ------------------------------------------------------------------------------
def _args(**kw):
    base = dict(trucks=1, rate=1.0, truck_timeout=1.0, start_timeout=5.0, impact_limit=1.33,
                kill_timeout=1.0, stall_timeout=5.0, executor='single', mode='lockstep',
                out=None, record=None, rrd=None, timeout=0.0, quiet=True, domain_id=None,
                discovery='LOCALHOST')
    base.update(kw)
    return argparse.Namespace(**base)


def test_the_recorder_is_planned_only_with_record_or_rrd(tmp_path):
    cfg = VbiConfig()
    assert RECORDER not in [s.name for s in plan_nodes(cfg, _args(), tmp_path)]
    nodes = plan_nodes(cfg, _args(record='run.mcap', rrd='run.rrd'), tmp_path)
    assert [s.name for s in nodes] == ['vbi_bridge', 'vbi_truck_0', 'vbi_monitor', RECORDER]
    rec = nodes[-1]
    assert rec.module == 'recorder_node' and rec.settings['nice'] == launch.RECORDER_NICE
    assert rec.settings['mcap'] == str(Path('run.mcap').resolve())
    assert rec.settings['rerun'] == str(Path('run.rrd').resolve())
    assert 'sinks' not in nodes[2].settings
    assert nodes[0].settings['wait_for_recorders'] == 1
    # /vbi/steps: the monitor's reader and the recorder's, so the monitor misses no block
    assert nodes[0].settings['wait_for_subscribers'] == 2
    assert plan_nodes(cfg, _args(), tmp_path)[0].settings['wait_for_subscribers'] == 1
    only_rrd = plan_nodes(cfg, _args(rrd='run.rrd'), tmp_path)[-1]
    assert only_rrd.settings['mcap'] == '' and only_rrd.settings['rerun'].endswith('run.rrd')


class _Proc:
    """Stands in for a node process that exits with ``code`` after ``polls`` polls."""

    def __init__(self, code, polls=0):
        self.code, self.polls, self.returncode = code, polls, None

    def poll(self):
        if self.polls > 0:
            self.polls -= 1
            return None
        self.returncode = self.code
        return self.code

    def wait(self, timeout=None):
        return self.poll()


class _NoStop:
    signum = 0


def _nodes(tmp_path, recorder_code, recorder_polls=0):
    out = []
    for name, module, code, polls in (('vbi_bridge', 'bridge_node', 0, 0),
                                      ('vbi_truck_0', 'truck_node', 0, 0),
                                      ('vbi_monitor', 'monitor_node', 0, 0),
                                      (RECORDER, 'recorder_node', recorder_code,
                                       recorder_polls)):
        spec = NodeSpec(name, module, {'heartbeat_file': str(tmp_path / f'{name}.alive')},
                        str(tmp_path / f'{name}.json'))
        spec.proc = _Proc(code, polls)
        out.append(spec)
    return out


def test_a_recorder_that_dies_fails_the_run(tmp_path, monkeypatch):
    monkeypatch.setattr(launch.time, 'sleep', lambda s: None)
    rc, reason = supervise(_nodes(tmp_path, 1), _args(), _NoStop())
    assert rc == 1 and 'recorder node failed (exit code 1)' in reason


def test_the_run_ends_when_the_recorder_has_finished(tmp_path, monkeypatch):
    monkeypatch.setattr(launch.time, 'sleep', lambda s: None)
    nodes = _nodes(tmp_path, 0, recorder_polls=5)
    assert supervise(nodes, _args(), _NoStop()) == (0, 'finished')
    assert nodes[-1].proc.polls == 0                 # it was waited for


def test_the_result_has_the_recorders_messages_per_topic(tmp_path):
    nodes = plan_nodes(VbiConfig(), _args(record=str(tmp_path / 'r.mcap')), tmp_path)
    Path(nodes[-1].result_file).write_text(
        '{"messages": {"/vbi/axles": 2701, "/clock": 136}, "end": "complete"}')
    res = collect_result(VbiConfig(), nodes, _args(), 0, 'finished')
    rec = res['twin']['recorder']
    assert rec['path'] == str(tmp_path / 'r.mcap') and rec['rrd'] is None
    assert rec['messages'] == {'/vbi/axles': 2701, '/clock': 136} and rec['end'] == 'complete'
    assert collect_result(VbiConfig(), nodes[:-1], _args(), 0, 'x')['twin']['recorder'] is None


def test_the_end_of_run_rule_is_ros_free():
    text = Path(__file__).resolve().parents[1].joinpath(
        'vbi_twin', 'nodes', 'run_end.py').read_text()
    assert 'rclpy' not in text and 'import ros' not in text
