"""
Long periodic traffic on the case study: the response stays bounded.

The feed of issue 13: identical FHWA class-9 trucks (40, 60, 60, 55, 55 kN; spacings 5.2,
1.3, 9.4, 1.2 m) every 4.00 s at 90 km/h, alternating lanes (directions), on the default
configuration (undamped, as the paper).  It runs through the CSV reader, the record-to-vehicle
rule and :class:`vbi_twin.core.stream.TrafficStream`, and prints 1+IM every ``--every``
crossings, the largest 1+IM of the first and the last tenth of the crossings, the growth of
1+IM per crossing between them, and how the run ended (completed, or stopped by the response
guard with its reason).

Usage: ``python benchmarks/bench_traffic_stability.py [--trucks N] [--set KEY=VALUE ...]``
(default 3,000 trucks, about 3.3 simulated hours; ``--set solver.coupling=block``,
``--set solver.coupling=iterated``, ``--set solver.dt=0.0005``,
``--set solver.damping_ratios=[0.02,0.02]`` for the variants).
Exit code 1 if the run stopped or the largest 1+IM of the last tenth is above ``--bound``
(default 1.5).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Iterator

from vbi_twin.core.errors import DivergenceError
from vbi_twin.core.stream import TrafficStream
from vbi_twin.core.traffic import vehicles_from_records
from vbi_twin.io.config_files import load_config
from vbi_twin.io.traffic import read_csv


def periodic_feed(n: int, headway: float = 4.0, speed_kmh: float = 90.0) -> Iterator[str]:
    """CSV lines of ``n`` identical class-9 trucks every ``headway`` s, alternating lanes."""
    yield 'time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m'
    for i in range(n):
        yield f'{i * headway:.3f},{1 + i % 2},{speed_kmh:g},9,40;60;60;55;55,5.2;1.3;9.4;1.2'


def main() -> int:
    """Run the feed and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--trucks', type=int, default=3000)
    p.add_argument('--headway', type=float, default=4.0, help='s between trucks')
    p.add_argument('--speed-kmh', type=float, default=90.0)
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    p.add_argument('--every', type=int, default=250, help='print every N-th crossing')
    p.add_argument('--bound', type=float, default=1.5, help='largest acceptable 1+IM')
    args = p.parse_args()
    cfg = load_config(None, args.set)
    vehicles = vehicles_from_records(read_csv(periodic_feed(args.trucks, args.headway,
                                                            args.speed_kmh)),
                                     gravity=cfg.solver.gravity)
    stream = TrafficStream(cfg, vehicles)
    ims = []
    stopped = None
    t0 = time.perf_counter()
    try:
        for c in stream:
            ims.append(c.impact_factor)
            if c.index % args.every == 0:
                print(f'crossing {c.index:5d}  1+IM {c.impact_factor:.5f}  '
                      f'w_min {c.deck_midspan_min_m * 1e3:9.3f} mm', flush=True)
    except DivergenceError as exc:
        stopped = str(exc)
    wall = time.perf_counter() - t0
    n = len(ims)
    tenth = max(1, n // 10)
    first, last = max(ims[:tenth]), max(ims[-tenth:])
    span = max(1, n - tenth)
    growth = (last / first) ** (1.0 / span) if first > 0 and math.isfinite(last) else math.nan
    print(f'settings: {" ".join(args.set) or "defaults"}; {args.trucks} trucks every '
          f'{args.headway:g} s at {args.speed_kmh:g} km/h')
    print(f'{n} crossings in {wall:.0f} s; largest 1+IM first tenth {first:.5f}, last tenth '
          f'{last:.5f}; growth per crossing {growth:.6f}')
    print(f'ended: {"stopped: " + stopped if stopped else "completed"}')
    return 1 if stopped or not last <= args.bound else 0


if __name__ == '__main__':
    sys.exit(main())
