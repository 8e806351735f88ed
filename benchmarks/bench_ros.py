"""
Speed of the live twin (ROS 2 nodes as processes) and the error of its coupling scheme.

Runs ``vbi-twin launch`` on the case study (La Son - Tuy Loan, 33 m deck, 6 m slabs, HL93 at
100 km/h) and prints:

1. lockstep with 1 truck: simulated time / wall time (target >= 5 x real time), with the
   launch's default block coupling (one exchange per ``solver.block_steps`` = 20 steps) per
   executor, with the staggered coupling (one exchange per step) for comparison;
2. lockstep with 20 trucks on the corridor, from 1, 2 and 4 truck nodes (target >= 1 x);
3. realtime with 20 trucks at 1 kHz steps: the surface -> truck -> bridge round trip (median,
   p99), the lag behind the wall clock of every step and of the last step of every exchange
   (median, p99, worst) and the steps late by more than one exchange period;
   the 1-truck and 20-truck lockstep runs (one truck node) and the realtime run also with
   every HL93 as a tractor-semitrailer (rigid bodies with pitch, ``model:
   tractor_semitrailer``), the runs of the two models alternating, with the ratio
   articulated / sprung (x real time in lockstep; CPU per step in realtime);
4. the block and staggered schemes the graph runs against the fully coupled (iterated) one
   in-process, on 1+IM for speeds 40..120 km/h (target: within 0.5 %).

Before the lockstep cases it measures the floor under them (``ros_floor.py``): a bare rclpy
round trip between two processes, whose inverse (with 1 ms steps) is the fastest a lockstep
run could go on this machine at that moment; each case prints its round trip as a multiple of
that floor.  Timings depend on the machine and on what else runs on it: the load average is
printed.
With ``--against REF`` every launched case also runs on the code of the git revision ``REF``
(checked out in a temporary worktree, run from the same virtual environment), the runs of the
two alternating, and prints both figures with their ratio: a before/after comparison in one
run, on the same machine load.
``--models`` runs only the sprung / articulated pairs (and no coupling study).
Usage: ``python benchmarks/bench_ros.py [--repeat N] [--quick] [--models] [--json FILE]
[--against REF]``.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import ros_floor  # (benchmarks/ is on sys.path when this script runs)

from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.simulate import simulate
from vbi_twin.io.config_files import load_config
from vbi_twin.study.vehicle_model import PITCH_RADIUS

ROOT = Path(__file__).resolve().parents[1]
CASE = str(ROOT / 'config' / 'la_son_tuy_loan.yaml')


#: The HL93 as rigid bodies: tractor and semitrailer with the pitch radius of gyration of
#: ``vbi-twin study vehicle-model`` (the lumped default inertias make it move exactly as the
#: sprung masses: the same kernel cost, but no pitch to speak of).
ARTICULATED = 'tractor_semitrailer'
ARTICULATED_KEYS = {'model': ARTICULATED, 'pitch_radius': PITCH_RADIUS}


def fleet_yaml(n: int, model: str = 'sprung_mass') -> str:
    """
    Params file of ``n`` HL93 trucks on the corridor, both directions, as ``model``.

    The articulated trucks take :data:`ARTICULATED_KEYS`.

    Odd trucks drive toward -x; entry times 0.1 s apart and speeds 60..100 km/h, so that
    most of them are on the corridor at the same time.
    """
    lines = ['/**:', '  ros__parameters:', '    vehicles:',
             '      names: [' + ', '.join(f't{i:02d}' for i in range(n)) + ']']
    for i in range(n):
        speed = (60.0 + 40.0 * ((i * 7) % n) / max(n - 1, 1)) / 3.6
        keys = (f'model: {model}, pitch_radius: {PITCH_RADIUS!r}' if model == ARTICULATED
                else f'model: {model}')
        lines.append(f'      t{i:02d}: {{preset: hl93, {keys}, speed: {speed!r}, '
                     f'entry_time: {0.1 * i!r}, direction: {1 if i % 2 == 0 else -1}, '
                     'start_gap: 2.0}')
    return '\n'.join(lines) + '\n'


def on_corridor(cfg: VbiConfig) -> int:
    """Largest number of trucks with an axle on the corridor at the same time."""
    from vbi_twin.core.model import build_model
    from vbi_twin.core.stepper import FleetStepper
    md = build_model(cfg)
    fl = FleetStepper(md.fleet, md.structure.nm, md.profile)
    best = 0
    for k in range(0, md.n_steps, 10):
        x, _ = fl.kinematics(k * md.dt)
        inside = (x >= 0.0) & (x <= cfg.corridor_length)
        best = max(best, len(set(md.fleet.vehicle[inside].tolist())))
    return best


def launch(args: list, domain: int, tree: str = '') -> dict:
    """
    Run ``vbi-twin launch --json`` and return its result (raises on failure).

    ``tree``: run the code of this source tree instead of the installed one (its first
    directory on PYTHONPATH, its own numba cache).
    """
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    if tree:
        env['PYTHONPATH'] = tree
        env['NUMBA_CACHE_DIR'] = str(Path(tree) / '.numba_cache')
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--json', '--quiet',
           '--log-level', 'warn', '--domain-id', str(domain), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600,
                          check=False)
    if proc.returncode != 0:
        # the monitor's lift-off warnings would bury the reason
        lines = [ln for ln in proc.stderr.splitlines() if 'lift-off' not in ln]
        try:
            tw = json.loads(proc.stdout)['twin']
            why = f'{tw["status"]}; nodes {tw["nodes"]}; dropped {tw["dropped"]}'
        except (ValueError, KeyError, TypeError):
            why = 'no result'
        raise RuntimeError(f'launch {" ".join(args)} failed ({proc.returncode}): {why}\n'
                           + '\n'.join(lines[-40:]))
    return json.loads(proc.stdout)


def machine_probe(cfg: VbiConfig) -> float:
    """
    In-process case-study speed (x real time) right now: how contended the machine is.

    About 100-140 x on the idle 2-core build machine; much less while other jobs run.
    """
    best = 0.0
    for _ in range(3):
        res = simulate(cfg)
        best = max(best, res.t[-1] / res.wall_s)
    return best


def cpu_per_step(res: dict) -> dict:
    """CPU ms per simulated step of each node process of a launched run (start-up excluded)."""
    steps = max(int(res['steps']), 1)
    return {name: 1e3 * n['cpu_s'] / steps for name, n in res['twin']['nodes'].items()
            if n.get('cpu_s') is not None}


def cpu_text(res: dict) -> str:
    """``bridge 0.31, truck 0.22, monitor 0.15 ms (sum 0.68 ms)``."""
    per = cpu_per_step(res)
    short = {k: k.replace('vbi_', '').replace('truck_', 'truck') for k in per}
    return (', '.join(f'{short[k]} {v:.2f}' for k, v in per.items())
            + f' ms (sum {sum(per.values()):.2f} ms)')


def fmt_q(q: dict) -> str:
    return f'median {q["median"]:.3f} ms, p99 {q["p99"]:.3f} ms, max {q["max"]:.3f} ms'


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--repeat', type=int, default=3, help='runs per lockstep case (best kept)')
    ap.add_argument('--quick', action='store_true', help='one run each, fewer speeds')
    ap.add_argument('--json', metavar='FILE', help='also write the figures as JSON')
    ap.add_argument('--models', action='store_true', help='only the sprung / articulated '
                    'HL93 pairs (lockstep 1 and 20 trucks, realtime 20 trucks)')
    ap.add_argument('--domain-id', type=int, default=100 + os.getpid() % 100)
    ap.add_argument('--against', metavar='REF', help='also run every launched case on the '
                    'code of this git revision, alternating, and print the ratios')
    opts = ap.parse_args()
    before = checkout(opts.against) if opts.against else ''
    try:
        return run_all(opts, before)
    finally:
        if before:
            subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force', before],
                           check=False, capture_output=True)


def checkout(ref: str) -> str:
    """Check ``ref`` out in a temporary git worktree; return its path."""
    path = tempfile.mkdtemp(prefix='bench_ros_before_')
    subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', '--force', path, ref],
                   check=True, capture_output=True)
    return path


def compare(after: list, before: list) -> str:
    """`` [before: 3.10 x; after / before 1.02]``: the best realtime factors of both."""
    if not before:
        return ''
    a = max(r['twin']['realtime_factor'] for r in after) if after else float('nan')
    b = max(r['twin']['realtime_factor'] for r in before)
    return f' [before: {b:.2f} x; after / before {a / b:.2f}]'


def lockstep_line(out: dict, label: str, runs: tuple, target: float, ref, floor: dict,
                  case_cfg: VbiConfig) -> None:
    """Print one lockstep case (``runs``: this tree's and the ``--against`` tree's)."""
    runs, runs_before = runs
    if not runs:
        out['lockstep'][label] = {'failed': True}
        return
    probe = machine_probe(case_cfg)
    best = max(runs, key=lambda r: r['twin']['realtime_factor'])
    factors = [r['twin']['realtime_factor'] for r in runs]
    rel = abs(best['impact_factor'] / ref.impact_factor - 1.0)
    tw = best['twin']
    print(f'{label}: {max(factors):.2f} x real time (best of {len(runs)}; all '
          f'{", ".join(f"{f:.2f}" for f in factors)}), target >= {target:g} x '
          f'[{"ok" if max(factors) >= target else "MISSED"}]; round trip '
          f'{fmt_q(tw["round_trip_ms"])}; 1+IM {best["impact_factor"]:.6f}, rel. diff '
          f'to simulate() {rel:.1e}; round trip / bare round trip '
          f'{tw["round_trip_ms"]["median"] / floor["median"]:.1f}; machine probe '
          f'{probe:.0f} x, load '
          f'{os.getloadavg()[0]:.2f}; CPU per step {cpu_text(best)}'
          + compare(runs, runs_before))
    out['lockstep'][label] = {'realtime_factor': factors, 'target': target,
                              'realtime_factor_before': [
                                  r['twin']['realtime_factor'] for r in runs_before],
                              'round_trip_ms': tw['round_trip_ms'],
                              'impact_factor': best['impact_factor'],
                              'impact_factor_simulate': ref.impact_factor,
                              'rel_diff': rel, 'steps': best['steps'],
                              'machine_probe': probe, 'load': os.getloadavg()[0],
                              'cpu_ms_per_step': cpu_per_step(best)}


def ratio(lockstep: dict, into: dict, sprung: str, articulated: str) -> None:
    """Print and keep the best x real time of ``articulated`` over that of ``sprung``."""
    a, b = lockstep.get(articulated, {}), lockstep.get(sprung, {})
    if 'realtime_factor' not in a or 'realtime_factor' not in b:
        return
    r = max(a['realtime_factor']) / max(b['realtime_factor'])
    cpu = (sum(a['cpu_ms_per_step'].values()), sum(b['cpu_ms_per_step'].values()))
    into[articulated] = r
    print(f'  articulated / sprung: {r:.2f} x the speed ({max(a["realtime_factor"]):.2f} / '
          f'{max(b["realtime_factor"]):.2f} x real time); CPU per step {cpu[0]:.2f} / '
          f'{cpu[1]:.2f} ms')


def realtime_line(out: dict, label: str, res: dict, res_before, cfg20: VbiConfig,
                  case_cfg: VbiConfig) -> None:
    """Print one realtime run; keep the one of least CPU per step under ``label``."""
    probe = machine_probe(case_cfg)
    tw = res['twin']
    per = tw.get('steps_per_exchange') or 1
    period = 1e3 * cfg20.solver.dt * per
    held = tw['exchange_lag_ms']['p99'] < period
    print(f'{label}, 1 kHz, {per} steps per exchange: {res["steps"]} steps in '
          f'{res["wall_s"]:.3f} s wall ({tw["realtime_factor"]:.4f} x); round trip '
          f'{fmt_q(tw["round_trip_ms"])}; lag behind the wall clock of every step '
          f'{fmt_q(tw["lag_ms"])} (a step waits for the last of its block: up to '
          f'{per - 1} ms by construction), of the last step of each exchange '
          f'{fmt_q(tw["exchange_lag_ms"])}; {tw["late_steps"]} of {res["steps"]} steps later '
          f'than one exchange period ({period:g} ms) [{"ok" if held else "MISSED"}: p99 '
          f'exchange lag below one exchange period]; machine probe {probe:.0f} x, load '
          f'{os.getloadavg()[0]:.2f}; CPU per step {cpu_text(res)}')
    if res_before is not None:
        tb = res_before['twin']
        print(f'  before: round trip {fmt_q(tb["round_trip_ms"])}; exchange lag '
              f'{fmt_q(tb["exchange_lag_ms"])}; {tb["late_steps"]} late steps; CPU per step '
              f'{cpu_text(res_before)}')
        out[f'{label} before'] = {'round_trip_ms': tb['round_trip_ms'],
                                  'exchange_lag_ms': tb['exchange_lag_ms'],
                                  'late_steps': tb['late_steps'],
                                  'cpu_ms_per_step': cpu_per_step(res_before)}
    row = {'realtime_factor': tw['realtime_factor'], 'exchange_lag_ms': tw['exchange_lag_ms'],
           'steps_per_exchange': per, 'round_trip_ms': tw['round_trip_ms'],
           'lag_ms': tw['lag_ms'], 'late_steps': tw['late_steps'], 'steps': res['steps'],
           'cpu_ms_per_step': cpu_per_step(res), 'machine_probe': probe}
    kept = out.setdefault('realtime', {}).get(label)
    if kept is None or (sum(row['cpu_ms_per_step'].values())
                        < sum(kept['cpu_ms_per_step'].values())):
        out['realtime'][label] = row


def run_all(opts: argparse.Namespace, before: str) -> int:
    """Run the benchmark (``before``: the tree of ``--against``, or '')."""
    repeat = 1 if opts.quick else max(opts.repeat, 1)
    out = {'load_average': os.getloadavg(), 'cpus': os.cpu_count()}
    print(f'load average {out["load_average"][0]:.2f} on {out["cpus"]} cpus')
    tmp = Path(tempfile.mkdtemp(prefix='bench_ros_'))
    fleet, fleet_a = tmp / 'fleet20.yaml', tmp / 'fleet20_articulated.yaml'
    fleet.write_text(fleet_yaml(20))
    fleet_a.write_text(fleet_yaml(20, ARTICULATED))
    cfg20 = load_config([CASE, str(fleet)])
    simulate(load_config(CASE))     # (the first run loads the compiled kernels)
    ref1 = simulate(load_config(CASE))
    simulate(cfg20)
    ref20 = simulate(cfg20)
    print(f'in-process simulate(): 1 truck {ref1.t[-1] / ref1.wall_s:.0f} x real time, '
          f'20 trucks {ref20.t[-1] / ref20.wall_s:.0f} x real time')
    print(f'20-truck scenario: {len(ref20.t) - 1} steps ({ref20.t[-1]:.2f} s), up to '
          f'{on_corridor(cfg20)} trucks on the corridor at once')

    floor = ros_floor.measure(domain=opts.domain_id)
    out['bare_round_trip_ms'] = floor
    print(f'bare rclpy round trip (2 processes, raw JointState, the twin QoS, EventsExecutor): '
          f'{fmt_q(floor)}; ceiling for a lockstep run with 1 ms steps '
          f'{floor["ceiling_x"]:.2f} x real time (node code and outputs taking no time)')

    block = {'solver.coupling': 'block'}
    ref1 = simulate(with_overrides(load_config(CASE), block))
    ref1s = simulate(with_overrides(load_config(CASE), {'solver.coupling': 'staggered'}))
    ref20 = simulate(with_overrides(cfg20, block))
    ref1a = simulate(with_overrides(load_config(CASE), {
        **block, **{f'vehicles.0.{k}': v for k, v in ARTICULATED_KEYS.items()}}))
    ref20a = simulate(with_overrides(load_config([CASE, str(fleet_a)]), block))
    one, twenty = ['--config', CASE], ['--config', CASE, '--config', str(fleet)]
    # (label, launch arguments, target x real time, reference); a pair alternates its runs
    groups = [
        [('lockstep, 1 truck, EventsExecutor', one, 5.0, ref1),
         ('lockstep, 1 articulated truck (tractor-semitrailer HL93)',
          one + [a for k, v in ARTICULATED_KEYS.items() for a in ('--set', f'vehicles.0.{k}={v}')],
          5.0, ref1a)],
        [('lockstep, 20 trucks, 1 truck node', twenty, 1.0, ref20),
         ('lockstep, 20 articulated trucks, 1 truck node',
          ['--config', CASE, '--config', str(fleet_a)], 1.0, ref20a)],
    ]
    if not opts.models:
        groups += [
            [('lockstep, 1 truck, SingleThreadedExecutor', one + ['--executor', 'single'],
              5.0, ref1)],
            [('lockstep, 1 truck, staggered coupling', one + ['--coupling', 'staggered'], 5.0,
              ref1s)],
            [('lockstep, 20 trucks, 2 truck nodes', twenty + ['--trucks', '2'], 1.0, ref20)],
            [('lockstep, 20 trucks, 4 truck nodes', twenty + ['--trucks', '4'], 1.0, ref20)],
        ]
    out['lockstep'] = {}
    out['articulated_over_sprung'] = {}
    case_cfg = load_config(CASE)
    for group in groups:
        runs = {c[0]: ([], []) for c in group}
        for _ in range(repeat):
            for label, args, _, _ in group:
                for tree, into in [('', 0)] + ([(before, 1)] if before else []):
                    try:
                        runs[label][into].append(launch(args, opts.domain_id, tree))
                    except RuntimeError as exc:
                        print(f'{label}: FAILED run{" (before)" if tree else ""}: {exc}')
        for label, _, target, ref in group:
            lockstep_line(out, label, runs[label], target, ref, floor, case_cfg)
        if len(group) == 2:
            ratio(out['lockstep'], out['articulated_over_sprung'], group[0][0], group[1][0])

    realtime = [('realtime, 20 trucks', twenty + ['--mode', 'realtime'], cfg20)]
    realtime.append(('realtime, 20 articulated trucks',
                     ['--config', CASE, '--config', str(fleet_a), '--mode', 'realtime'],
                     cfg20))
    for i in range(repeat if opts.models else 1):
        for label, args, cfg in realtime:
            try:
                res = launch(args, opts.domain_id)
                res_before = launch(args, opts.domain_id, before) if before else None
            except RuntimeError as exc:
                print(f'{label}: FAILED: {exc}')
                return 1
            realtime_line(out, label, res, res_before, cfg, case_cfg)
    sprung = out['realtime']['realtime, 20 trucks']
    art = out['realtime']['realtime, 20 articulated trucks']
    cpu = [sum(r['cpu_ms_per_step'].values()) for r in (sprung, art)]
    out['articulated_over_sprung']['realtime, 20 trucks: CPU per step'] = cpu[1] / cpu[0]
    print(f'realtime, 20 trucks: CPU per step articulated / sprung {cpu[1] / cpu[0]:.2f} '
          f'({cpu[1]:.2f} / {cpu[0]:.2f} ms); p99 exchange lag {art["exchange_lag_ms"]["p99"]:.2f}'
          f' / {sprung["exchange_lag_ms"]["p99"]:.2f} ms')
    out['realtime_20'] = sprung
    if opts.models:
        if opts.json:
            Path(opts.json).write_text(json.dumps(out, indent=2, default=float))
        return 0

    speeds = [60.0, 100.0] if opts.quick else [40.0, 60.0, 80.0, 100.0, 120.0]
    out['coupling'] = []
    print('block (the graph\'s default) and staggered vs iterated (fully coupled) 1+IM, case '
          'study and the 20-truck scenario:')
    cases = [(f'{kmh:5.0f} km/h', with_overrides(load_config(CASE),
                                                 {'vehicles.0.speed': kmh / 3.6}))
             for kmh in speeds] + [('20 trucks', cfg20)]
    for title, base in cases:
        t0 = time.perf_counter()
        stag = simulate(with_overrides(base, {'solver.coupling': 'staggered'}))
        blk = simulate(with_overrides(base, block))
        it = simulate(with_overrides(base, {'solver.coupling': 'iterated'}))
        wall = time.perf_counter() - t0
        d = blk.impact_factor / it.impact_factor - 1.0
        dm = blk.impact_factor_moment / it.impact_factor_moment - 1.0
        ds = stag.impact_factor / it.impact_factor - 1.0
        print(f'  {title}: block ({blk.config.solver.block_steps} steps) '
              f'{blk.impact_factor:.6f}, staggered {stag.impact_factor:.6f}, iterated '
              f'{it.impact_factor:.6f} ({it.iterations / (len(it.t) - 1):.2f} exchanges per '
              f'step): block {100 * d:+.4f} % (moment-based {100 * dm:+.4f} %), staggered '
              f'{100 * ds:+.4f} % [{wall:.2f} s]')
        out['coupling'].append({'case': title, 'block': blk.impact_factor,
                                'staggered': stag.impact_factor,
                                'iterated': it.impact_factor, 'rel_diff': d,
                                'rel_diff_moment': dm, 'rel_diff_staggered': ds})
    worst = max(max(abs(c['rel_diff']), abs(c['rel_diff_moment'])) for c in out['coupling'])
    print(f'  largest difference of the block scheme {100 * worst:.4f} % (target within '
          f'0.5 %) [{"ok" if worst <= 0.005 else "MISSED"}]')
    if opts.json:
        Path(opts.json).write_text(json.dumps(out, indent=2, default=float))
    return 0


if __name__ == '__main__':
    sys.exit(main())
