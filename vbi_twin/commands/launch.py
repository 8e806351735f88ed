"""
``vbi-twin launch``: the live twin as ROS 2 processes (bridge, truck(s), monitor, recorder).

The launcher resolves and validates the configuration, writes one ROS 2 params file (the
configuration under ``/**`` and each node's settings under its own name), starts every node as
``python -m vbi_twin.nodes.<node> --ros-args --params-file FILE -r __node:=NAME`` in its own
process group, supervises them and prints the monitor's result with the keys of
``vbi-twin crossing --json`` (plus a ``twin`` section with the live-run figures).

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE`` from ``--discovery`` (default LOCALHOST,
whatever the environment says: widening discovery must be asked for) and the inherited
``ROS_DOMAIN_ID`` unless ``--domain-id`` is given.

Exit codes: 0 the run finished with every node healthy and a complete result; 1 a node failed
(the bridge, the monitor or the recorder died or failed, a truck node died: the result is
still printed,
marked incomplete), the result is incomplete (a truck dropped, steps missing, an incomplete
crossing) or empty (no step, no 1+IM), or ``--timeout`` passed; 2 bad configuration, options
or output paths (nothing is started), or a node rejected a parameter; 130/143 interrupted by
SIGINT/SIGTERM.  Nodes are stopped with SIGTERM (a node then finishes: it writes its result
and exits 0; one still importing its modules just ends), then SIGKILL after
``--kill-timeout``.
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
from dataclasses import dataclass
import math
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time
from typing import Any, Dict, List, Optional

import yaml

from vbi_twin.commands.common import add_config_args, config_from_args, print_json
from vbi_twin.commands.launch_checks import check_numbers, check_options, make_run_dir
from vbi_twin.commands.launch_result import (  # noqa: F401 - SUMMARY_KEYS: re-exported
    BRIDGE, collect_result, MONITOR, print_text, read_json, RECORDER, SUMMARY_KEYS, verdict)
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.slots import MAX_AXLES
from vbi_twin.io.config import from_params, to_params

#: Default topic of a live traffic source (:data:`vbi_twin.nodes.messages.TRAFFIC_RECORDS`;
#: the launcher does not import rclpy).
TRAFFIC_RECORDS = '/vbi/traffic/records'

_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
#: Wall seconds the monitor may take to finish after the bridge.
FINISH_TIMEOUT = 90.0
#: CPU niceness of the recorder process: the bridge and the trucks set the pace.
RECORDER_NICE = 10
#: Largest ROS domain id whose Fast DDS ports fit in the UDP port range.
MAX_DOMAIN_ID = 232


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``launch`` subcommand."""
    p = sub.add_parser(
        'launch', help='run the live twin: bridge, truck and monitor nodes as ROS 2 processes',
        description='Start the bridge, truck and monitor nodes as separate ROS 2 processes, '
                    'supervise them and print the result (the keys of `vbi-twin crossing '
                    '--json`, plus a "twin" section).')
    add_config_args(p)
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep',
                   help='lockstep: as fast as possible, deterministic (default); realtime: '
                        'paced to the wall clock x --rate')
    p.add_argument('--rate', type=float, default=1.0,
                   help='realtime mode: simulated seconds per wall second (default 1)')
    p.add_argument('--coupling', choices=('block', 'staggered'),
                   help='coupling the nodes run, overriding the configuration\'s '
                        'solver.coupling (a --set solver.coupling=... wins): block = one '
                        'bridge <-> truck exchange per solver.block_steps steps (default), '
                        'staggered = one per step (blocks of 1 step)')
    p.add_argument('--trucks', type=int, default=1, metavar='N',
                   help='number of truck nodes; the vehicles are split among them (default 1)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.add_argument('--out', metavar='DIR',
                   help='write the midspan histories (midspans.csv, histories.npz) to DIR')
    p.add_argument('--truck-timeout', type=float, default=2.0, metavar='S',
                   help='wall s without progress, and without a sign of life from its '
                        'node, after which the bridge drops a truck (default 2)')
    p.add_argument('--start-timeout', type=float, default=60.0, metavar='S',
                   help='wall s for every node to start and every truck to register '
                        '(default 60)')
    p.add_argument('--record', metavar='FILE.mcap',
                   help="record every twin topic to an MCAP file in rosbag2's layout "
                        '(the recorder node vbi_recorder)')
    p.add_argument('--rrd', metavar='FILE.rrd',
                   help='stream deflections, forces and 1+IM to a rerun .rrd file '
                        '(the recorder node vbi_recorder)')
    p.add_argument('--traffic', metavar='FEED',
                   help='run the vehicles of a traffic feed (CSV or TMG W records) instead of '
                        'the configured ones, on vehicle slots')
    p.add_argument('--traffic-format', choices=('auto', 'csv', 'tmg', 'tmg-pipe'),
                   default='auto', help='format of --traffic (default: detected)')
    p.add_argument('--traffic-topic', metavar='TOPIC', nargs='?', const=TRAFFIC_RECORDS,
                   help='live source: vehicle records arriving on a std_msgs/String topic, one '
                        f'CSV line per message (default topic {TRAFFIC_RECORDS}); needs '
                        '--duration')
    p.add_argument('--slots', type=int, metavar='N',
                   help='vehicle slots (default: what the feed needs; 8 for a live source)')
    p.add_argument('--max-axles', type=int, metavar='N',
                   help=f'axles per slot (default: the feed\'s most; {MAX_AXLES} live)')
    p.add_argument('--duration', type=float, metavar='S',
                   help='simulated seconds of a traffic run (default: until the last feed '
                        'vehicle has left)')
    p.add_argument('--crossings', metavar='FILE.csv',
                   help='append a row per crossing (1+IM, vehicles, flag) to this CSV')
    p.add_argument('--impact-limit', type=float, default=1.33, metavar='X',
                   help='1+IM above which the monitor warns (default 1.33)')
    p.add_argument('--executor', choices=('events', 'single'), default='events',
                   help="rclpy executor of the nodes (default 'events')")
    p.add_argument('--domain-id', type=int, metavar='ID',
                   help='ROS_DOMAIN_ID of the nodes (default: inherited)')
    p.add_argument('--discovery', default='LOCALHOST',
                   choices=('LOCALHOST', 'SUBNET', 'SYSTEM_DEFAULT', 'OFF'),
                   help='ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (default LOCALHOST)')
    p.add_argument('--timeout', type=float, default=0.0, metavar='S',
                   help='stop the run after S wall seconds with exit code 1 (default: none)')
    p.add_argument('--stall-timeout', type=float, default=20.0, metavar='S',
                   help='wall s without a heartbeat after which the bridge or the monitor '
                        'counts as hung: the run is stopped with exit code 1 (default 20)')
    p.add_argument('--kill-timeout', type=float, default=5.0, metavar='S',
                   help='wall s between SIGTERM and SIGKILL when stopping nodes (default 5)')
    p.add_argument('--log-level', default='info',
                   choices=('debug', 'info', 'warn', 'error', 'fatal'),
                   help='log level of the nodes (default info)')
    p.add_argument('--run-dir', metavar='DIR',
                   help='keep the params file and the node result files in DIR')
    p.add_argument('--quiet', action='store_true', help='no launcher status lines on stderr')
    p.set_defaults(func=cmd_launch)


