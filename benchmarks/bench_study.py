"""
Benchmark of the study engine: ``vbi-twin study all --no-roughness`` with 1 and 2 jobs.

Prints, for each run of the command in a fresh interpreter: the end-to-end wall time
(imports, runs, CSVs, figures, report) and CPU time, the run phase and its runs per second
(from the ``run_info.json`` the command writes), and the speed-up of 2 jobs over 1 from the
best of alternated repeats (the machine is shared).  The target is ``--jobs 2`` under 60 s
end to end on this 2-core machine.

Also measured:

* the numba compile cost: the same ``--jobs 2`` command with an empty ``NUMBA_CACHE_DIR``
  (cold) against the warm cache (the parent compiles once and forks the workers, so the
  workers never compile);
* structure reuse: the soil-modulus cases run serially in this process with the structural
  cache kept (cases grouped by structure, as the runner does) and with it cleared before
  every case (assembly, modes and factorisations redone per run);
* ``--all``: ``study all --jobs 2`` (every study, the roughness Monte Carlo included) against
  the target of 30 s end to end, with the command's phases and the runs and CPU seconds of
  each study (``phases_s`` and ``studies`` of ``run_info.json``);
* ``--phases [STUDY]``: where the time goes, from cProfile: the parent process of
  ``study all --jobs 2`` (planning, kernel warm-up, runs, CSVs, figures, report) and STUDY run
  serially (time-stepping kernels, quasi-static reference, structure builds, the rest);
* optionally (``--dask``) the same study on a 2-worker ``LocalCluster`` on 127.0.0.1.

The machine is shared with other jobs; ``uptime`` load is printed with the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import resource
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
VBI = [sys.executable, '-m', 'vbi_twin.cli']


def _load() -> str:
    try:
        return ', '.join(f'{x:.2f}' for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return 'n/a'


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_command(args: list, out: Path, env: dict | None = None) -> dict:
    """Run ``vbi-twin study ...`` in a fresh interpreter; return timings."""
    t0 = time.perf_counter()
    c0 = _child_cpu()
    proc = subprocess.run(VBI + args + ['--out', str(out), '--quiet'], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f'{" ".join(args)} failed ({proc.returncode}): {proc.stderr}')
    info = json.loads((out / 'run_info.json').read_text())
    info['end_to_end_s'] = wall
    info['cpu_s'] = _child_cpu() - c0
    return info


def _print(label: str, info: dict) -> None:
    print(f'{label:38s} end-to-end {info["end_to_end_s"]:6.1f} s (cpu {info["cpu_s"]:5.1f} s) | '
          f'run phase {info["wall_s"]:6.1f} s, {info["runs"]} runs, '
          f'{info["runs_per_s"]:5.1f} runs/s ({info["mode"]}, {info["workers"]} worker(s), '
          f'{info["chunks"]} chunks, warm-up {info["warm_up_s"]:.2f} s)   [load {_load()}]')


#: Target of ``study all --jobs 2`` end to end on this 2-core machine (s).
ALL_TARGET_S = 30.0


def print_profile(info: dict) -> None:
    """Print the phases of the command and the runs and CPU per study from run_info.json."""
    phases = info.get('phases_s', {})
    print('  phases (wall s): ' + ', '.join(f'{k} {v:.1f}' for k, v in phases.items())
          + f' (warm-up {info["warm_up_s"]:.1f} of the runs)')
    studies = info.get('studies', {})
    total = sum(v['cpu_s'] for v in studies.values()) or 1.0
    print(f'  {"study":16s} {"runs":>5s} {"distinct":>8s} {"CPU s":>7s} {"share":>6s}')
    for name, v in studies.items():
        print(f'  {name:16s} {v["runs"]:5d} {v["distinct"]:8d} {v["cpu_s"]:7.1f} '
              f'{100 * v["cpu_s"] / total:5.1f} %')
    print(f'  {"all":16s} {sum(v["runs"] for v in studies.values()):5d} {"":8s} '
          f'{total:7.1f}   (CPU of the workers on the runs)')


def bench_all(tmp: Path, env: dict, repeat: int) -> None:
    """``study all --jobs 2`` (every study, figures, report) ``repeat`` times, warm cache."""
    for k in range(repeat):
        info = run_command(['study', 'all', '--jobs', '2'], tmp / 'all', env)
        _print(f'study all --jobs 2 (#{k + 1})', info)
        print_profile(info)
        print(f'  target < {ALL_TARGET_S:.0f} s end to end: '
              f'{"met" if info["end_to_end_s"] < ALL_TARGET_S else "NOT met"} '
              f'({info["end_to_end_s"]:.1f} s wall, {info["cpu_s"]:.1f} s CPU)')


def bench_jobs(tmp: Path, env: dict, repeat: int) -> None:
    """Jobs 1 vs 2 with a warm numba cache, alternated ``repeat`` times; best of each."""
    base = ['study', 'all', '--no-roughness']
    run_command(['study', 'speed', '--values', '40,60', '--no-plots'], tmp / 'prime', env)
    best: dict = {}
    for k in range(repeat):
        for jobs in (1, 2):
            info = run_command(base + ['--jobs', str(jobs)], tmp / f'j{jobs}', env)
            _print(f'study all --no-roughness --jobs {jobs} (#{k + 1})', info)
            if jobs not in best or info['wall_s'] < best[jobs]['wall_s']:
                best[jobs] = info
    one, two = best[1], best[2]
    same = all((tmp / 'j1' / n).read_bytes() == (tmp / 'j2' / n).read_bytes()
               for n in ('soil-modulus.csv', 'shear-stiffness.csv', 'slab-length.csv',
                         'speed.csv', 'diagnostics.csv'))
    print(f'best of {repeat}: --jobs 1 {one["runs_per_s"]:.1f} runs/s, --jobs 2 '
          f'{two["runs_per_s"]:.1f} runs/s; speed-up of 2 jobs over 1: run phase '
          f'{one["wall_s"] / two["wall_s"]:.2f} x, end to end '
          f'{one["end_to_end_s"] / two["end_to_end_s"]:.2f} x; CSVs identical: {same}; '
          f'target --jobs 2 < 60 s end to end: '
          f'{"met" if two["end_to_end_s"] < 60 else "NOT met"} ({two["end_to_end_s"]:.1f} s)')


def bench_cold_cache(tmp: Path, env: dict) -> None:
    """Time the --jobs 2 command with an empty numba cache directory."""
    cold = dict(env, NUMBA_CACHE_DIR=str(tmp / 'empty_numba_cache'))
    info = run_command(['study', 'all', '--no-roughness', '--jobs', '2'], tmp / 'cold', cold)
    _print('same, cold numba cache', info)
    print(f'  -> kernel compile in the parent: {info["warm_up_s"]:.1f} s (once; forked workers '
          'inherit the compiled code)')


def bench_structure_reuse() -> None:
    """Time the structural build (assembly, modes, factors) against one run, serially."""
    import numpy as np
    from vbi_twin.core import parametric as study
    from vbi_twin.core.config import VbiConfig
    from vbi_twin.core.model import build_model, structural_model
    from vbi_twin.study.runner import single_threaded_blas, warm_up
    warm_up()
    plan = study.plan_study('soil-modulus', VbiConfig(), mappings=False)
    cases = list(plan.grid_cases)
    builds, runs = [], []
    with single_threaded_blas():
        for rep in range(3):
            for c in cases[::len(plan.speeds_kmh)]:  # one case per structure
                structural_model.cache_clear()
                t0 = time.perf_counter()
                build_model(c.config)
                builds.append(time.perf_counter() - t0)
            for c in cases:
                t0 = time.perf_counter()
                study.run_case(c)  # structure cached: the run alone
                runs.append(time.perf_counter() - t0)
    b, r = float(np.median(builds)), float(np.median(runs))
    per = len(plan.speeds_kmh)
    print(f'structure reuse: building one structure (assembly, modes, 2 factorisations) '
          f'{b * 1e3:.1f} ms, one case-study run with it cached {r * 1e3:.1f} ms (medians); '
          f'sharing it over the {per} speeds saves {(per - 1) * b * 1e3:.0f} ms per structure, '
          f'{100 * (per - 1) * b / (per * (r + b)):.0f} % of the rebuilt-every-run time')


def bench_dask(tmp: Path, env: dict) -> None:
    """Time the study on a 2-worker LocalCluster on 127.0.0.1 (start-up excluded)."""
    from distributed import LocalCluster
    with LocalCluster(host='127.0.0.1', n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=40) as cluster:
        info = run_command(['study', 'all', '--no-roughness', '--scheduler',
                            cluster.scheduler_address], tmp / 'dask', env)
    _print('same on Dask LocalCluster (2 workers)', info)


#: Parent-process phases of ``study ...`` (module path suffix, function) -> label.
PARENT_PHASES = (
    ('planning the cases', (('parametric/plan.py', 'plan_study'),)),
    ('kernel warm-up (numba cache load)', (('study/runner.py', 'warm_up'),)),
    ('runs (pool: waiting for the workers)', (('study/runner.py', 'execute'),),
     (('study/runner.py', 'warm_up'),)),
    ('CSVs', (('study/runner.py', 'write_csv'), ('study/runner.py', 'write_history_csv'))),
    ('figures', (('study/figures.py', 'draw_figures'),)),
    ('report', (('study/report.py', 'write_report'),)),
)

#: Phases of one run (serial profile) -> label.
RUN_PHASES = (
    ('time-stepping kernels', (('kernels/coupled_loops.py', 'run_block_steps'),
                               ('kernels/tensionless_loops.py', 'tl_run_block_steps'),
                               ('kernels/batched.py', 'run_batch'))),
    ('quasi-static reference (influence lines)', (('kernels/operators.py',
                                                   'influence_series'),)),
    ('structure build (assembly, modes, factors)', (('core/model.py', 'structural_model'),)),
    ('tensionless contact model', (('core/tensionless.py', 'contact_model'),)),
    ('BLAS thread limiter', (('study/runner.py', 'single_threaded_blas'),)),
    ('numba compile (cold cache only)', (('numba/core/dispatcher.py', '_compile_for_args'),)),
)


def _cumulative(stats: dict, targets: tuple) -> float:
    total = 0.0
    for (path, _line, func), (_cc, _nc, _tt, ct, _callers) in stats.items():
        if any(path.endswith(p) and func == f for p, f in targets):
            total += ct
    return total


def profile_command(args: list, out: Path, env: dict) -> tuple:
    """Run ``vbi-twin ...`` under cProfile in a fresh interpreter; return (stats, wall s)."""
    import pstats
    prof = out.with_suffix('.prof')
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, '-m', 'cProfile', '-o', str(prof)] + VBI[1:] + args
                          + ['--out', str(out), '--quiet'], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=1800, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f'{" ".join(args)} failed ({proc.returncode}): {proc.stderr}')
    return pstats.Stats(str(prof)).stats, wall


def _table(title: str, wall: float, stats: dict, phases: tuple) -> None:
    print(f'{title}: {wall:.1f} s wall   [load {_load()}]')
    rest = wall
    for label, targets, *minus in phases:
        s = _cumulative(stats, targets) - sum(_cumulative(stats, m) for m in minus)
        rest -= s
        print(f'  {label:44s} {s:7.2f} s  {100 * s / wall:5.1f} %')
    print(f'  {"everything else":44s} {rest:7.2f} s  {100 * rest / wall:5.1f} %')


def bench_phases(tmp: Path, env: dict, study: str) -> None:
    """Where the time of ``study all --jobs 2`` and of one serial study goes (cProfile)."""
    stats, wall = profile_command(['study', 'all', '--jobs', '2'], tmp / 'phases_all', env)
    _table('study all --jobs 2, parent process (imports are in "everything else")', wall,
           stats, PARENT_PHASES)
    stats, wall = profile_command(['study', study, '--jobs', '1', '--no-plots'],
                                  tmp / 'phases_serial', env)
    _table(f'study {study} --jobs 1 --no-plots (the work of a worker)', wall, stats,
           RUN_PHASES)


def main() -> int:
    """Run the benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--dask', action='store_true', help='also run on a Dask LocalCluster')
    parser.add_argument('--no-cold', action='store_true', help='skip the cold-cache run')
    parser.add_argument('--phases', metavar='STUDY', nargs='?', const='speed',
                        help='only the cProfile phase tables: study all --jobs 2 and STUDY '
                             'serially (default speed)')
    parser.add_argument('--all', action='store_true',
                        help='only study all --jobs 2 (every study) with its profile per study')
    parser.add_argument('--repeat', type=int, default=2,
                        help='alternated runs of --jobs 1 and 2 (best of each; default 2)')
    args = parser.parse_args()
    env = dict(os.environ)
    env.setdefault('NUMBA_CACHE_DIR', str(ROOT / '.venv' / 'numba_cache'))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    print(f'cpus: {os.cpu_count()}, NUMBA_CACHE_DIR={env["NUMBA_CACHE_DIR"]}')
    with tempfile.TemporaryDirectory(prefix='bench_study_') as d:
        tmp = Path(d)
        if args.phases:
            bench_phases(tmp, env, args.phases)
            return 0
        if args.all:
            bench_all(tmp, env, max(1, args.repeat))
            return 0
        bench_jobs(tmp, env, max(1, args.repeat))
        if not args.no_cold:
            bench_cold_cache(tmp, env)
        bench_structure_reuse()
        if args.dask:
            bench_dask(tmp, env)
    return 0


if __name__ == '__main__':
    sys.exit(main())
