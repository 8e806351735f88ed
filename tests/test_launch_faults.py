"""
``vbi-twin launch``: bad options end before a node starts; the end of a run is judged.

Nothing here starts a ROS process: the launcher's node start is replaced by one that fails
the test, so a check that comes too late shows as a started node.
"""

import os
import subprocess

import pytest

from vbi_twin import cli
from vbi_twin.commands import launch
from vbi_twin.commands.launch_checks import (clean_stale_run_dirs, make_run_dir, OWNER_FILE,
                                             RUN_DIR_PREFIX)
from vbi_twin.commands.launch_result import print_text, verdict


@pytest.fixture
def no_start(monkeypatch):
    """Make starting a node (and compiling the kernels for it) a test failure."""
    def start(*args, **kwargs):
        raise AssertionError('a node was started')
    monkeypatch.setattr(launch, 'start_node', start)
    monkeypatch.setattr(launch, 'warm_kernels', lambda cfg, args: None)


def bad_options(tmp):
    a_file = tmp / 'a_file.txt'
    a_file.write_text('x')
    locked = tmp / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    return [
        ['--record', str(tmp)],                      # a directory
        ['--record', str(a_file / 'run.mcap')],      # under a file
        ['--rrd', str(tmp)],
        ['--rrd', str(tmp / 'run.mcap')],            # not an .rrd name
        ['--crossings', str(tmp)],
        ['--out', str(a_file)],                      # a file for a directory
        ['--timeout', '-1'],
        ['--timeout', 'nan'],
        ['--rate', 'nan'],
        ['--kill-timeout', '-1'],
        ['--stall-timeout', 'inf'],
        ['--duration', '-3'],
        ['--slots', '0'],
    ] + ([] if os.geteuid() == 0 else [
        ['--record', str(locked / 'run.mcap')],      # an unwritable place
        ['--out', str(locked / 'out')]])


def test_bad_options_and_output_paths_end_before_any_node_starts(tmp_path, capsys, no_start):
    for argv in bad_options(tmp_path):
        rc = cli.main(['launch', *argv])
        err = capsys.readouterr().err
        assert rc == 2, (argv, err)
        lines = err.strip().splitlines()
        head = 'vbi-twin: configuration error: ' + argv[0]
        assert len(lines) == 1 and lines[0].startswith(head), (argv, err)
    (tmp_path / 'locked').chmod(0o700)


def test_good_output_paths_pass_the_checks(tmp_path, capsys, no_start):
    argv = ['launch', '--record', str(tmp_path / 'new' / 'run.mcap'),
            '--rrd', str(tmp_path / 'run.rrd'), '--crossings', str(tmp_path / 'c.csv'),
            '--out', str(tmp_path / 'hist'), '--timeout', '0']
    with pytest.raises(AssertionError, match='a node was started'):
        cli.main(argv)


# --- the verdict on a finished run ---------------------------------------------------------
GOOD = {'steps': 2894, 'impact_factor': 1.04, 'complete': True, 'problems': []}


def test_finished_run_with_a_complete_result_is_a_success():
    assert verdict(0, 'finished', GOOD) == (0, 'finished')


def test_finished_run_with_an_incomplete_or_empty_result_fails_and_says_why():
    rc, why = verdict(0, 'finished', {**GOOD, 'complete': False,
                                      'problems': ['truck truck_a dropped after step 900']})
    assert rc == 1
    assert why == 'finished, but the result is incomplete: truck truck_a dropped after step 900'
    rc, why = verdict(0, 'finished', {**GOOD, 'steps': 0, 'impact_factor': None,
                                      'complete': False,
                                      'problems': ['no step received on /vbi/steps']})
    assert rc == 1
    assert why == 'finished, but the result is empty: no step received on /vbi/steps'
    rc, why = verdict(0, 'finished', {**GOOD, 'impact_factor': None})
    assert rc == 1 and why.startswith('finished, but the result is empty: ')
    assert verdict(0, 'finished', {}) == (1, 'finished, but the monitor wrote no result')
    # a failure stays what the supervisor said
    assert verdict(143, 'interrupted by SIGTERM: stopping the nodes', {}) == (
        143, 'interrupted by SIGTERM: stopping the nodes')


# --- the private run directory -------------------------------------------------------------
def test_run_dirs_of_launchers_that_are_gone_are_removed_at_the_next_start(tmp_path):
    gone = subprocess.Popen(['true'])
    gone.wait()
    stale = tmp_path / f'{RUN_DIR_PREFIX}stale'
    stale.mkdir()
    (stale / 'log').mkdir()
    (stale / OWNER_FILE).write_text(f'{gone.pid} 12345\n')
    reused = tmp_path / f'{RUN_DIR_PREFIX}reused'       # a live pid, another start time
    reused.mkdir()
    (reused / OWNER_FILE).write_text(f'{os.getppid()} 1\n')
    foreign = tmp_path / f'{RUN_DIR_PREFIX}foreign'     # no owner file: left alone
    foreign.mkdir()
    mine = make_run_dir(tmp_path)
    assert mine.is_dir() and mine.name.startswith(RUN_DIR_PREFIX)
    assert (mine / OWNER_FILE).read_text().split()[0] == str(os.getpid())
    assert not stale.exists() and not reused.exists() and foreign.is_dir()
    # a live launcher's directory stays (this process: its start time matches)
    assert clean_stale_run_dirs(tmp_path) == 0 and mine.is_dir()


def test_text_result_of_a_stopped_run_prints_without_a_traceback(capsys):
    nothing = {'median': None, 'p99': None, 'max': None, 'n': 0}
    res = {'impact_factor': 1.03, 'impact_factor_moment': None, 'deck_midspan_min_m': -0.002,
           't_deck_midspan_min_s': 1.2, 'deck_midspan_static_min_m': -0.0019,
           'contact_force_min_N': 1e5, 'contact_force_max_N': 2e5, 'lift_off': False,
           'steps': 900, 'wall_s': 2.5,
           'twin': {'mode': 'realtime', 'status': 'interrupted by SIGINT: stopping the nodes',
                    'complete': False, 'realtime_factor': None, 'round_trip_ms': nothing,
                    'lag_ms': nothing, 'exchange_lag_ms': nothing, 'steps_per_exchange': 20,
                    'steps_exchanged': 880, 'dropped': [], 'rejected': {},
                    'crossings': [{'index': 0, 'start_s': 0.2, 'end_s': 0.9,
                                   'impact_factor': None, 'vehicles': ['truck'],
                                   'complete': False, 'applied_end_s': 0.9,
                                   'incomplete_reason': 'the run ended during the crossing'}]}}
    print_text(res, 1.33)
    out = capsys.readouterr().out
    assert 'crossing 0: 0.200 .. 0.900 s, 1+IM n/a (truck) INCOMPLETE (the run ended during the ' \
        'crossing; 1+IM up to 0.900 s)' in out
    assert 'x real time' in out and out.rstrip().endswith(
        'status: interrupted by SIGINT: stopping the nodes (incomplete)')