@dataclass
class NodeSpec:
    """One node process of the twin."""

    name: str
    module: str
    settings: Dict[str, Any]
    result_file: str
    proc: Optional[subprocess.Popen] = None
    exit_code: Optional[int] = None
    pid: int = 0


def resolve_config(args: argparse.Namespace) -> VbiConfig:
    """
    Resolve and check the configuration for the live twin.

    The configuration goes through its ROS-parameter form (as the nodes see it), and the
    structural model is built once so that bad values fail here, before any node starts.
    ``solver.coupling`` becomes ``--coupling`` (default ``'block'``) unless a
    ``--set solver.coupling=...`` gives it.

    Raises
    ------
    ConfigError
        For a bad value, an iterated coupling or a vehicle name that is no ROS name.

    """
    cfg = config_from_args(args)
    explicit = any(o.split('=', 1)[0].strip() == 'solver.coupling'
                   for o in (getattr(args, 'overrides', None) or []))
    if not explicit and cfg.solver.coupling != 'iterated':
        chosen = getattr(args, 'coupling', None) or 'block'
        cfg = with_overrides(cfg, {'solver.coupling': chosen})
    cfg = from_params(to_params(cfg))
    if cfg.solver.coupling == 'iterated':
        raise ConfigError('solver.coupling', cfg.solver.coupling,
                          "'staggered' or 'block' for `vbi-twin launch` (the nodes exchange once"
                          " per step or per block; run the iterated scheme in-process with "
                          "`vbi-twin crossing`)")
    for v in cfg.vehicles:
        if not _NAME.match(v.name):
            raise ConfigError(f'vehicles.{v.name}', v.name,
                              'a name of letters, digits and underscores starting with a '
                              'letter (it names ROS topics)')
    from vbi_twin.core.model import build_model
    build_model(cfg)
    return cfg


