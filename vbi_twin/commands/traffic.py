"""
The ``traffic`` subcommand: run a weigh-in-motion feed through the twin in-process.

``vbi-twin traffic FEED`` reads a feed (CSV or FHWA TMG weight records, see
:mod:`vbi_twin.io.traffic`), turns every record into a sprung-mass vehicle
(:func:`vbi_twin.core.traffic.record_to_vehicle`), runs them as one stream over the corridor of
the configuration (:class:`vbi_twin.core.stream.TrafficStream`) and reports every crossing's
1+IM with the vehicles involved and a flag above the limit.  With ``--out DIR`` the crossings
are appended to ``DIR/crossings.csv`` as they complete and the counters are written to
``DIR/traffic_stats.json``.  A run whose state becomes non-finite or whose response is no
longer physical (:class:`vbi_twin.core.guard.ResponseGuard`) stops with exit code 1 after
reporting and writing every crossing up to there and the counters, with the reason in
``stopped``.  Undamped structures get a warning (``warnings``).
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
import sys
import time
from typing import Any, Dict, List

from vbi_twin.commands.common import add_config_args, config_from_args, print_json
from vbi_twin.core.errors import ConfigError, DivergenceError
from vbi_twin.core.stream import CROSSING_COLUMNS, LIMIT, TrafficStream
from vbi_twin.core.traffic import KMH_MS, vehicles_from_records
from vbi_twin.io.traffic import CrossingCsv, detect_format, FeedStats, read_feed, TMG_HEADWAY


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``traffic`` subcommand."""
    p = sub.add_parser('traffic', help='run a traffic feed (WIM records) in-process and report '
                                       'the 1+IM of every crossing')
    p.add_argument('feed', metavar='FEED', help='feed file (CSV or TMG weight records)')
    p.add_argument('--format', choices=('auto', 'csv', 'tmg', 'tmg-pipe'), default='auto',
                   help='feed format (default: from the first record)')
    add_config_args(p)
    p.add_argument('--out', metavar='DIR',
                   help='append the crossings to DIR/crossings.csv, counters to '
                        'DIR/traffic_stats.json')
    p.add_argument('--limit', type=int, metavar='N', help='run only the first N vehicles')
    p.add_argument('--flag-above', type=float, default=LIMIT, metavar='X',
                   help=f'flag crossings with 1+IM above X (default {LIMIT})')
    p.add_argument('--engine', choices=('compiled', 'step'), default='compiled',
                   help='compiled segments (default) or one Python call per step')
    p.add_argument('--headway', type=float, default=TMG_HEADWAY, metavar='S',
                   help=f'TMG: seconds between records of one hour (default {TMG_HEADWAY})')
    p.add_argument('--default-speed-kmh', type=float, metavar='V',
                   help='TMG: speed of records whose open field is blank')
    p.add_argument('--start-gap', type=float, default=5.0, metavar='M',
                   help='rigid road before the corridor at entry (m, default 5)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_traffic)


def cmd_traffic(args: argparse.Namespace) -> int:
    """Run the feed and report the crossings."""
    cfg = config_from_args(args)
    path = Path(args.feed)
    if not path.is_file():
        raise ConfigError('FEED', str(path), 'an existing feed file')
    if args.limit is not None and args.limit < 0:
        raise ConfigError('--limit', args.limit, 'a count >= 0')
    options: Dict[str, Any] = {}
    fmt = args.format
    if fmt == 'auto':
        with open(path, encoding='utf-8', errors='replace') as fh:
            fmt = detect_format(list(itertools.islice(fh, 50)))
    if fmt != 'csv':
        options['headway'] = args.headway
        if args.default_speed_kmh is not None:
            options['default_speed'] = args.default_speed_kmh * KMH_MS
    feed_stats = FeedStats()
    records = read_feed(path, fmt, feed_stats, **options)
    if args.limit is not None:
        records = itertools.islice(records, args.limit)
    unusable: List[int] = []
    vehicles = vehicles_from_records(records, start_gap=args.start_gap,
                                     gravity=cfg.solver.gravity,
                                     on_error=lambda rec, exc: unusable.append(rec.line))
    stream = TrafficStream(cfg, vehicles, engine=args.engine, limit=args.flag_above)
    csv_out = CrossingCsv(Path(args.out) / 'crossings.csv', CROSSING_COLUMNS) if args.out \
        else None
    rows = []
    stopped = None
    t0 = time.perf_counter()
    try:
        for res in stream:
            row = res.as_row()
            rows.append(row)
            if csv_out is not None:
                csv_out.write(row)
            if not args.json:
                flag = ' FLAG' if res.exceeds_limit or res.exceeds_limit_moment else ''
                sys.stdout.write(
                    f'crossing {res.index:4d}  t {res.t_start:9.2f}-{res.t_end:9.2f} s  '
                    f'1+IM {res.impact_factor:.4f} (moment {res.impact_factor_moment:.4f})  '
                    f'w_min {res.deck_midspan_min_m * 1e3:8.3f} mm  '
                    f'{len(res.vehicles)} vehicle(s): {" ".join(res.vehicles)}{flag}\n')
    except DivergenceError as exc:
        stopped = str(exc)
    finally:
        if csv_out is not None:
            csv_out.close()
    wall = time.perf_counter() - t0
    summary = {
        'feed': str(path), 'format': fmt, 'feed_stats': feed_stats.as_dict(),
        'unusable_records': len(unusable), 'stream_stats': stream.stats.as_dict(),
        'crossings': len(rows), 'flagged': stream.stats.flagged, 'limit': args.flag_above,
        'simulated_s': stream.bridge.t, 'wall_s': wall,
        'crossings_csv': str(Path(args.out) / 'crossings.csv') if args.out else None,
        'stopped': stopped, 'warnings': list(stream.warnings),
    }
    if args.out:
        (Path(args.out) / 'traffic_stats.json').write_text(json.dumps(summary, indent=2) + '\n')
    code = 0
    if stopped is not None:
        sys.stderr.write(f'error: the run stopped after {len(rows)} crossings: {stopped}\n')
        code = 1
    if args.json:
        print_json({**summary, 'results': rows})
        return code
    fs = feed_stats.as_dict()
    reasons = ', '.join(f'{k} {v}' for k, v in fs['rejected_by_reason'].items() if v)
    sys.stdout.write(
        f'feed {path} ({fmt}): {fs["accepted"]} records accepted, {fs["rejected"]} rejected'
        f'{" (" + reasons + ")" if reasons else ""}, {fs["skipped"]} lines skipped\n'
        f'{len(rows)} crossings of {stream.stats.admitted} vehicles, {stream.stats.flagged} '
        f'flagged above 1+IM = {args.flag_above:g}; {stream.bridge.t:.1f} s simulated in '
        f'{wall:.1f} s\n')
    for warning in stream.warnings:
        sys.stdout.write(f'warning: {warning}\n')
    if stopped is not None:
        sys.stdout.write(f'stopped: {stopped}\n')
    if args.out:
        sys.stdout.write(f'crossings appended to {Path(args.out) / "crossings.csv"}\n')
    return code
