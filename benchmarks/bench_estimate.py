"""
Benchmark of the model update: 3 parameters from one crossing of the case study.

The truth is the case study (config/la_son_tuy_loan.yaml) with ``soil.mapping: direct``, the
slab-1 foundation 10x softer than slab 2 and the deck modulus 10 % low; three displacement
sensors (deck midspan, slab midspans) are synthesized from a run of the truth at 500 Hz with
Gaussian noise of 2 % of each channel's peak.  The update starts from the nominal config
(both Winkler moduli ``--k0``, nominal deck modulus) and estimates ``deck.modulus
soil1.winkler soil2.winkler``.  Printed per worker count: the wall time of the update
(warm kernels; the numba cache is loaded before), the CPU time of this process (with one
worker the figure to compare on a shared machine; a pool's workers are not in it), the
forward runs, the iterations and the errors of the estimates against the truth in units of
their reported std.  The target is under 10 s on this 2-core machine (issue 15, section 6).
The machine is shared: the ``uptime`` load is printed with the numbers.

``--crossings N`` fits N crossings of the same truth at once (HL93 at 100, 85, 70 ... km/h):
their runs at a trial point share the structure and go through the batched engine together;
``--one-by-one`` runs every forward run alone (the reference path).

Run: ``.venv/bin/python benchmarks/bench_estimate.py [--workers 1 2] [--repeat 2] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vbi_twin.core import sensors  # noqa: E402
from vbi_twin.core.simulate import simulate  # noqa: E402
from vbi_twin.core.updating import estimate  # noqa: E402
from vbi_twin.io.config_files import load_config  # noqa: E402

E0 = 3.298e10
SENSORS = ['sensors.names=[d_mid, s1_mid, s2_mid]',
           'sensors.d_mid={structure: deck, position: 16.5, quantity: displacement}',
           'sensors.s1_mid={structure: slab1, position: 3.0, quantity: displacement}',
           'sensors.s2_mid={structure: slab2, position: 3.0, quantity: displacement}']


def case(k2: float, k0: float, seed: int, e_start: float = 1.0, crossing: int = 0):
    """Return (start config, measurements, truth) of the benchmark's crossing ``crossing``."""
    path = ROOT / 'config' / 'la_son_tuy_loan.yaml'
    base = ['soil.mapping=direct', f'soil.winkler={k0!r}',
            'solver.damping_ratios=[0.02, 0.02]'] + SENSORS
    if crossing:
        base.append(f'vehicles.0.speed={(100.0 - 15.0 * crossing) / 3.6!r}')
    truth = {'deck.modulus': 0.9 * E0, 'soil1.winkler': k2 / 10.0, 'soil2.winkler': k2}
    res = simulate(load_config(path, base + [f'{k}={v!r}' for k, v in truth.items()]))
    base.append(f'deck.modulus={e_start * E0!r}')
    t = res.t[::2]
    rng = np.random.default_rng(seed + 1000 * crossing)
    vals = {k: v + 0.02 * np.max(np.abs(v)) * rng.standard_normal(len(v))
            for k, v in sensors.sample(res, t).items()}
    return load_config(path, base), sensors.Measurements(t, vals, 'synthetic'), truth


def main() -> int:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--workers', type=int, nargs='+', default=[1, 2])
    ap.add_argument('--repeat', type=int, default=2, help='updates per worker count')
    ap.add_argument('--k2', type=float, default=5e7, help='true slab-2 Winkler modulus (Pa)')
    ap.add_argument('--k0', type=float, default=5e7, help='start of both Winkler moduli')
    ap.add_argument('--e-start', type=float, default=1.0,
                    help='start deck modulus as a fraction of the nominal (truth: 0.9)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--crossings', type=int, default=1, help='measured crossings fitted')
    ap.add_argument('--one-by-one', action='store_true',
                    help='run every forward run alone (not through the batched engine)')
    ap.add_argument('--json', action='store_true')
    args = ap.parse_args()
    cases = [case(args.k2, args.k0, args.seed, args.e_start, i) for i in range(args.crossings)]
    starts, meas = [c[0] for c in cases], [c[1] for c in cases]
    truth = cases[0][2]
    extra = {'batched': False} if args.one_by_one else {}
    rows = []
    for workers in args.workers:
        for rep in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            est = estimate(starts, meas, list(truth), workers=workers, **extra)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            errs = {n: est.values[n] / v - 1.0 for n, v in truth.items()}
            zs = {n: (est.values[n] - v) / est.std[n] for n, v in truth.items()}
            rows.append({'workers': workers, 'repeat': rep, 'wall_s': wall, 'cpu_s': cpu,
                         'runs': est.runs,
                         'crossings': args.crossings, 'batched': not args.one_by_one,
                         'iterations': est.iterations, 'converged': est.converged,
                         'error': errs, 'error_in_std': zs,
                         'load': os.getloadavg()[0]})
            print(f'workers {workers} #{rep}: {wall:6.2f} s (cpu {cpu:.2f} s in this process), '
                  f'{est.runs} runs, '
                  f'{est.iterations} iterations, load {os.getloadavg()[0]:.1f}; errors '
                  + ', '.join(f'{n} {100 * errs[n]:+.2f} % ({zs[n]:+.1f} std)'
                              for n in truth), file=sys.stderr)
    best = {w: min(r['wall_s'] for r in rows if r['workers'] == w) for w in args.workers}
    summary = {'rows': rows, 'best_wall_s': best, 'target_s': 10.0}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for w, s in best.items():
            print(f'best of {args.repeat}: workers {w}: {s:.2f} s '
                  f'({"under" if s < 10.0 else "OVER"} the 10 s target)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