def traffic_config(cfg: VbiConfig, args: argparse.Namespace) -> VbiConfig:
    """
    Return the configuration of a traffic run: slots for vehicles, the feed's duration.

    Raises
    ------
    ConfigError
        For a missing feed, a live source without ``--duration``, bad slot counts or more
        than one truck node.

    """
    feed, topic = getattr(args, 'traffic', None), getattr(args, 'traffic_topic', None)
    if not feed and not topic:
        return cfg
    if args.trucks != 1:
        raise ConfigError('--trucks', args.trucks, '1 with a traffic feed (one node reads it)')
    from vbi_twin.core.slots import plan_slots, slot_vehicles
    n_slots, max_axles, duration = args.slots, args.max_axles, args.duration
    if feed:
        from vbi_twin.core.traffic import vehicles_from_records
        from vbi_twin.io.traffic import read_feed
        if not Path(feed).is_file():
            raise ConfigError('--traffic', feed, 'an existing feed file')
        vehicles = vehicles_from_records(read_feed(feed, args.traffic_format),
                                         gravity=cfg.solver.gravity)
        plan = plan_slots(vehicles, cfg.corridor_length, cfg.solver.dt,
                          cfg.solver.free_vibration, cfg.solver.gravity,
                          block_steps=(cfg.solver.block_steps
                                       if cfg.solver.coupling == 'block' else 1))
        n_slots = n_slots or plan.n_slots
        max_axles = max_axles or plan.max_axles
        duration = duration or plan.duration
    elif duration is None:
        raise ConfigError('--duration', None, 'the simulated seconds of a live traffic run')
    vehicles = slot_vehicles(n_slots or 8, max_axles or MAX_AXLES)
    if not (duration and math.isfinite(duration) and duration > 0):
        raise ConfigError('--duration', duration, 'a number of seconds > 0')
    solver = dataclasses.replace(cfg.solver, duration=float(duration))
    return from_params(to_params(dataclasses.replace(cfg, vehicles=vehicles, solver=solver)))


def nested(flat: Dict[str, Any]) -> Dict[str, Any]:
    """Turn ``{'deck.span': 33.0}`` into ``{'deck': {'span': 33.0}}``."""
    out: Dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        parts = key.split('.')
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return out


