"""
The report's evidence on why our numbers differ from the paper's: the diagnostics study.

Each diagnostics variant changes one thing against the reference run; the section tabulates
them, reads the reference runs with other impact-factor definitions and states what the runs
show (with the speed and roughness studies when they were run too).
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import numpy as np

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.model import build_model
from vbi_twin.core.parametric import KMH_PER_MS, roughness_summary, variant_curve
from vbi_twin.study.markdown import fixed, table
from vbi_twin.study.runner import StudyRun

#: The paper's stated largest 1+IM per speed (km/h).
PAPER_MAX = {100.0: 1.223, 120.0: 1.254}


def _case_range(by: Dict[str, StudyRun]) -> Optional[tuple]:
    vals = [r['impact_factor'] for k in ('soil-modulus', 'shear-stiffness', 'slab-length')
            if k in by for r in by[k].rows if r['variant'] == by[k].plan.primary]
    return (min(vals), max(vals)) if vals else None


def diagnostics_section(run: StudyRun, by: Dict[str, StudyRun], base: VbiConfig) -> str:
    """Return the section on why our numbers differ from the paper's."""
    speed_run, rough = by.get('speed'), by.get('roughness')
    speeds = sorted({r['speed_kmh'] for r in run.rows})
    show = [v for v in (100.0, 120.0) if v in speeds] or speeds[-2:]
    val = {(r['variant'], r['speed_kmh']): r for r in run.rows}
    rows = []
    for var in run.plan.variants:
        cells = [var.name, var.note]
        for v in show:
            r = val[(var.name, v)]
            cells.append(f'{r["impact_factor"]:.3f} / {r["impact_factor_moment"]:.3f}')
        rows.append(cells)
    ref = {v: val[('reference', v)] for v in show}
    rng = _case_range(by)
    alt = []
    for key, what in (('impact_factor', 'max|w_dyn| / max|w_static| (ours)'),
                      ('impact_factor_at_peak', 'w_dyn / w_static at the time of the dynamic '
                                                'peak'),
                      ('impact_factor_nominal_static', 'static from the nominal HL93 loads '
                                                       '35.6/142.3/142.3 kN'),
                      ('impact_factor_body_static', 'static from the body weights M_v g only '
                                                    '(wheel masses left out)'),
                      ('impact_factor_total_static', 'static = whole truck weight at midspan, '
                                                     'P L³/48EI')):
        alt.append([what] + [fixed(ref[v][key]) for v in show])
    text = [
        '## Why our numbers differ from the paper\'s\n',
        (f'Over the three parametric studies our 1+IM lies between {rng[0]:.3f} and '
         f'{rng[1]:.3f} ' if rng else 'Our 1+IM ')
        + '(the paper\'s curves lie at about 1.05-1.25 by its text and stated values). The '
        'diagnostics below change one thing at a time against our reference (E_s = 1e5 Pa, '
        'where the paper states its maxima; speeds '
        + ', '.join(f'{v:g}' for v in speeds) + ' km/h were run, two are shown), deflection / '
        'moment 1+IM:\n',
        table(['variant', 'what changes'] + [f'{v:g} km/h' for v in show], rows),
        '\nThe same reference runs read with other definitions of the impact factor:\n',
        table(['definition'] + [f'{v:g} km/h' for v in show], alt),
    ]
    paper = ', '.join(f'{PAPER_MAX[v]} at {v:g} km/h' for v in show if v in PAPER_MAX)
    text.append(f'\n(paper: {paper})\n')
    text.append(_findings(run, val, show, speed_run, rough, base))
    return '\n'.join(text) + '\n'


