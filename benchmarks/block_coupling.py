#!/usr/bin/env python3
"""
Accuracy of a coupling that exchanges blocks of steps (a study for issue 4).

Lockstep across processes costs one bridge <-> truck round trip per step, which caps the live
twin at ``1 / round trip`` x real time (``ros_floor.py``).  A scheme that exchanges K steps per
round trip would lift that cap K-fold.  This script measures, in-process with the core's
steppers, what such a scheme does to 1+IM against the fully coupled (iterated) solution:

1. the bridge saves its state and predicts K steps ahead with the contact forces held at the
   last ones it applied, sampling the surface under the announced axle positions at each
   (with the explicit predictor of the staggered scheme, so that K = 1 *is* the staggered
   scheme of ``simulate()``);
2. the trucks step K times on those surfaces and return K contact forces;
3. the bridge goes back to its saved state and takes the K steps with the forces returned.

With ``passes`` > 1 the block is repeated with the forces of the previous pass in step 1 (the
trucks restart from their saved state too): a Gauss-Seidel waveform relaxation, one round trip
per pass.  One pass is what the core's ``solver.coupling: block`` runs
(:func:`vbi_twin.core.kernels.run_block_steps`, the bridge and truck nodes across processes);
this script, written before it, keeps the study of the passes.  (The core holds the static
axle loads in the first block's prediction, this loop zeros: they differ only when a vehicle
starts on a structure.)

    python benchmarks/block_coupling.py [--blocks 1 5 10 20] [--passes 1 2] [--speeds ...]
    python benchmarks/block_coupling.py --config config/la_son_tuy_loan.yaml fleet.yaml
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time
from typing import List, Tuple

import numpy as np

from vbi_twin.core.config import with_overrides
from vbi_twin.core.impact import impact_factor, operator_vector, quasi_static
from vbi_twin.core.model import build_model, Model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.stepper import BridgeStepper, FleetStepper
from vbi_twin.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]
CASE = str(ROOT / 'config' / 'la_son_tuy_loan.yaml')


def _save(bridge: BridgeStepper) -> Tuple[np.ndarray, ...]:
    return bridge.u.copy(), bridge.v.copy(), bridge.a.copy(), bridge.step_index


def _restore(bridge: BridgeStepper, saved: Tuple[np.ndarray, ...]) -> None:
    u, v, a, k = saved
    bridge.u, bridge.v, bridge.a = u.copy(), v.copy(), a.copy()
    bridge.step_index = k


def block_run(model: Model, block: int, passes: int = 1) -> Tuple[float, float]:
    """
    Run the crossing with the block scheme; return ``(1+IM, 1+IM from the moment)``.

    Parameters
    ----------
    model : Model
        The case.
    block : int
        Steps per exchange (K).
    passes : int
        Exchanges per block (1: predict once; more: relax with the previous pass's forces).

    """
    bridge = BridgeStepper(model.structure, model.profile)
    fleet = FleetStepper(model.fleet, model.structure.nm, model.profile)
    dt, n = model.dt, model.n_steps
    row_w = operator_vector(model, model.deck_mid, 1, 0)
    row_m = 0.5 * model.deck_ei * (operator_vector(model, model.deck_mid, -1, 2)
                                   + operator_vector(model, model.deck_mid, 1, 2))
    x_prev, _ = fleet.kinematics(0.0)
    f_last = np.zeros(model.fleet.n_axles)
    xs = [x_prev]
    w, mom = [float(row_w @ bridge.u)], [float(row_m @ bridge.u)]
    k = 0
    while k < n:
        steps = min(block, n - k)
        kin = [fleet.kinematics((k + j) * dt) for j in range(1, steps + 1)]
        saved_b, saved_z = _save(bridge), fleet.z.copy()
        f_pred = [f_last] * steps
        for _ in range(passes):
            _restore(bridge, saved_b)
            fleet.z = saved_z.copy()
            surfs, xp = [], x_prev
            for j, (x, xdot) in enumerate(kin):          # 1. the bridge predicts
                surfs.append(bridge.surface(x, xdot, xp))
                bridge.step(x, f_pred[j])
                xp = x
            f_pred = [fleet.step(s) for s in surfs]      # 2. the trucks step
        _restore(bridge, saved_b)                        # 3. the bridge steps
        for j, (x, _) in enumerate(kin):
            bridge.step(x, f_pred[j])
            xs.append(x)
            w.append(float(row_w @ bridge.u))
            mom.append(float(row_m @ bridge.u))
        x_prev, f_last = kin[-1][0], f_pred[-1]
        k += steps
    ws, ms = quasi_static(model, np.array(xs))
    return impact_factor(np.array(w), ws), impact_factor(np.array(mom), ms)


def main(argv: List[str] = None) -> int:
    """Print 1+IM of the block scheme against the staggered and iterated runs."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--blocks', type=int, nargs='+', default=[1, 2, 5, 10, 20])
    ap.add_argument('--passes', type=int, nargs='+', default=[1, 2])
    ap.add_argument('--speeds', type=float, nargs='+',
                    default=[40.0, 60.0, 80.0, 100.0, 120.0])
    ap.add_argument('--config', nargs='+', default=None,
                    help='configuration files (layered) to run once instead of the case study '
                    'at --speeds')
    opts = ap.parse_args(argv)
    if opts.config:
        cases = [(' + '.join(Path(c).name for c in opts.config), load_config(opts.config))]
    else:
        base = load_config(CASE)
        cases = [(f'{kmh:5.0f} km/h', with_overrides(base, {'vehicles.0.speed': kmh / 3.6}))
                 for kmh in opts.speeds]
    worst = {}
    for title, cfg in cases:
        model = build_model(cfg)
        stag = simulate(cfg)
        it = simulate(with_overrides(cfg, {'solver.coupling': 'iterated'}))
        print(f'{title}: 1+IM staggered {stag.impact_factor:.6f}, iterated '
              f'{it.impact_factor:.6f}')
        for passes in opts.passes:
            for block in opts.blocks:
                t0 = time.perf_counter()
                imf, imf_m = block_run(model, block, passes)
                d = imf / it.impact_factor - 1.0
                dm = imf_m / it.impact_factor_moment - 1.0
                worst[(block, passes)] = max(worst.get((block, passes), 0.0), abs(d))
                same = imf / stag.impact_factor - 1.0
                print(f'    K = {block:3d}, {passes} pass(es) ({passes / block:.2f} round trips '
                      f'per step): 1+IM {imf:.6f}, vs iterated {100 * d:+.4f} % (moment '
                      f'{100 * dm:+.4f} %), vs staggered {same:+.1e} '
                      f'[{time.perf_counter() - t0:.1f} s]')
    print('largest |difference| to the iterated 1+IM (target within 0.5 %):')
    for (block, passes), d in sorted(worst.items()):
        print(f'    K = {block:3d}, {passes} pass(es): {100 * d:.4f} % '
              f'[{"ok" if d <= 0.005 else "above"}]')
    return 0


if __name__ == '__main__':
    sys.exit(main())
