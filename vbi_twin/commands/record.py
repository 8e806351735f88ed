"""
Recording subcommands: ``recover``, ``to-rrd``, ``view``, ``mcap-info``.

Exit codes: 0 success, 1 nothing readable or a failed run, 2 bad input (a file that is not
MCAP, a missing file, bad arguments, an output path that is a directory, cannot be written or
is the input file; output paths are checked before anything is read).  A truncated or
damaged recording is not an error: the commands say what is readable and work on that.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Dict, List, Optional

from vbi_twin.commands.common import (add_config_args, config_from_args, error_line, open_error,
                                      print_json)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the recording subcommands."""
    p = sub.add_parser('recover', help='rewrite what is readable of a broken MCAP file as a '
                                       'finished file')
    p.add_argument('broken', metavar='BROKEN.mcap')
    p.add_argument('fixed', metavar='FIXED.mcap')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser('mcap-info', help='topics, counts and integrity of an MCAP recording')
    p.add_argument('file', metavar='FILE.mcap')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_info)

    p = sub.add_parser('to-rrd', help='convert a recorded session to a rerun .rrd file '
                                      '(no ROS needed)')
    p.add_argument('file', metavar='FILE.mcap')
    p.add_argument('out', metavar='OUT.rrd')
    p.add_argument('--exaggeration', type=float, default=None,
                   help='display factor of the deflections (default: automatic)')
    p.add_argument('--points-rate', type=float, default=50.0, metavar='HZ',
                   help='rate of the axle points in the shape view (default 50 Hz; 0 = all)')
    p.add_argument('--map', action='append', default=[], metavar='TOPIC=ROLE[:ARG]',
                   help='read TOPIC as ROLE (see vbi_twin.io.mcap_rerun.TOPIC_ROLES), e.g. '
                        '--map /my/deck=shape:deck (repeatable)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_to_rrd)

    p = sub.add_parser('view', help='run one in-process crossing and stream it to rerun')
    add_config_args(p)
    dest = p.add_mutually_exclusive_group()
    dest.add_argument('--rrd', metavar='FILE',
                      help='save to an .rrd file (default out/vbi_twin.rrd)')
    dest.add_argument('--rerun-connect', metavar='URL', nargs='?',
                      const='rerun+http://127.0.0.1:9876/proxy',
                      help='stream to a running viewer (default URL '
                           'rerun+http://127.0.0.1:9876/proxy)')
    dest.add_argument('--rerun-serve', action='store_true',
                      help='serve gRPC on 127.0.0.1 (URL printed) until Ctrl-C')
    p.add_argument('--port', type=int, default=9876, help='port of --rerun-serve (default 9876)')
    p.add_argument('--serve-seconds', type=float, default=None, metavar='S',
                   help='with --rerun-serve: stop after S seconds instead of waiting for Ctrl-C')
    p.add_argument('--exaggeration', type=float, default=None,
                   help='display factor of the deflections (default: automatic)')
    p.add_argument('--shape-rate', type=float, default=50.0, metavar='HZ',
                   help='rate of the deflected shapes (default 50 Hz)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_view)


def cmd_recover(args: argparse.Namespace) -> int:
    """Rewrite the readable messages of ``broken`` into ``fixed``."""
    from vbi_twin.io.mcap_rosbag2 import McapError, McapWriteError, recover
    from vbi_twin.io.outputs import OutputPathError, check_output
    try:
        check_output(args.fixed, [args.broken])
        rep = recover(args.broken, args.fixed)
    except (OutputPathError, McapWriteError) as exc:
        error_line(str(exc))
        return 2
    except (OSError, McapError) as exc:
        return open_error(exc)
    if args.json:
        src = rep.source
        print_json({'input': src.path, 'complete': src.complete, 'problem': src.problem,
                    'readable_bytes': src.readable_bytes, 'size_bytes': src.size_bytes,
                    'chunks': src.chunks, 'bad_chunks': src.bad_chunks,
                    'damaged_bytes': src.damaged_bytes, 'problems': src.problems,
                    'output': rep.output, 'messages': rep.messages, 'topics': rep.topics})
    else:
        sys.stdout.write(rep.describe() + '\n')
    if rep.messages == 0:
        error_line('no readable messages')
        return 1
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """Print topics, counts and integrity of a recording."""
    from vbi_twin.io.mcap_rosbag2 import McapError, Recording
    try:
        rec = Recording(args.file)
    except (OSError, McapError) as exc:
        return open_error(exc)
    rep = rec.report
    topics = {n: {'type': t.type, 'messages': t.message_count, 'type_hash': t.type_hash}
              for n, t in rec.topics.items()}
    if args.json:
        print_json({'file': rep.path, 'complete': rep.complete, 'problem': rep.problem,
                    'profile': rep.profile, 'library': rep.library, 'chunks': rep.chunks,
                    'bad_chunks': rep.bad_chunks, 'damaged_bytes': rep.damaged_bytes,
                    'problems': rep.problems, 'messages': rep.messages,
                    'readable_bytes': rep.readable_bytes, 'size_bytes': rep.size_bytes,
                    't_first_ns': rep.t_first_ns, 't_last_ns': rep.t_last_ns,
                    'rosbag2_metadata': rec.rosbag2_metadata() is not None,
                    'topics': topics})
        return 0
    sys.stdout.write(rep.describe() + '\n')
    w = max([len(n) for n in topics] + [5])
    for n, t in sorted(topics.items()):
        sys.stdout.write(f'  {n:{w}}  {t["messages"]:8d}  {t["type"]}\n')
    return 0


def _roles(items: List[str]) -> Dict[str, str]:
    from vbi_twin.core.errors import ConfigError
    from vbi_twin.io.mcap_rerun import iter_roles
    out = {}
    roles = set(iter_roles())
    for item in items:
        topic, sep, role = item.partition('=')
        if not sep or not topic.startswith('/') or role.partition(':')[0] not in roles:
            raise ConfigError('--map', item, f'TOPIC=ROLE[:ARG] with ROLE one of '
                                             f'{", ".join(sorted(roles))}')
        out[topic] = role
    return out


def cmd_to_rrd(args: argparse.Namespace) -> int:
    """Convert a recorded session to ``.rrd``."""
    from vbi_twin.io.mcap_rerun import mcap_to_rrd
    from vbi_twin.io.mcap_rosbag2 import McapError
    from vbi_twin.io.outputs import OutputPathError, check_output
    from vbi_twin.io.rerun_sink import RerunSinkError
    roles = _roles(args.map)
    try:
        check_output(args.out, [args.file])
    except OutputPathError as exc:
        error_line(str(exc))
        return 2
    try:
        rep = mcap_to_rrd(args.file, args.out, exaggeration=args.exaggeration,
                          points_rate_hz=args.points_rate, roles=roles)
    except OutputPathError as exc:
        error_line(str(exc))
        return 2
    except RerunSinkError as exc:
        error_line(str(exc))
        return 1
    except (OSError, McapError) as exc:
        return open_error(exc)
    src = rep.source
    if not src.messages:
        error_line(f'nothing readable in {src.path}: {src.problem or "it holds no message"}; '
                   'nothing written')
        return 1
    if not src.complete:
        error_line('the recording is incomplete; converted what is readable: ' + src.describe())
    if rep.malformed:
        error_line(f'{rep.malformed} malformed messages skipped (first: {rep.malformed_first})')
    if args.json:
        print_json({'input': src.path, 'output': rep.output,
                    'complete': src.complete, 'problem': src.problem,
                    'messages': src.messages, 'used': rep.used, 'skipped': rep.skipped,
                    'rows': rep.rows, 'decode_errors': rep.decode_errors,
                    'malformed': rep.malformed,
                    'exaggeration': rep.exaggeration, 'seconds': rep.seconds})
    else:
        sys.stdout.write(rep.describe() + (f'\nwrote {rep.output}\n' if rep.output else '\n'))
    if rep.output is None:
        error_line('none of the topics is a twin topic; nothing written')
        return 1
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    """Run one crossing in-process and stream it to rerun."""
    from vbi_twin.core.model import build_model
    from vbi_twin.core.simulate import simulate
    from vbi_twin.io.rerun_sink import RerunSinkError, shape_interval, view_result
    from vbi_twin.io.outputs import OutputPathError, check_output
    rrd = args.rrd
    if rrd is None and args.rerun_connect is None and not args.rerun_serve:
        rrd = 'out/vbi_twin.rrd'
    if rrd is not None:
        try:
            check_output(rrd)
        except OutputPathError as exc:
            error_line(str(exc))
            return 2
    cfg = config_from_args(args)
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=shape_interval(model.dt, args.shape_rate))
    t0 = time.perf_counter()
    try:
        sink, counts = view_result(res, model, rrd=rrd, connect=args.rerun_connect,
                                   serve=args.rerun_serve, port=args.port,
                                   exaggeration=args.exaggeration,
                                   shape_rate_hz=args.shape_rate)
    except RerunSinkError as exc:
        error_line(str(exc))
        return 1
    summary = res.summary()
    out = {**summary, 'rows': counts, 'exaggeration': sink.exaggeration,
           'log_seconds': time.perf_counter() - t0}
    if rrd is not None:
        out['rrd'] = rrd
    if sink.url:
        out['url'] = sink.url
    if args.rerun_serve:
        sys.stdout.write(f'serving on {sink.url} (127.0.0.1 only); view it with: '
                         f'rerun {sink.url}\n')
        sys.stdout.flush()
    try:
        if args.rerun_serve:
            _wait(args.serve_seconds)
    finally:
        sink.close()
    if args.json:
        print_json(out)
    else:
        where = out.get('rrd') or out.get('url')
        sys.stdout.write(f'1+IM = {summary["impact_factor"]:.4f}; logged to {where} '
                         f'(deflections x{sink.exaggeration:g})\n')
        if rrd is not None:
            sys.stdout.write(f'open it with: rerun {rrd}\n')
    return 0


def _wait(seconds: Optional[float]) -> None:
    """Sleep until ``seconds`` pass (None: until SIGINT/SIGTERM)."""
    stop = {'now': False}

    def handler(signum: int, frame: object) -> None:
        stop['now'] = True

    old = signal.signal(signal.SIGTERM, handler)
    try:
        t_end = None if seconds is None else time.monotonic() + seconds
        while not stop['now'] and (t_end is None or time.monotonic() < t_end):
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, old)