def plan_nodes(cfg: VbiConfig, args: argparse.Namespace, run_dir: Path) -> List[NodeSpec]:
    """
    Node processes of a run: the bridge, ``--trucks`` truck nodes, the monitor, the recorder.

    The recorder only with ``--record`` or ``--rrd``.

    Raises
    ------
    ConfigError
        For a bad ``--trucks``, ``--rate`` or timeout.

    """
    names = [v.name for v in cfg.vehicles]
    domain = getattr(args, 'domain_id', None)
    if domain is not None and not 0 <= domain <= MAX_DOMAIN_ID:
        raise ConfigError('--domain-id', domain,
                          f'an integer in [0, {MAX_DOMAIN_ID}] (Fast DDS has no ports above)')
    if not 1 <= args.trucks <= len(names):
        raise ConfigError('--trucks', args.trucks, f'an integer in [1, {len(names)}] (one '
                                                   'vehicle at least per truck node)')
    check_numbers(args)
    common = {'executor': args.executor}
    bridge = NodeSpec(BRIDGE, 'bridge_node', {
        **common, 'heartbeat_file': str(run_dir / f'{BRIDGE}.alive'),
        'mode': args.mode, 'rate': float(args.rate),
        'truck_timeout': float(args.truck_timeout), 'start_timeout': float(args.start_timeout),
        'wait_for_subscribers': 1, 'exit_when_done': True,
        'result_file': str(run_dir / 'bridge.json')}, str(run_dir / 'bridge.json'))
    recorders = 1 if getattr(args, 'record', None) else 0
    traffic = {}
    if getattr(args, 'traffic', None) or getattr(args, 'traffic_topic', None):
        traffic = {'traffic_file': str(Path(args.traffic).resolve()) if args.traffic else '',
                   'traffic_format': args.traffic_format,
                   'traffic_topic': args.traffic_topic or '',
                   'pace_rate': float(args.rate) if args.mode == 'realtime' else 0.0}
    bridge.settings['wait_for_recorders'] = recorders
    # the MCAP recorder reads /vbi/steps too: the bridge waits for the monitor's reader and
    # the recorder's, else it could start with the recorder's alone and the monitor would
    # miss the first blocks
    bridge.settings['wait_for_subscribers'] = 1 + recorders
    # the MCAP recorder subscribes to every topic raw; the rerun output reads the per-step
    # topics decoded, from subscriptions of its own
    forwarders = 1 if getattr(args, 'rrd', None) else 0
    bridge.settings['wait_for_midspan'] = forwarders
    nodes = [bridge]
    for i, chunk in enumerate(split_vehicles(names, args.trucks)):
        name = f'vbi_truck_{i}'
        nodes.append(NodeSpec(name, 'truck_node', {
            **common, 'vehicle_subset': chunk, 'wait_for_subscribers': 1 + forwarders,
            'wait_for_monitor': 1 if traffic else 0,
            'wait_for_recorders': recorders, 'exit_when_done': True, **traffic,
            'result_file': str(run_dir / f'{name}.json')},
            str(run_dir / f'{name}.json')))
    monitor_settings = {**common, 'heartbeat_file': str(run_dir / f'{MONITOR}.alive'),
                        'impact_limit': float(args.impact_limit),
                        'exit_when_done': True, 'result_file': str(run_dir / 'monitor.json')}
    if args.out:
        monitor_settings['history_dir'] = str(Path(args.out).resolve())
    if traffic:
        monitor_settings['traffic'] = True
    if getattr(args, 'crossings', None):
        monitor_settings['crossings_csv'] = str(Path(args.crossings).resolve())
    nodes.append(NodeSpec(MONITOR, 'monitor_node', monitor_settings,
                          str(run_dir / 'monitor.json')))
    if recorders or forwarders:
        nodes.append(NodeSpec(RECORDER, 'recorder_node', {
            **common, 'heartbeat_file': str(run_dir / f'{RECORDER}.alive'),
            'mcap': str(Path(args.record).resolve()) if recorders else '',
            'rerun': str(Path(args.rrd).resolve()) if forwarders else '',
            'nice': RECORDER_NICE, 'exit_when_done': True,
            'result_file': str(run_dir / 'recorder.json')},
            str(run_dir / 'recorder.json')))
    return nodes


def split_vehicles(names: List[str], n: int) -> List[List[str]]:
    """Split vehicle names into ``n`` contiguous groups of nearly equal size."""
    q, r = divmod(len(names), n)
    out, start = [], 0
    for i in range(n):
        size = q + (1 if i < r else 0)
        out.append(names[start:start + size])
        start += size
    return out


def write_params(cfg: VbiConfig, nodes: List[NodeSpec], path: Path) -> Path:
    """Write the ROS 2 params file: the configuration for all nodes, settings per node."""
    doc: Dict[str, Any] = {'/**': {'ros__parameters': nested(to_params(cfg))}}
    for spec in nodes:
        doc[f'/{spec.name}'] = {'ros__parameters': spec.settings}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def child_env(discovery: str = 'LOCALHOST', domain_id: Optional[int] = None,
              log_dir: Optional[Path] = None) -> Dict[str, str]:
    """Environment of the node processes (discovery range, domain, ament prefix)."""
    env = dict(os.environ)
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
    """Command line of one node process."""
    return [sys.executable, '-m', f'vbi_twin.nodes.{spec.module}', '--ros-args',
            '--params-file', str(params), '-r', f'__node:={spec.name}', '--log-level', log_level]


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


