"""
A node the launcher finds hung is asked for its Python stacks before the nodes are stopped.

No ROS: the "node" is a child interpreter that registers the nodes' SIGUSR1 handler
(:func:`vbi_twin.nodes.stack_dump.enable_stack_dump`), writes a heartbeat once and then sleeps
in a function of a known name, its stderr in a file; :func:`supervise` must find it hung, the
file must then hold that function's frame, and the launcher's message must say where the
stacks are.  A child that does not catch SIGUSR1 (its default action kills) or that is stopped
is not asked.
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from vbi_twin.commands import launch_supervise
from vbi_twin.commands.launch_plan import NodeSpec
from vbi_twin.commands.launch_result import BRIDGE, MONITOR
from vbi_twin.commands.launch_supervise import _proc_signals, supervise

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import sys, time
from pathlib import Path
if sys.argv[2] == 'handler':
    from vbi_twin.nodes.stack_dump import enable_stack_dump
    assert enable_stack_dump()
def blocked_in_a_publish():
    Path(sys.argv[1]).write_text('step 2479\\n')
    time.sleep(120)
blocked_in_a_publish()
"""


class _NoStop:
    signum = 0


class _Alive:
    """A bridge process that keeps running (and has written no heartbeat: still starting)."""

    returncode = None
    pid = 0

    def poll(self):
        return None


def _args():
    return argparse.Namespace(start_timeout=60.0, stall_timeout=5.0, timeout=0.0, quiet=False)


def _hung_monitor(tmp_path, handler=True, name=MONITOR, age=30.0):
    """Start a fake node; return its spec (heartbeat made ``age`` s old) and its stderr file."""
    beat, log = tmp_path / f'{name}.alive', tmp_path / f'{name}.err'
    with open(log, 'w') as err:
        proc = subprocess.Popen([sys.executable, '-c', CHILD, str(beat),
                                 'handler' if handler else 'none'],
                                stdin=subprocess.DEVNULL, stderr=err,
                                env={**os.environ, 'PYTHONPATH': str(ROOT)})
    end = time.monotonic() + 30.0
    while not (beat.exists() and beat.read_text()):
        assert time.monotonic() < end and proc.poll() is None, 'the child did not start'
        time.sleep(0.02)
    old = time.time() - age
    os.utime(beat, (old, old))
    spec = NodeSpec(name, 'monitor_node', {'heartbeat_file': str(beat)}, '')
    spec.proc, spec.pid = proc, proc.pid
    return spec, log


def _supervise(monitor, tmp_path):
    bridge = NodeSpec(BRIDGE, 'bridge_node', {'heartbeat_file': str(tmp_path / 'b.alive')}, '')
    bridge.proc = _Alive()
    return supervise([bridge, monitor], _args(), _NoStop())


def _end(proc):
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()


def test_the_caught_signals_are_read_from_proc():
    old = signal.signal(signal.SIGUSR2, lambda *a: None)
    try:
        state, caught = _proc_signals(os.getpid())
        assert state in ('R', 'S') and caught & (1 << (signal.SIGUSR2 - 1))
    finally:
        signal.signal(signal.SIGUSR2, old)
    if old in (signal.SIG_DFL, signal.SIG_IGN):
        assert not _proc_signals(os.getpid())[1] & (1 << (signal.SIGUSR2 - 1))
    assert _proc_signals(2 ** 30) == ('', 0)                 # no such process


@pytest.mark.integration
def test_a_hung_node_writes_its_stacks_and_the_message_says_where(tmp_path, capsys):
    monitor, log = _hung_monitor(tmp_path)
    try:
        rc, reason = _supervise(monitor, tmp_path)
        assert monitor.proc.poll() is None                     # asked, not stopped
    finally:
        _end(monitor.proc)
    assert rc == 1
    assert reason.startswith('vbi_monitor is hung (no heartbeat for 30 s, last: step 2479); ')
    pid = monitor.proc.pid
    assert f'the Python stacks of its threads (pid {pid}, SIGUSR1) are in the log above' in reason
    assert reason.endswith('killed with SIGKILL: stopping the nodes')
    dump = log.read_text()
    assert 'most recent call first' in dump
    assert '"<string>", line 9 in blocked_in_a_publish' in dump, dump      # time.sleep(120)
    # the launcher's status lines frame the stacks with the node's name
    err = capsys.readouterr().err
    assert f'Python stacks of vbi_monitor (pid {pid}), which looks hung:' in err
    assert f'end of the Python stacks of vbi_monitor (pid {pid})' in err


@pytest.mark.integration
def test_a_node_that_does_not_catch_sigusr1_is_not_signalled(tmp_path):
    monitor, log = _hung_monitor(tmp_path, handler=False)
    try:
        rc, reason = _supervise(monitor, tmp_path)
        time.sleep(launch_supervise.STACK_WAIT_S)
        assert monitor.proc.poll() is None                     # SIGUSR1 would have killed it
    finally:
        _end(monitor.proc)
    assert rc == 1
    assert f'no Python stacks: pid {monitor.proc.pid} does not catch SIGUSR1' in reason
    assert 'most recent call first' not in log.read_text()


@pytest.mark.integration
def test_a_stopped_node_is_not_asked(tmp_path):
    monitor, log = _hung_monitor(tmp_path)
    os.kill(monitor.proc.pid, signal.SIGSTOP)
    try:
        deadline = time.monotonic() + 5.0
        while _proc_signals(monitor.proc.pid)[0] not in ('T', 't'):
            assert time.monotonic() < deadline
            time.sleep(0.01)
        rc, reason = _supervise(monitor, tmp_path)
    finally:
        os.kill(monitor.proc.pid, signal.SIGCONT)
    try:
        time.sleep(launch_supervise.STACK_WAIT_S)             # a pending SIGUSR1 would act now
        dump = log.read_text()
    finally:
        _end(monitor.proc)
    assert rc == 1
    assert f'no Python stacks: pid {monitor.proc.pid} is stopped (SIGSTOP' in reason
    assert 'most recent call first' not in dump


@pytest.mark.integration
def test_the_nodes_beside_a_hung_one_are_asked_too(tmp_path, capsys):
    monitor, log = _hung_monitor(tmp_path)
    bridge, bridge_log = _hung_monitor(tmp_path, name=BRIDGE, age=0.0)   # beating
    try:
        rc, reason = supervise([bridge, monitor], _args(), _NoStop())
        assert monitor.proc.poll() is None and bridge.proc.poll() is None
    finally:
        _end(monitor.proc)
        _end(bridge.proc)
    assert rc == 1 and reason.startswith('vbi_monitor is hung ')
    assert f'so are those of {BRIDGE}' in reason
    assert 'blocked_in_a_publish' in log.read_text()
    assert 'blocked_in_a_publish' in bridge_log.read_text()
    err = capsys.readouterr().err
    assert f'Python stacks of {BRIDGE} (pid {bridge.proc.pid}), beside it:' in err
