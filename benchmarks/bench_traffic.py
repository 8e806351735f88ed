"""
Soak benchmark of the in-process traffic stream: 1000 trucks over one simulated hour.

A synthetic weigh-in-motion feed (Poisson arrivals, FHWA classes 5-13 with the axle layouts of
the sample feed, loads scaled between empty and loaded, 60-100 km/h, both directions) is made
as CSV lines on the fly and runs through the whole pipeline: the CSV reader, the
record-to-vehicle rule and :class:`vbi_twin.core.stream.TrafficStream` on the case study
(33 m deck, 6 m slabs, dt 1 ms, 1 s free vibration).  Checks, printed with the figures:

- no lost crossing: every vehicle is in exactly one crossing, every crossing is complete, and
  every vehicle that entered the model left it;
- memory: resident set size (VmRSS from /proc/self/status) sampled at every crossing; the
  largest value in the last quarter of the simulated time is less than 10 % above the largest
  in the first quarter;
- wall time, time per step and the real-time factor.

Usage: ``python benchmarks/bench_traffic.py [--vehicles N] [--duration S] [--engine E]``.
The lockstep ROS version of the soak is ``benchmarks/bench_traffic_ros.py``.
Exit code 1 if a check fails.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time
from typing import Iterator, List

import numpy as np

from vbi_twin.core.stream import TrafficStream
from vbi_twin.core.traffic import vehicles_from_records
from vbi_twin.io.config_files import load_config
from vbi_twin.io.traffic import FeedStats, read_csv

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_traffic_samples import TYPES  # noqa: E402  (benchmarks/ is no package)

ROOT = Path(__file__).resolve().parents[1]

#: Axle spacings (m) and loaded axle loads (kN) by FHWA class, from the sample-feed generator.
TRUCKS = TYPES
MIX = (5, 6, 7, 8, 9, 9, 9, 9, 9, 9, 10, 11, 13)


def feed_lines(n: int, duration: float, seed: int) -> Iterator[str]:
    """Yield a synthetic CSV feed of ``n`` trucks with Poisson arrivals over ``duration`` s."""
    rng = np.random.default_rng(seed)
    yield 'time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m'
    times = np.sort(rng.uniform(0.0, duration, n))
    for t in times:
        c = int(rng.choice(MIX))
        spacings, loads = TRUCKS[c]
        scale = rng.uniform(0.45, 1.15)
        kn = ';'.join(f'{w * scale:.3f}' for w in loads)
        sm = ';'.join(f'{s * rng.uniform(0.97, 1.03):.3f}' for s in spacings)
        lane = int(rng.integers(1, 3))
        yield f'{t:.3f},{lane},{rng.uniform(60.0, 100.0):.2f},{c},{kn},{sm}'


def rss_kib() -> int:
    """Resident set size of this process (KiB) from /proc/self/status."""
    with open('/proc/self/status') as fh:
        for line in fh:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return 0


def mib(samples: List[int]) -> str:
    """Largest of RSS samples (KiB) in MiB, or '-' when there is none."""
    return f'{max(samples) / 1024:.1f}' if samples else '-'


def main(argv: List[str] = None) -> int:
    """Run the soak and print the figures; return 1 if a check fails."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--vehicles', type=int, default=1000)
    ap.add_argument('--duration', type=float, default=3600.0, help='simulated time of the '
                    'arrivals (s)')
    ap.add_argument('--engine', choices=('compiled', 'step'), default='compiled')
    ap.add_argument('--config', default=str(ROOT / 'config' / 'la_son_tuy_loan.yaml'))
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    dest='overrides', help='override a parameter (repeatable)')
    ap.add_argument('--seed', type=int, default=6)
    args = ap.parse_args(argv)
    cfg = load_config([args.config], args.overrides)
    # warm the compiled kernels outside the timing
    list(TrafficStream(cfg, vehicles_from_records(read_csv(feed_lines(1, 1.0, 0)))))

    feed_stats = FeedStats()
    records = read_csv(feed_lines(args.vehicles, args.duration, args.seed), feed_stats)
    stream = TrafficStream(cfg, vehicles_from_records(records, gravity=cfg.solver.gravity),
                           engine=args.engine)
    samples = []          # (simulated time, RSS KiB)
    seen: List[str] = []
    incomplete = 0
    ims = []
    rss0 = rss_kib()
    t0 = time.perf_counter()
    for c in stream:
        seen.extend(c.vehicles)
        incomplete += not c.complete
        ims.append(c.impact_factor)
        samples.append((c.t_end, rss_kib()))
    wall = time.perf_counter() - t0
    st = stream.stats
    t_sim = stream.bridge.t
    q = args.duration / 4.0
    first = [r for t, r in samples if t <= q]
    last = [r for t, r in samples if t >= 3.0 * q]
    growth = (max(last) - max(first)) / max(first) if first and last else math.nan
    lost = args.vehicles - len(set(seen))
    ok_crossings = (lost == 0 and len(seen) == len(set(seen)) == feed_stats.accepted
                    and incomplete == 0 and st.admitted == st.departed == args.vehicles)
    ok_memory = math.isfinite(growth) and growth < 0.10
    ims = np.array(ims)
    print(f'traffic soak ({args.engine} engine): {args.vehicles} trucks over '
          f'{args.duration:.0f} s on {Path(args.config).name} {" ".join(args.overrides)}, '
          f'dt {cfg.solver.dt:g} s, damping ratios {cfg.solver.damping_ratios}')
    print(f'  feed: {feed_stats.accepted} records accepted, {feed_stats.total_rejected} '
          f'rejected')
    print(f'  stream: {st.crossings} crossings ({st.flagged} flagged above 1+IM '
          f'{stream.limit:g}), most vehicles at once {st.max_present} ({st.max_axles} axles), '
          f'{st.steps} steps in {st.segments} segments, {st.rebuilds} fleet rebuilds')
    print(f'  1+IM: median {np.median(ims):.4f}, 95th percentile {np.percentile(ims, 95):.4f}, '
          f'max {ims.max():.4f}')
    print(f'  wall {wall:.1f} s for {t_sim:.1f} s simulated: {t_sim / wall:.1f} x real time, '
          f'{wall / max(st.steps, 1) * 1e6:.2f} us/step')
    print(f'  lost crossings: {lost} vehicles missing, {incomplete} incomplete crossings, '
          f'{st.admitted} admitted / {st.departed} departed -> '
          f'{"OK" if ok_crossings else "FAIL"}')
    print(f'  RSS: {rss0 / 1024:.1f} MiB at start, max {mib(first)} MiB in the first quarter, '
          f'max {mib(last)} MiB in the last quarter: growth {growth * 100:+.2f} % (limit '
          f'10 %) -> {"OK" if ok_memory else "FAIL (or too few crossings for quarters)"}')
    return 0 if ok_crossings and ok_memory else 1


if __name__ == '__main__':
    sys.exit(main())
