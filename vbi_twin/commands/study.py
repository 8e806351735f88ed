"""
The ``study`` subcommand: the paper's parametric studies with CSVs, figures and a report.

``vbi-twin study NAME [--config FILE] [--set K=V ...] [--speeds 40,60,80,100,120]
[--values a,b,c | lo:hi[:n]] [--jobs N | --scheduler ADDRESS] [--out DIR] [--quiet]``.
Speeds are in km/h (the paper's unit); the configurations hold m/s.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import List

from vbi_twin.commands.common import add_config_args, config_from_args
from vbi_twin.core.errors import ConfigError
from vbi_twin.io.outputs import check_output_dir
from vbi_twin.study.vehicle_model import NAME as VEHICLE_MODEL
from vbi_twin.core.parametric import (DEFAULT_CLASSES, DEFAULT_DEPTHS, DEFAULT_SLAB_LENGTHS,
                                      DEFAULT_VOIDS,
                                      DEFAULT_ROUGH_PATCH, DEFAULT_RUN_IN, DEFAULT_SEEDS,
                                      parse_speeds, parse_values, plan_study, SPECS,
                                      STUDY_NAMES)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``study`` subcommand."""
    p = sub.add_parser(
        'study', help='parametric studies of the paper (Figs 6-11), speed, roughness, '
                      'settlement',
        description='Run a parametric study of the paper (section 3.3) and write a CSV of every '
                    'run, PNG figures in the paper\'s form and REPORT.md into --out. '
                    'soil-modulus: 1+IM vs E_s (Figs 6, 7; every soil-to-foundation mapping); '
                    'shear-stiffness: vs k_s (Figs 8, 9); slab-length: vs slab length '
                    '(Figs 10, 11); speed: vs speed for the case study and the validation beam; '
                    'roughness: ISO 8608 classes over seeded profiles; diagnostics: what moves '
                    '1+IM (solver, start, definition); settlement: approach-slab distress, 1+IM '
                    'and contact forces against embankment settlement, voids and slab length '
                    'with wheels on tyres and a tensionless soil (--values in m); all: every '
                    'study; vehicle-model (not in all): the HL93 as sprung masses, one rigid '
                    'body and a tractor-semitrailer, intact and settled, at --speeds '
                    '(default 40-120 km/h in steps of 10).')
    p.add_argument('name', choices=STUDY_NAMES + ('all', VEHICLE_MODEL), metavar='NAME',
                   help='one of ' + ', '.join(STUDY_NAMES) + f', all, {VEHICLE_MODEL}')
    add_config_args(p)
    p.add_argument('--speeds', metavar='KMH,...',
                   help='vehicle speeds of the curves in km/h (default 40,60,80,100,120)')
    p.add_argument('--values', metavar='SPEC',
                   help='parameter grid: a,b,c (increasing) or lo:hi[:n] (log-spaced for E_s '
                        'and k_s); for the speed study, speeds in km/h (default 20:140:61)')
    p.add_argument('--jobs', type=int, metavar='N',
                   help='local worker processes (default: the usable CPUs; 1 = serial)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786')
    p.add_argument('--out', default='out/studies', metavar='DIR',
                   help='output folder (default out/studies)')
    p.add_argument('--quiet', action='store_true', help='no progress bar, no summary')
    p.add_argument('--no-roughness', action='store_true',
                   help='with NAME = all: leave out the roughness Monte Carlo')
    p.add_argument('--seeds', type=int, default=DEFAULT_SEEDS, metavar='N',
                   help='roughness: seeded profiles per class and speed '
                        f'(default {DEFAULT_SEEDS})')
    p.add_argument('--classes', default=','.join(DEFAULT_CLASSES), metavar='A,B,...',
                   help='roughness: ISO 8608 classes (default A,B,C,D)')
    p.add_argument('--rough-patch', type=float, default=DEFAULT_ROUGH_PATCH, metavar='M',
                   help='roughness: tyre-patch length in m, at least the configuration\'s '
                        f'(default {DEFAULT_ROUGH_PATCH:g})')
    p.add_argument('--run-in', type=float, default=DEFAULT_RUN_IN, metavar='M',
                   help='roughness: rough approach road before slab 1 in m, at least the '
                        f'configuration\'s start gap (default {DEFAULT_RUN_IN:g})')
    p.add_argument('--depths', default=','.join(f'{d:g}' for d in DEFAULT_DEPTHS),
                   metavar='H,...',
                   help='soil-modulus: depths H (m) of the Vlasov variants (default 0.5,1,2,5)')
    p.add_argument('--no-mappings', action='store_true',
                   help='soil-modulus: only the given mapping, no comparison variants')
    p.add_argument('--voids', default=','.join(f'{v:g}' for v in DEFAULT_VOIDS),
                   metavar='M,...',
                   help='settlement: void lengths (m, from the abutment end) of the void '
                        'series (default 0,0.5,...,3)')
    p.add_argument('--slab-lengths', default=','.join(f'{v:g}' for v in DEFAULT_SLAB_LENGTHS),
                   metavar='M,...',
                   help='settlement: slab 1 lengths (m) of the slab-length series '
                        '(default 3,4.5,6,9,12)')
    p.add_argument('--history-speed', type=float, metavar='KMH',
                   help='speed of the time-history runs (default: the configuration\'s)')
    p.add_argument('--no-plots', action='store_true', help='CSVs and report only')
    p.set_defaults(func=cmd_study)


