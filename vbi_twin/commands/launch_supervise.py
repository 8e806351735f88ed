"""
The node processes of a ``vbi-twin launch`` run: start, watch until the run ends, stop.

:func:`start_node` starts a node in its own process group (SIGTERM to it when the launcher
dies), :func:`supervise` watches exit codes and heartbeats until the run ends and says why,
:func:`stop_nodes` stops what is left (SIGTERM, then SIGKILL after the kill timeout).  A node
found hung is first asked for its threads' Python stacks (:func:`ask_stacks`).
"""

from __future__ import annotations

import argparse
import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

from vbi_twin.commands.launch_plan import NodeSpec
from vbi_twin.commands.launch_result import BRIDGE, ESTIMATOR, MONITOR, RECORDER
from vbi_twin.nodes.stack_dump import STACK_SIGNAL

#: Wall seconds the monitor may take to finish after the bridge.
FINISH_TIMEOUT = 90.0
#: Wall seconds a hung node is given to write its stacks before the nodes are stopped.
STACK_WAIT_S = 0.5
#: What the launcher says about a hung node after its heartbeat and its stacks.
KNOWN_CAUSE = ("a known cause is Fast DDS's shared-memory transport blocked by a node killed "
               'with SIGKILL')


#: Fast DDS environment variables naming an XML profiles file (Fast DDS 2.x and 3.x).
PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
#: Wall s between the heartbeats of a reliable writer that has samples not acknowledged yet.
HEARTBEAT_PERIOD_S = 0.05
#: The nodes' Fast DDS profile: the default writer heartbeat period (3 s) made
#: :data:`HEARTBEAT_PERIOD_S`.  A reader acknowledges samples when a heartbeat asks, so a node
#: that waits at the end of the run until its readers have acknowledged its last samples (so
#: that a recorder holds them) waits up to one heartbeat period; a lost sample is repaired
#: after one too.  The ROS QoS of every topic still comes from the nodes.
DDS_PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="vbi_twin_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>{int(HEARTBEAT_PERIOD_S * 1e9)}</nanosec>\
</heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
"""


def child_env(discovery: str = 'LOCALHOST', domain_id: Optional[int] = None,
              log_dir: Optional[Path] = None,
              dds_profile: Optional[Path] = None) -> Dict[str, str]:
    """
    Environment of the node processes (discovery range, domain, ament prefix, DDS profile).

    ``dds_profile``: a path where :data:`DDS_PROFILE` is written and given to the nodes,
    unless the environment names a Fast DDS profiles file already (that one is kept).
    """
    env = dict(os.environ)
    if dds_profile is not None and not any(env.get(v) for v in PROFILE_VARS):
        Path(dds_profile).write_text(DDS_PROFILE)
        for var in PROFILE_VARS:
            env[var] = str(dds_profile)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        env['AMENT_PREFIX_PATH'] = os.pathsep.join([sys.prefix, *prefixes])
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if log_dir is not None and 'ROS_LOG_DIR' not in os.environ:
        env['ROS_LOG_DIR'] = str(log_dir)
    return env


def node_command(spec: NodeSpec, params: Path, log_level: str = 'info') -> List[str]:
    """Command line of one node process (in its namespace: ``-r __ns:=/NAME``)."""
    ns = ['-r', f'__ns:={spec.namespace}'] if spec.namespace != '/' else []
    return [sys.executable, '-m', f'vbi_twin.nodes.{spec.module}', '--ros-args',
            '--params-file', str(params), '-r', f'__node:={spec.name}', *ns,
            '--log-level', log_level]


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Ask Linux to send SIGTERM to this child when the launcher dies (PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def start_node(spec: NodeSpec, params: Path, env: Dict[str, str],
               log_level: str = 'info') -> subprocess.Popen:
    """Start one node in its own process group, stdout merged into our stderr."""
    proc = subprocess.Popen(node_command(spec, params, log_level), env=env,
                            stdin=subprocess.DEVNULL, stdout=sys.stderr.fileno(),
                            start_new_session=True, preexec_fn=_die_with_parent)
    spec.proc = proc
    spec.pid = proc.pid
    return proc


def stop_nodes(nodes: List[NodeSpec], kill_timeout: float) -> None:
    """
    SIGTERM every running node (its process group), SIGKILL what is left after the timeout.

    SIGTERM rather than SIGINT: a node still importing its modules (Python's default SIGINT
    action raises KeyboardInterrupt there) ends without a traceback.
    """
    alive = [s for s in nodes if s.proc is not None and s.proc.poll() is None]
    for s in alive:
        _signal_group(s.proc, signal.SIGTERM)
    deadline = time.monotonic() + kill_timeout
    for s in alive:
        try:
            s.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            _signal_group(s.proc, signal.SIGKILL)
            s.proc.wait()
    for s in nodes:
        if s.proc is not None:
            s.exit_code = s.proc.poll()


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


class Interrupt:
    """SIGINT/SIGTERM handler that records the signal instead of raising."""

    def __init__(self) -> None:
        self.signum = 0
        self._old: Dict[int, Any] = {}

    def __enter__(self) -> 'Interrupt':
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.signum = signum

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def status(args: argparse.Namespace, text: str) -> None:
    """Write a launcher status line on stderr (none with ``--quiet``)."""
    if not args.quiet:
        ns = getattr(args, 'namespace', None)
        sys.stderr.write(f'vbi-twin launch{f" [{ns}]" if ns else ""}: {text}\n')
        sys.stderr.flush()


def supervise(nodes: List[NodeSpec], args: argparse.Namespace, stop: Interrupt) -> tuple:
    """
    Watch the node processes until the run ends; return ``(exit code, reason)``.

    The run ends when the bridge has finished and the monitor (and the recorder and the
    estimator, if any) has written its result, when the bridge, the monitor, the recorder or
    the estimator fails, on ``--timeout`` or on SIGINT/SIGTERM.  A truck node that dies is
    reported and the run goes on (the bridge drops its trucks); the exit code is then 1.
    """
    by = {s.name: s for s in nodes}
    bridge, monitor = by[BRIDGE], by[MONITOR]
    # the nodes that end the run by exiting 0: the monitor after the bridge, the recorder last
    enders = [s for s in (bridge, monitor, by.get(RECORDER), by.get(ESTIMATOR))
              if s is not None]
    trucks = [s for s in nodes if s.module == 'truck_node']
    t0 = time.monotonic()
    truck_failed = False
    reported = set()
    done_at = None
    while True:
        if stop.signum:
            name = signal.Signals(stop.signum).name
            return 128 + stop.signum, f'interrupted by {name}: stopping the nodes'
        for s in nodes:
            if s.exit_code is None and s.proc.poll() is not None:
                s.exit_code = s.proc.returncode
        if any(s.exit_code == 2 for s in nodes):
            bad = [s.name for s in nodes if s.exit_code == 2]
            return 2, f'{", ".join(bad)} rejected a parameter (exit code 2)'
        if bridge.exit_code is not None and bridge.exit_code != 0:
            return 1, (f'the bridge node died (exit code {bridge.exit_code}): stopping the '
                       'other nodes')
        for s, what in ((monitor, 'monitor'), (by.get(RECORDER), 'recorder'),
                        (by.get(ESTIMATOR), 'estimator')):
            if s is not None and s.exit_code not in (None, 0):
                return 1, (f'the {what} node failed (exit code {s.exit_code}): stopping the '
                           'other nodes')
        for s in trucks:
            # a truck node exits 0 by itself only once the bridge has reported the end
            if s.exit_code not in (None, 0) and s.name not in reported:
                reported.add(s.name)
                truck_failed = True
                status(args, f'truck node {s.name} exited (code {s.exit_code}) before the end '
                             'of the run; the bridge drops its trucks after --truck-timeout')
        # the monitor exits 0 by itself only after the bridge has reported the end, the
        # recorder once both have left
        if bridge.exit_code == 0 or monitor.exit_code == 0:
            done_at = done_at or time.monotonic()
            if all(s.exit_code == 0 for s in enders):
                _await_exit(trucks, 1.0)     # they exit by themselves on the bridge's report
                if truck_failed:
                    return 1, 'finished, but a truck node failed (result incomplete)'
                return 0, 'finished'
            if time.monotonic() - done_at > FINISH_TIMEOUT:
                late = next(s.name for s in enders if s.exit_code is None)
                return 1, f'{late} did not finish within {FINISH_TIMEOUT:g} s of the other'
        if args.timeout and time.monotonic() - t0 > args.timeout:
            return 1, f'--timeout {args.timeout:g} s passed: stopping the nodes'
        for s in enders:
            # a stopped bridge can block the monitor and the recorder in DDS too: give them
            # one more heartbeat period so that the bridge, the usual cause, is the one named
            stalled, hung = _stalled(s, args, time.monotonic() - t0,
                                     0.0 if s is bridge else 1.0)
            if stalled:
                parts = [stalled, ask_stacks(s, args)[1]]
                # what the others were doing then (a node blocked in DDS waits on a peer)
                also = [o.name for o in enders if o is not s and o.exit_code is None
                        and ask_stacks(o, args, 'beside it')[0]]
                if also:
                    parts.append(f'so are those of {", ".join(also)}')
                return 1, '; '.join(parts + [KNOWN_CAUSE] * hung) + ': stopping the nodes'
        time.sleep(0.05)


def _stalled(spec: NodeSpec, args: argparse.Namespace, elapsed: float,
             extra: float = 0.0) -> Tuple[str, bool]:
    """
    Return why a running node counts as stalled (``''``: it does not), and whether it is hung.

    Hung: its heartbeat is older than --stall-timeout; else stalled only if it never started
    its executor.
    """
    if spec.exit_code is not None:
        return '', False
    beat = Path(spec.settings['heartbeat_file'])
    try:
        age = time.time() - beat.stat().st_mtime
        last = beat.read_text().strip()
    except OSError:
        # not written yet: the node is still starting (imports, model)
        if elapsed < args.start_timeout + args.stall_timeout:
            return '', False
        return f'{spec.name} never started its executor', False
    # 'starting': the node is still building its model (imports, numba) before its executor
    # runs, which takes long on a loaded machine: that phase has --start-timeout
    if age <= (args.start_timeout if last == 'starting' else args.stall_timeout + extra):
        return '', False
    return f'{spec.name} is hung (no heartbeat for {age:.0f} s, last: {last})', True


def ask_stacks(spec: NodeSpec, args: argparse.Namespace,
               why: str = 'which looks hung') -> Tuple[bool, str]:
    """
    Ask a node for its threads' Python stacks; return whether it was asked, and what to say.

    ``why`` is said in the status line before them (the hung node's, or one beside it).

    The node (the process the launcher started, by its pid; not its group) gets
    :data:`~vbi_twin.nodes.stack_dump.STACK_SIGNAL` only if it catches it (Linux:
    ``/proc/<pid>/status``): its default action would kill a node that has not registered
    the handler yet.  The stacks go to the node's stderr, which is the launcher's: status lines
    before and after them name the node.  The launcher waits :data:`STACK_WAIT_S` for them.
    """
    proc = spec.proc
    if proc is None or proc.poll() is not None:   # not reaped before poll(): still our child
        return False, 'no Python stacks: the process has exited'
    pid = proc.pid
    if not pid or pid < 0:                        # never a process group
        return False, 'no Python stacks: no process id'
    state, caught = _proc_signals(pid)
    if state in ('T', 't'):
        return False, f'no Python stacks: pid {pid} is stopped (SIGSTOP or a debugger)'
    if STACK_SIGNAL is None or not caught & (1 << (STACK_SIGNAL - 1)):
        return False, f'no Python stacks: pid {pid} does not catch SIGUSR1'
    status(args, f'Python stacks of {spec.name} (pid {pid}), {why}:')
    try:
        os.kill(pid, STACK_SIGNAL)
    except ProcessLookupError:
        return False, 'no Python stacks: the process has exited'
    time.sleep(STACK_WAIT_S)
    status(args, f'end of the Python stacks of {spec.name} (pid {pid})')
    return True, f'the Python stacks of its threads (pid {pid}, SIGUSR1) are in the log above'


def _proc_signals(pid: int) -> tuple:
    """Return a process's state letter and its mask of caught signals (``('', 0)``: unknown)."""
    state, caught = '', 0
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            key, _, value = line.partition(':')
            if key == 'State':
                state = value.split()[0] if value.split() else ''
            elif key == 'SigCgt':
                caught = int(value.strip(), 16)
    except (OSError, ValueError):
        pass
    return state, caught


def _await_exit(nodes: List[NodeSpec], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    for s in nodes:
        try:
            s.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            return
        s.exit_code = s.proc.returncode
