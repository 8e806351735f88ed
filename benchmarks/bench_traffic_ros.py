"""
Soak benchmark of the live twin with traffic: 1000 trucks over one simulated hour, lockstep.

The synthetic feed of ``bench_traffic.py`` (Poisson arrivals, FHWA classes 5-13, 60-100 km/h,
both directions) is written to a CSV file and run with ``vbi-twin launch --traffic FEED``:
bridge, truck and monitor nodes as processes on this machine (LOCALHOST discovery, their own
ROS domain).  Printed, with the checks:

- no lost crossing: the launched twin reports the same crossings as the in-process stream
  (:class:`vbi_twin.core.stream.TrafficStream`) of the same feed, every vehicle in one, all
  complete, and the same 1+IM (largest relative difference printed);
- memory: the resident set size (VmRSS) of each node process, sampled every ``--every``
  seconds with the bridge's simulated time (its heartbeat file); the largest value in the last
  quarter of the simulated time is less than 10 % above the largest in the first quarter;
- the wall time and the real-time factor, and the steps that needed an exchange.

Usage: ``python benchmarks/bench_traffic_ros.py [--vehicles N] [--duration S] [--quick]``
(``--quick``: 60 trucks over 6 simulated minutes).  Exit code 1 if a check fails.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, List, Tuple

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_traffic import feed_lines  # noqa: E402  (benchmarks/ is no package)

from vbi_twin.core.stream import TrafficStream  # noqa: E402
from vbi_twin.core.traffic import vehicles_from_records  # noqa: E402
from vbi_twin.io.config_files import load_config  # noqa: E402
from vbi_twin.io.traffic import read_csv  # noqa: E402

CASE = ROOT / 'config' / 'la_son_tuy_loan.yaml'


def rss_kib(pid: int) -> int:
    """Return the VmRSS (KiB) of a process, 0 if it is gone."""
    try:
        with open(f'/proc/{pid}/status') as fh:
            for line in fh:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def sim_time(run_dir: Path, dt: float) -> float:
    """Return the simulated time (s) the bridge has reached, from its heartbeat file."""
    try:
        text = (run_dir / 'vbi_bridge.alive').read_text()
    except OSError:
        return math.nan
    hit = re.search(r'step (\d+)', text)
    return int(hit.group(1)) * dt if hit else math.nan


def growth(samples: List[Tuple[float, int]], total: float) -> Tuple[float, float, float]:
    """(max of the first quarter, max of the last quarter, relative growth)."""
    first = [r for t, r in samples if t <= total / 4]
    last = [r for t, r in samples if t >= 3 * total / 4]
    if not first or not last:
        return math.nan, math.nan, math.nan
    a, b = max(first), max(last)
    return a, b, (b - a) / a


def main(argv: List[str] = None) -> int:
    """Run the soak and print the figures; return 1 if a check fails."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--vehicles', type=int, default=1000)
    ap.add_argument('--duration', type=float, default=3600.0,
                    help='simulated time of the arrivals (s)')
    ap.add_argument('--quick', action='store_true', help='60 trucks over 360 s')
    ap.add_argument('--seed', type=int, default=6)
    ap.add_argument('--every', type=float, default=2.0, help='wall s between RSS samples')
    ap.add_argument('--domain-id', type=int, default=211 + os.getpid() % 20,
                    help='ROS domain (default 211-230: outside the tests\' range)')
    args = ap.parse_args(argv)
    if args.quick:
        args.vehicles, args.duration = 60, 360.0
    cfg = load_config(str(CASE))
    work = Path(tempfile.mkdtemp(prefix='vbi_soak_'))
    feed = work / 'feed.csv'
    feed.write_text('\n'.join(feed_lines(args.vehicles, args.duration, args.seed)) + '\n')
    run_dir = work / 'run'
    cmd = [sys.executable, '-m', 'vbi_twin.cli', 'launch', '--config', str(CASE), '--traffic',
           str(feed), '--crossings', str(work / 'crossings.csv'), '--json', '--domain-id',
           str(args.domain_id), '--run-dir', str(run_dir), '--log-level', 'warn']
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    pids: Dict[str, int] = {}
    err_lines: List[str] = []

    def read_err() -> None:
        for line in proc.stderr:
            err_lines.append(line)
            hit = re.search(r'started (\w+) \(pid (\d+)\)', line)
            if hit:
                pids[hit.group(1)] = int(hit.group(2))

    reader = threading.Thread(target=read_err, daemon=True)
    reader.start()
    samples: Dict[str, List[Tuple[float, int]]] = {}
    out_box: List[str] = []
    out_reader = threading.Thread(target=lambda: out_box.append(proc.stdout.read()),
                                  daemon=True)
    out_reader.start()
    t_report = time.perf_counter()
    while proc.poll() is None:
        t = sim_time(run_dir, cfg.solver.dt)
        if math.isfinite(t):
            for name, pid in list(pids.items()):
                r = rss_kib(pid)
                if r:
                    samples.setdefault(name, []).append((t, r))
        if time.perf_counter() - t_report > 300.0:       # progress, in case the run is cut
            t_report = time.perf_counter()
            try:
                done = max(0, len((work / 'crossings.csv').read_text().splitlines()) - 1)
            except OSError:
                done = 0
            rss = ', '.join(f'{n} {ss[-1][1] / 1024:.1f} MiB' for n, ss in sorted(samples.items()))
            print(f'  ... {t_report - t0:.0f} s wall: {t:.0f} s simulated, {done} crossings, '
                  f'RSS {rss}', flush=True)
        time.sleep(args.every)
    wall = time.perf_counter() - t0
    out_reader.join(timeout=10)
    reader.join(timeout=10)
    try:
        res = json.loads(out_box[0])
    except (IndexError, ValueError):
        sys.stdout.write('the launch gave no result:\n' + ''.join(err_lines[-40:]))
        return 1
    tw = res['twin']
    got = tw['crossings']
    print(f'ROS traffic soak (lockstep): {args.vehicles} trucks over {args.duration:.0f} s on '
          f'{CASE.name}; exit code {proc.returncode} ({tw["status"]})')
    sim = res['steps'] * cfg.solver.dt if res.get('steps') else math.nan
    print(f'  wall {wall:.1f} s (launch included) for {sim:.1f} s simulated: '
          f'{tw["realtime_factor"]:.2f} x real time (bridge); {tw["steps_exchanged"]} of '
          f'{res["steps"]} steps with a truck on the corridor')
    print(f'  trucks dropped: {len(tw.get("dropped") or [])}; a silent but alive truck waited '
          f'for {tw.get("silent_truck_waits")} time(s); monitor gap steps {tw.get("gap_steps")}')
    t1 = time.perf_counter()
    ref = list(TrafficStream(cfg, vehicles_from_records(read_csv(feed.read_text().splitlines()),
                                                        gravity=cfg.solver.gravity)))
    t_ref = time.perf_counter() - t1
    names = [n for c in got for n in c['vehicles']]
    same = len(got) == len(ref) and all(
        sorted(c['vehicles']) == sorted(r.vehicles) for c, r in zip(got, ref))
    rel = max((abs(c['impact_factor'] / r.impact_factor - 1.0) for c, r in zip(got, ref)),
              default=math.nan)
    ok_cross = (proc.returncode == 0 and same and len(set(names)) == len(names) == args.vehicles
                and all(c['complete'] for c in got) and rel < 1e-6)
    print(f'  crossings: {len(got)} (in-process stream {len(ref)}, {t_ref:.1f} s), '
          f'{len(set(names))} vehicles in them, {sum(not c["complete"] for c in got)} '
          f'incomplete, same vehicles: {same}, largest 1+IM rel. difference {rel:.1e} -> '
          f'{"OK" if ok_cross else "FAIL"}')
    ok_mem = True
    for name, ss in sorted(samples.items()):
        a, b, g = growth(ss, sim)
        ok = math.isfinite(g) and g < 0.10
        ok_mem &= ok
        print(f'  RSS {name}: {len(ss)} samples, max {a / 1024:.1f} MiB in the first quarter, '
              f'{b / 1024:.1f} MiB in the last: growth {g * 100:+.2f} % (limit 10 %) -> '
              f'{"OK" if ok else "FAIL"}')
    return 0 if ok_cross and ok_mem else 1


if __name__ == '__main__':
    sys.exit(main())