def _lengths(text: str, option: str = '--depths', zero: bool = False) -> tuple:
    """Parse a list of lengths in m (> 0, or >= 0 with ``zero``)."""
    try:
        vals = tuple(float(x) for x in text.split(',') if x.strip())
    except ValueError:
        raise ConfigError(option, text, 'lengths in m, e.g. 0.5,1,2') from None
    if not vals or any(not (v >= 0 if zero else v > 0) or v == float('inf') for v in vals):
        raise ConfigError(option, text, 'one or more lengths ' + ('>= 0' if zero else '> 0')
                          + ' m')
    return vals


#: Address schemes of Dask's communication layer.
SCHEDULER_SCHEMES = ('tcp', 'tls', 'inproc', 'ucx', 'ws', 'wss')


def check_scheduler(address: str) -> None:
    """
    Check the form of a Dask scheduler address, ``SCHEME://HOST:PORT``.

    ``inproc://`` addresses have no port.

    Raises
    ------
    ConfigError
        Naming ``--scheduler`` and what is allowed.

    """
    allowed = ('a Dask scheduler address SCHEME://HOST:PORT with SCHEME one of '
               + ', '.join(SCHEDULER_SCHEMES) + ' and PORT in [1, 65535], e.g. '
               'tcp://127.0.0.1:8786')
    scheme, sep, rest = address.strip().partition('://')
    if not sep or scheme not in SCHEDULER_SCHEMES or not rest:
        raise ConfigError('--scheduler', address, allowed)
    if scheme == 'inproc':
        return
    host, colon, port = rest.rpartition(':')
    if not colon or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ConfigError('--scheduler', address, allowed)


def _phase(phases: dict, name: str, t0: float) -> float:
    """Record the wall time (s) of phase ``name`` since ``t0``; return the time now."""
    now = time.perf_counter()
    phases[name] = now - t0
    return now