class _Interrupt:
    """SIGINT/SIGTERM handler that records the signal instead of raising."""

    def __init__(self) -> None:
        self.signum = 0
        self._old: Dict[int, Any] = {}

    def __enter__(self) -> '_Interrupt':
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.signum = signum

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _status(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        sys.stderr.write(f'vbi-twin launch: {text}\n')
        sys.stderr.flush()


def supervise(nodes: List[NodeSpec], args: argparse.Namespace, stop: _Interrupt) -> tuple:
    """
    Watch the node processes until the run ends; return ``(exit code, reason)``.

    The run ends when the bridge has finished and the monitor (and the recorder, if any) has
    written its result, when the bridge, the monitor or the recorder fails, on ``--timeout`` or
    on SIGINT/SIGTERM.  A truck node that dies is reported and the run goes on (the bridge
    drops its trucks); the exit code is then 1.
    """
    by = {s.name: s for s in nodes}
    bridge, monitor = by[BRIDGE], by[MONITOR]
    # the nodes that end the run by exiting 0: the monitor after the bridge, the recorder last
    enders = [s for s in (bridge, monitor, by.get(RECORDER)) if s is not None]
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
        for s, what in ((monitor, 'monitor'), (by.get(RECORDER), 'recorder')):
            if s is not None and s.exit_code not in (None, 0):
                return 1, (f'the {what} node failed (exit code {s.exit_code}): stopping the '
                           'other nodes')
        for s in trucks:
            # a truck node exits 0 by itself only once the bridge has reported the end
            if s.exit_code not in (None, 0) and s.name not in reported:
                reported.add(s.name)
                truck_failed = True
                _status(args, f'truck node {s.name} exited (code {s.exit_code}) before the end '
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
            stalled = _stalled(s, args, time.monotonic() - t0, 0.0 if s is bridge else 1.0)
            if stalled:
                return 1, stalled
        time.sleep(0.05)


def _stalled(spec: NodeSpec, args: argparse.Namespace, elapsed: float,
             extra: float = 0.0) -> str:
    """Return why a running node counts as hung (heartbeat older than --stall-timeout), or ''."""
    if spec.exit_code is not None:
        return ''
    beat = Path(spec.settings['heartbeat_file'])
    try:
        age = time.time() - beat.stat().st_mtime
        last = beat.read_text().strip()
    except OSError:
        # not written yet: the node is still starting (imports, model)
        if elapsed < args.start_timeout + args.stall_timeout:
            return ''
        return f'{spec.name} never started its executor: stopping the nodes'
    # 'starting': the node is still building its model (imports, numba) before its executor
    # runs, which takes long on a loaded machine: that phase has --start-timeout
    if age <= (args.start_timeout if last == 'starting' else args.stall_timeout + extra):
        return ''
    return (f'{spec.name} is hung (no heartbeat for {age:.0f} s, last: {last}); a known cause '
            'is Fast DDS\'s shared-memory transport blocked by a node killed with SIGKILL: '
            'stopping the nodes')


def _await_exit(nodes: List[NodeSpec], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    for s in nodes:
        try:
            s.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            return
        s.exit_code = s.proc.returncode


def warm_kernels(cfg: VbiConfig, args: argparse.Namespace) -> None:
    """
    Compile the numerical kernels into numba's cache once, before the nodes start.

    On a fresh install every node would otherwise compile the same kernels at the same time
    (15-30 s alone, 45 s for three processes on two cores); from the cache they load in
    milliseconds.
    """
    from vbi_twin.core import kernels
    from vbi_twin.core.jit import compile_misses
    from vbi_twin.core.model import build_model
    from vbi_twin.core.stepper import warm_up
    before = compile_misses(kernels)
    wall = warm_up(build_model(cfg))
    if compile_misses(kernels) > before:
        _status(args, f'compiled the numerical kernels in {wall:.1f} s (once per install)')


def cmd_launch(args: argparse.Namespace) -> int:
    """Run the live twin and print its result."""
    check_options(args)
    cfg = traffic_config(resolve_config(args), args)
    warm_kernels(cfg, args)
    keep = args.run_dir is not None
    run_dir = Path(args.run_dir).resolve() if keep else make_run_dir()
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        nodes = plan_nodes(cfg, args, run_dir)
        for spec in nodes:
            Path(spec.result_file).unlink(missing_ok=True)
        params = write_params(cfg, nodes, run_dir / 'params.yaml')
        env = child_env(args.discovery, args.domain_id, run_dir / 'log')
        with _Interrupt() as stop:
            try:
                for spec in nodes:
                    start_node(spec, params, env, args.log_level)
                    _status(args, f'started {spec.name} (pid {spec.pid})')
                rc, reason = supervise(nodes, args, stop)
            finally:
                stop_nodes(nodes, args.kill_timeout)
        rc, reason = verdict(rc, reason, read_json(next(s.result_file for s in nodes
                                                        if s.name == MONITOR)))
        _status(args, reason)
        res = collect_result(cfg, nodes, args, rc, reason)
        if args.json:
            print_json(res)
        else:
            print_text(res, args.impact_limit)
        return rc
    finally:
        if not keep:
            shutil.rmtree(run_dir, ignore_errors=True)