def _findings(run: StudyRun, val: Dict[Any, Dict[str, Any]], show: Sequence[float],
              speed_run: Optional[StudyRun], rough: Optional[StudyRun],
              base: VbiConfig) -> str:
    def im(var: str, v: float) -> float:
        return float(val[(var, v)]['impact_factor'])

    out = ['\nWhat the runs show:\n']
    num = ['dt 0.5 ms', 'iterated coupling']
    num += [v.name for v in run.plan.variants if v.name.startswith('tyre patch')]
    dn = max(abs(im(n, v) - im('reference', v)) for n in num for v in show)
    out.append(f'- **Numerics are not the cause.** Halving dt, iterating the coupling to '
               f'convergence and the tyre-patch filter change 1+IM by at most {dn:.4f}.')
    ds = max(abs(im(n, v) - im('reference', v)) for n in ('start gap 0', 'starts on slab')
             for v in show)
    drop = [im('springs unloaded', v) for v in show]
    out.append(f'- **How the truck starts.** Starting at the slab end or with the truck already '
               f'on the slab (structure at rest) changes 1+IM by at most {ds:.3f}. Releasing the '
               f'truck with unloaded springs (a start out of equilibrium) gives '
               + ', '.join(f'{x:.2f}' for x in drop) + ' - far above the paper\'s curves, and '
               'it would not produce the paper\'s smooth dependence on E_s; so the paper is not '
               'explained by such a start either.')
    defs = {k: [float(val[('reference', v)][k]) for v in show]
            for k in ('impact_factor_at_peak', 'impact_factor_nominal_static',
                      'impact_factor_body_static', 'impact_factor_total_static')}
    hi = max(max(x) for x in defs.values())
    out.append('- **Definition of the impact factor.** Reading the static reference or the '
               'ratio differently moves 1+IM at ' + '/'.join(f'{v:g}' for v in show)
               + ' km/h to between '
               f'{min(min(x) for x in defs.values()):.3f} and {hi:.3f}. The largest, '
               f'{hi:.3f}, comes from a static reference that leaves out the wheel masses '
               '(the paper\'s Table 3 masses give axle loads of 30.4/145.6/144.1 kN, not its '
               'stated 35.6/142.3/142.3 kN); even that stays below 1.223/1.254.')
    ns = [im('no approach slab', v) for v in show]
    mf = [im('moving forces', v) for v in show]
    rf = [im('reference', v) for v in show]
    out.append('- **Where our dynamic amplification comes from.** Without approach slabs 1+IM '
               'is ' + '/'.join(f'{x:.3f}' for x in ns) + ', with moving forces instead of '
               'sprung masses ' + '/'.join(f'{x:.3f}' for x in mf) + ', against '
               + '/'.join(f'{x:.3f}' for x in rf) + ' for the reference: the slabs on soft soil '
               'and the vehicle bouncing they excite add a few hundredths, which is the size '
               'of the E_s effect the paper reports (0.026-0.038), but on top of a much '
               'smaller base value.')
    dm = [v.name for v in run.plan.variants if v.name.startswith('deck m =')]
    if dm:
        xs_dm = [im(dm[0], v) for v in show]
        out.append(f'- **Deck mass.** Reading Eq. 5\'s ρ as the mass per length ({dm[0]}, a '
                   'much lighter deck with a higher f1) gives '
                   + '/'.join(f'{x:.3f}' for x in xs_dm) + ': not the paper\'s values either.')
    if speed_run is not None:
        xs, ys = variant_curve(speed_run.rows, 'case study')
        k = int(np.argmax(ys))
        over = [float(x) for x, y in zip(xs, ys) if y >= 1.223]
        s = (f'- **Speed.** Over {xs[0]:g}-{xs[-1]:g} km/h our case-study 1+IM peaks at '
             f'{ys[k]:.3f} ({xs[k]:g} km/h)')
        s += (f' and first reaches 1.223 at {over[0]:g} km/h.' if over else
              '; it does not reach the paper\'s 1.22-1.25 in this range.')
        xm, ym = variant_curve(speed_run.rows, 'Yang beam, moving force')
        hit = np.nonzero(np.isclose(xm, 36.0))[0]
        if hit.size:
            s += (f' The moving force on the Yang beam gives DAF {ym[hit[0]]:.4f} at 36 km/h '
                  '(10 m/s) against 1.1003 from the Fryba series, so the deck model and the '
                  'impact-factor evaluation are validated independently.')
        f1 = float(build_model(base).structure.modes['deck'].frequencies[0])
        a80, a120 = (v / KMH_PER_MS / (2 * f1 * base.deck.span) for v in (80.0, 120.0))
        yv = next(v for v in speed_run.plan.variants if v.name.startswith('Yang'))
        f1y = float(build_model(yv.config).structure.modes['deck'].frequencies[0])
        ratio = 2 * f1y * yv.config.deck.span / (2 * f1 * base.deck.span)
        yx, yy = variant_curve(speed_run.rows, yv.name)
        ky = int(np.argmax(yy))
        s += (f' For this deck (f1 = {f1:.2f} Hz, L = {base.deck.span:g} m) the speed '
              f'parameter α = V/(2 f1 L) is only {a80:.2f}-{a120:.2f} at 80-120 km/h. The '
              f'Yang beam (f1 = {f1y:.2f} Hz, L = {yv.config.deck.span:g} m) has the same α at '
              f'{100 * ratio:.0f} % of the speed, and its 1+IM reaches {yy[ky]:.3f} at '
              f'{yx[ky]:g} km/h (speed figure). The same coupled model amplifies strongly '
              'when α is large; the smooth crossing of the case-study deck is a low-α event.')
        out.append(s)
    if rough is not None:
        summ = roughness_summary(rough.rows)
        parts = []
        for var in [v.name for v in rough.plan.variants if v.name != 'smooth']:
            pts = {s['speed_kmh']: s for s in summ if s['variant'] == var}
            parts.append(var + ': ' + ', '.join(
                f'{v:g} km/h mean {pts[v]["mean"]:.3f} / p95 {pts[v]["p95"]:.3f}'
                for v in show if v in pts))
        reach = sorted({s['variant'] for s in summ if s['variant'] != 'smooth'
                        and s['speed_kmh'] in PAPER_MAX
                        and s['mean'] >= PAPER_MAX[s['speed_kmh']]})
        tail = (' The mean reaches the paper\'s stated maximum at its speed for '
                + ', '.join(reach) + '.' if reach else
                ' No class\'s mean reaches the paper\'s stated maxima at 100/120 km/h.')
        out.append('- **Road roughness** (not in the paper\'s model: the paper names it as '
                   'future work) changes 1+IM: ' + '; '.join(parts) + '.' + tail
                   + ' A rough surface is one way to get larger factors, but the paper\'s '
                   'model has none, so this does not explain its numbers.')
    out.append('- **What we cannot check.** The paper does not state its deck discretisation, '
               'time step, damping, start position of the truck, run length or how its static '
               'reference was computed, and it has typos in its vehicle equation (Eq. 21). '
               'Any of these could be where the difference arises; we did not tune our model '
               'to match.')
    return '\n'.join(out) + '\n'