def cmd_study(args: argparse.Namespace) -> int:
    """Plan, run, write, plot and report; return the exit code."""
    from vbi_twin.study import report, runner
    phases = {}
    t_phase = time.perf_counter()
    base = config_from_args(args)
    if args.name == VEHICLE_MODEL:
        if args.values:
            raise ConfigError('--values', args.values, f'nothing: the {VEHICLE_MODEL} study '
                              'runs at the speeds of --speeds')
        if args.jobs is not None and args.jobs < 1:
            raise ConfigError('--jobs', args.jobs, 'an integer >= 1')
        if args.scheduler is not None:
            check_scheduler(args.scheduler)
        from vbi_twin.study import vehicle_model
        return vehicle_model.run(args, base)
    names: List[str] = list(STUDY_NAMES) if args.name == 'all' else [args.name]
    if args.name == 'all' and args.no_roughness:
        names.remove('roughness')
    if args.name == 'all' and args.values:
        raise ConfigError('--values', args.values, 'a single study (the grids differ)')
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError('--jobs', args.jobs, 'an integer >= 1')
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    speeds = parse_speeds(args.speeds)
    classes = tuple(c.strip().upper() for c in args.classes.split(',') if c.strip())
    if not classes:
        raise ConfigError('--classes', args.classes, 'ISO 8608 classes, e.g. A,B,C,D')
    depths = _lengths(args.depths)
    voids = _lengths(args.voids, '--voids', zero=True)
    slab_lengths = _lengths(args.slab_lengths, '--slab-lengths')
    plans = []
    for name in names:
        values = parse_values(args.values, SPECS[name]) if args.values else None
        plans.append(plan_study(name, base, speeds, values, depths=depths, seeds=args.seeds,
                                classes=classes, history_speed_kmh=args.history_speed,
                                mappings=not args.no_mappings, rough_patch=args.rough_patch,
                                run_in=args.run_in, voids=voids,
                                slab_lengths=slab_lengths))
    out = check_output_dir('--out', args.out)
    t_phase = _phase(phases, 'plan', t_phase)
    jobs = args.jobs if args.jobs is not None else runner.default_jobs()
    n = sum(len(p.cases) for p in plans)
    bar = None
    progress = None
    if not args.quiet:
        import tqdm
        tqdm.tqdm.monitor_interval = 0  # no monitor thread (the pool forks)
        bar = tqdm.tqdm(total=n, file=sys.stderr, unit='run', desc=args.name, leave=False,
                        dynamic_ncols=True)
        progress = bar.update
    finish = None
    if not args.no_plots and not args.scheduler and jobs > 1:
        import functools
        from vbi_twin.study import plots  # noqa: F401  (imported once, before the fork)
        from vbi_twin.study.figures import draw_study
        finish = functools.partial(draw_study, out=out)   # on the workers, beside the runs
    try:
        runs, info = runner.execute(plans, jobs, args.scheduler, progress, finish)
    finally:
        if bar is not None:
            bar.close()
    t_phase = _phase(phases, 'runs', t_phase)
    tables = {}
    for run in runs:
        name = run.plan.spec.name
        tables[name] = [runner.write_csv(out / f'{name}.csv', run.rows)]
        h = runner.write_history_csv(out / f'{name}_history.csv', run)
        if h:
            tables[name].append(h)
        if name == 'roughness':
            from vbi_twin.core.parametric import roughness_summary
            tables[name].append(runner.write_csv(out / 'roughness_summary.csv',
                                                 roughness_summary(run.rows)))
    t_phase = _phase(phases, 'csv', t_phase)
    figures = {}
    if finish is not None:
        figures = {run.plan.spec.name: run.finished for run in runs}
    elif not args.no_plots:
        from vbi_twin.study.figures import draw_figures
        figures = draw_figures(runs, out, 1)
    t_phase = _phase(phases, 'figures', t_phase)
    written = [p for run in runs for p in tables[run.plan.spec.name]
               + figures.get(run.plan.spec.name, [])]
    written.append(report.write_report(out, runs, info, base, args.name,
                                       None if args.no_plots else figures))
    _phase(phases, 'report', t_phase)
    meta = {'study': args.name, 'mode': info.mode, 'workers': info.workers,
            'chunks': info.chunks, 'runs': info.runs, 'wall_s': info.wall_s,
            'warm_up_s': info.warm_up_s, 'runs_per_s': info.runs_per_s,
            'sides': report.side_meta(base), 'phases_s': phases, 'studies': info.studies}
    (out / 'run_info.json').write_text(json.dumps(meta, indent=2) + '\n')
    if not args.quiet:
        sys.stdout.write(f'{info.runs} runs ({info.mode}, {info.workers} worker'
                         f'{"s" if info.workers != 1 else ""}, {info.chunks} chunks) in '
                         f'{info.wall_s:.1f} s: {info.runs_per_s:.1f} runs/s\n')
        for p in written:
            sys.stdout.write(f'  {p}\n')
    return 0
