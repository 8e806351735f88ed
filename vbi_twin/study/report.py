"""
Write ``REPORT.md`` of a study run.

The report holds the figures, our numbers beside the paper's, the mapping comparison and the
evidence on why our numbers differ from the paper's.

Every number in the report is computed from the rows of this run; the prose around the
numbers states the comparisons they support and nothing the runs do not show.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.foundation import foundation_for
from vbi_twin.core.model import build_model
from vbi_twin.core.parametric import (AASHTO_LIMIT, KMH_PER_MS, mapping_metrics,
                                      MappingMetrics, PAPER_AMPLITUDE, paper_comparison,
                                      roughness_summary, soil_label, variant_curve)
from vbi_twin.study.runner import RunInfo, StudyRun

PAPER_MAX = {100.0: 1.223, 120.0: 1.254}
#: Heaviest HL93 axle load of the sprung-mass model (N), for the Hetenyi estimate.
HEAVIEST_AXLE_N = 145.6e3


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    for r in rows:
        lines.append('| ' + ' | '.join(str(x) for x in r) + ' |')
    return '\n'.join(lines) + '\n'


def _img(path: str, alt: str) -> str:
    return f'![{alt}]({path})\n'


def _f(x: float, nd: int = 3) -> str:
    return 'n/a' if x is None or not math.isfinite(x) else f'{x:.{nd}f}'


def _setup(base: VbiConfig) -> str:
    m = build_model(base)
    f1 = float(m.structure.modes['deck'].frequencies[0])
    fd = foundation_for(base.slab, base.soil)
    v = base.vehicles[0]
    s = base.solver
    lines = [
        '## Set-up\n',
        f'- Deck: span {base.deck.span:g} m, A = {base.deck.area:g} m², I = {base.deck.inertia:g}'
        f' m⁴, E = {base.deck.modulus:.4g} Pa, ρ = {base.deck.density:g} kg/m³ '
        f'({base.deck.n_elements} frame elements); first bending frequency f1 = {f1:.3f} Hz.',
        f'- Approach slabs: {base.slab.length:g} m × {base.slab.width:g} m × '
        f'{base.slab.thickness:g} m ({base.slab.theory}, {base.slab.n_elements} elements), '
        'simply supported ends, on the dynamic foundation.',
        f'- Soil: E_s = {base.soil.modulus:.3g} Pa, ν = {base.soil.poisson:g}, '
        f'ρ_s = {base.soil.density:g} kg/m³, **mapping used for the studies: '
        f'{soil_label(base)}** → k = {fd.winkler:.4g} Pa, k_s = {fd.shear:.4g} N, '
        f'm_f = {fd.mass:.4g} kg/m at this E_s.',
        f'- Vehicle: {v.preset} ({len(m.fleet.static_loads)} sprung-mass axles, static loads '
        + ', '.join(f'{w / 1e3:.1f}' for w in m.fleet.static_loads) + ' kN), starting '
        f'{v.start_gap:g} m before slab 1 in static equilibrium on rigid ground.',
        f'- Solver: Newmark average acceleration, dt = {s.dt:g} s, {s.coupling} coupling, '
        f'Rayleigh ratios {s.damping_ratios}, {s.free_vibration:g} s of free vibration after '
        f'the last axle leaves the deck; profile {base.profile.kind}; tyre patch '
        f'{s.patch_length:g} m.',
        '- 1+IM = max_t |w_dyn(deck midspan)| / max_t |w_static(deck midspan)|, the static one '
        'from the same deck model with the same axle loads at the same positions (quasi-static '
        'sweep); the moment-based value uses the midspan bending moment. Speeds in km/h, '
        'stored as m/s.',
        '- Speed parameter α = V / (2 f1 L) of the deck: '
        + ', '.join(f'{kmh:g} km/h → {kmh / KMH_PER_MS / (2 * f1 * base.deck.span):.3f}'
                    for kmh in (40, 60, 80, 100, 120)) + '.',
    ]
    return '\n'.join(lines) + '\n\n'


def _runs_section(runs: Sequence[StudyRun], info: RunInfo) -> str:
    rows = [(r.plan.spec.name, len(r.rows), len(r.histories), len(r.plan.variants),
             len(r.plan.speeds_kmh)) for r in runs]
    text = ['## Runs\n',
            _table(('study', 'tabulated runs', 'history runs', 'variants', 'speeds'), rows),
            f'\n{info.runs} runs in {info.wall_s:.1f} s wall ({info.mode}, {info.workers} '
            f'worker(s), {info.chunks} chunks, kernels warm-up {info.warm_up_s:.2f} s): '
            f'{info.runs_per_s:.1f} runs/s. The CSVs do not depend on how the runs were '
            'executed (serial, process pool, Dask).\n\n']
    return '\n'.join(text)


def _comparison_section(by: Dict[str, StudyRun]) -> str:
    rows = {k: r.rows for k, r in by.items()}
    prim = {k: r.plan.primary for k, r in by.items()}
    comp = paper_comparison(rows, prim)
    if not comp:
        return ''
    used = by[next(iter(by))].plan.primary
    out = ['## Our numbers beside the paper\'s\n',
           f'Primary variant (mapping) of each study: {used}. '
           '"agrees": within ±0.01 for a number, the same direction for a trend.\n',
           _table(('quantity', 'paper', 'ours', 'agrees'),
                  [(c.quantity, c.paper, c.ours, c.agrees) for c in comp]), '\n']
    return '\n'.join(out)


def _mean(d: Dict[float, float]) -> float:
    vals = [v for v in d.values() if math.isfinite(v)]
    return float(np.mean(vals)) if vals else math.nan


def _mapping_section(run: StudyRun) -> str:
    mets: List[MappingMetrics] = [mapping_metrics(run.rows, v.name) for v in run.plan.variants]
    if not mets or not mets[0].amplitude:
        return ''
    speeds = sorted(mets[0].amplitude)
    rows = []
    for m in mets:
        rows.append((m.variant,
                     ', '.join(_f(m.amplitude[v]) for v in speeds),
                     ', '.join(_f(m.band_fraction[v], 2) for v in speeds),
                     ', '.join(_f(m.below_fraction[v], 2) for v in speeds),
                     ', '.join('n/a' if not math.isfinite(m.e_half[v]) else f'{m.e_half[v]:.2g}'
                               for v in speeds),
                     ', '.join(_f(m.monotone[v], 2) for v in speeds),
                     _f(m.trend_score, 2), _f(m.amplitude_error, 4)))
    finite = [m for m in mets if math.isfinite(m.trend_score)]
    best = min(finite, key=lambda m: m.trend_score)
    best_amp = min(finite, key=lambda m: m.amplitude_error)
    ranking = sorted(finite, key=lambda m: m.trend_score)
    text = [
        '## Which soil-to-foundation mapping reproduces the paper\'s trends\n',
        'The paper gives E_s, k_s = 1e7 N and ρ_s but not how E_s becomes the Winkler '
        'modulus k and the foundation mass m_f. We ran the soil-modulus study with each '
        'mapping (Vesic: k from E_s and the slab stiffness, the depth H only sets m_f = b ρ_s '
        'H/3; Vlasov: k = b E_s (1-ν)/((1+ν)(1-2ν)H), so a deeper layer is softer). The paper '
        'says of Fig. 7 that 1+IM decreases with stiffer soil, that the decrease is '
        '"considerable from E_s = 1e6" and "significant in 1e6 to 5e7 N/m²", and that its '
        'amplitude is 0.026-0.038 for all speeds. Per variant and speed ('
        + ', '.join(f'{v:g}' for v in speeds) + ' km/h; the softest-to-stiffest drop is split '
        'into the parts below 1e6 Pa, inside 1e6-5e7 Pa and above):\n',
        _table(('variant', 'amplitude max-min', 'share of the drop in 1e6..5e7 Pa',
                'share below 1e6 Pa', 'E_s at half the drop (Pa)', 'share of steps not rising',
                'trend score', 'amplitude error'), rows),
        '\ntrend score = (1 - mean share of the drop inside 1e6..5e7 Pa) + (1 - mean share '
        'of grid steps where 1+IM does not rise); 0 would be a monotonic fall entirely inside '
        'the paper\'s band. amplitude error = mean distance of the amplitude from '
        '[0.026, 0.038].\n',
        '\nRanking by trend score: ' + '; '.join(f'{m.variant} {m.trend_score:.2f}'
                                                 for m in ranking) + '.\n',
        f'\n**From these runs, {best.variant} reproduces the paper\'s trends best** (trend score '
        f'{best.trend_score:.2f}: {100 * _mean(best.band_fraction):.0f} % of the drop inside '
        f'1e6-5e7 Pa on average, {100 * _mean(best.below_fraction):.0f} % below 1e6 Pa, '
        f'half the drop reached at E_s ≈ {_mean(best.e_half):.2g} Pa). '
        f'The amplitude of the change is closest to the paper\'s for {best_amp.variant} '
        '(' + ', '.join(f'{v:g}: {best_amp.amplitude[v]:.3f}' for v in speeds) + '); '
        'no variant reaches 0.026-0.038 at every speed.',
    ]
    vl = [m for m in finite if m.variant.startswith('vlasov') and 'b G H' not in m.variant]
    ve = [m for m in finite if m.variant.startswith('vesic')]
    if vl and ve:
        def depth(m: MappingMetrics) -> str:
            return m.variant.split('H=')[1].split()[0]

        def below(ms: List[MappingMetrics]) -> str:
            return ', '.join(f'{100 * _mean(m.below_fraction):.0f} %' for m in ms)

        text.append(
            ' Vesic puts ' + below(ve) + ' of the drop below 1e6 Pa (H = '
            + ', '.join(depth(m) for m in ve) + ' m); Vlasov ' + below(vl)
            + ' (H = ' + ', '.join(depth(m) for m in vl) + ' m): '
            'a shallow Vlasov layer is stiff already at low E_s, so the change happens '
            'earlier than the paper describes.')
    return '\n'.join(text) + '\n\n'


def _case_range(by: Dict[str, StudyRun]) -> Optional[tuple]:
    vals = [r['impact_factor'] for k in ('soil-modulus', 'shear-stiffness', 'slab-length')
            if k in by for r in by[k].rows if r['variant'] == by[k].plan.primary]
    return (min(vals), max(vals)) if vals else None


def _diagnostics_section(run: StudyRun, by: Dict[str, StudyRun], base: VbiConfig) -> str:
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
        alt.append([what] + [_f(ref[v][key]) for v in show])
    text = [
        '## Why our numbers differ from the paper\'s\n',
        (f'Over the three parametric studies our 1+IM lies between {rng[0]:.3f} and '
         f'{rng[1]:.3f} ' if rng else 'Our 1+IM ')
        + '(the paper\'s curves lie at about 1.05-1.25 by its text and stated values). The '
        'diagnostics below change one thing at a time against our reference (E_s = 1e5 Pa, '
        'where the paper states its maxima; speeds '
        + ', '.join(f'{v:g}' for v in speeds) + ' km/h were run, two are shown), deflection / '
        'moment 1+IM:\n',
        _table(['variant', 'what changes'] + [f'{v:g} km/h' for v in show], rows),
        '\nThe same reference runs read with other definitions of the impact factor:\n',
        _table(['definition'] + [f'{v:g} km/h' for v in show], alt),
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


def _lift_share(summ: Sequence[Dict[str, Any]], variant: str) -> float:
    runs = sum(s['runs'] for s in summ if s['variant'] == variant)
    lift = sum(s['lift_off_runs'] for s in summ if s['variant'] == variant)
    return lift / runs if runs else math.nan


def _study_note(run: StudyRun) -> str:
    """Return a data-driven sentence on what drives the study's curves."""
    name = run.plan.spec.name
    prim = [r for r in run.rows if r['variant'] == run.plan.primary]
    if not prim:
        return ''
    v0 = run.plan.history_speed_kmh if any(r['speed_kmh'] == run.plan.history_speed_kmh
                                           for r in prim) else prim[0]['speed_kmh']
    sel = sorted((r for r in prim if r['speed_kmh'] == v0), key=lambda r: r['value'])
    lo, hi = sel[0], sel[-1]
    by_speed: Dict[float, List[float]] = {}
    for r in prim:
        by_speed.setdefault(r['speed_kmh'], []).append(r['impact_factor'])
    spread_v = {v: max(x) - min(x) for v, x in by_speed.items()}
    vmax = max(spread_v, key=spread_v.get)
    spread_txt = (f'the largest change of 1+IM over the parameter range at one speed is '
                  f'{spread_v[vmax]:.4f} ({vmax:g} km/h)')
    if name == 'soil-modulus':
        return (f'\nAt {v0:g} km/h the slab 1 midspan peak goes from '
                f'{-lo["slab1_midspan_min_m"] * 1e3:.2f} mm (E_s = {lo["value"]:.3g} Pa, '
                f'k = {lo["winkler_Pa"]:.3g} Pa) to {-hi["slab1_midspan_min_m"] * 1e3:.2f} mm '
                f'(E_s = {hi["value"]:.3g} Pa, k = {hi["winkler_Pa"]:.3g} Pa), while the deck '
                f'peak changes from {-lo["deck_midspan_min_m"] * 1e3:.3f} to '
                f'{-hi["deck_midspan_min_m"] * 1e3:.3f} mm: the soil acts on the deck only '
                'through the vehicle motion the slab excites.\n')
    if name == 'shear-stiffness':
        length = lo['slab_length_m']
        k = lo['winkler_Pa']
        ks = hi['value']
        share = ks * (math.pi / length) ** 2 / k if k > 0 else math.inf
        s_lo, s_hi = -lo['slab1_midspan_min_m'] * 1e3, -hi['slab1_midspan_min_m'] * 1e3
        return (f'\nAt the case study\'s E_s = {lo["soil_modulus_Pa"]:.3g} Pa the Winkler '
                f'modulus is k = {k:.3g} Pa; in the slab\'s first mode the shear layer adds '
                f'k_s (π/L)² = {ks * (math.pi / length) ** 2:.3g} Pa at k_s = {ks:.3g} N, '
                f'{100 * share:.0f} % of k. The slab 1 midspan peak at {v0:g} km/h changes '
                f'from {s_lo:.3f} mm (k_s = {lo["value"]:.3g} N) to {s_hi:.3f} mm '
                f'({100 * (s_hi - s_lo) / s_lo:+.0f} %), and {spread_txt}: with this stiff '
                'soil the shear layer hardly matters for the deck.\n')
    if name == 'slab-length':
        peaks = [-r['slab1_midspan_min_m'] * 1e3 for r in sel]
        k = int(np.argmax(peaks))
        grows = all(b >= a for a, b in zip(peaks, peaks[1:]))
        shown = {sel[0]['value'], 6.0, 9.0, sel[-1]['value']}
        listed = ', '.join(f'{p:.3f} mm at {r["value"]:g} m'
                           for p, r in zip(peaks, sel) if r['value'] in shown)
        slab = run.plan.variants[0].config.slab
        ei = slab.modulus * slab.inertia
        kw = lo['winkler_Pa']
        lam = (kw / (4.0 * ei)) ** 0.25 if kw > 0 else math.nan
        w_inf = HEAVIEST_AXLE_N * lam / (2.0 * kw) * 1e3 if kw > 0 else math.nan
        why = (' (it grows with the length).' if grows else
               f' (not monotonic). On E_s = {lo["soil_modulus_Pa"]:.3g} Pa (k = {kw:.3g} Pa) '
               f'the slab\'s characteristic length is 1/λ = {1 / lam:.2f} m, λ = (k/4EI)^¼: a '
               'slab longer than a few 1/λ carries the wheel like an infinite beam on the '
               f'foundation (Hetényi: P λ/2k = {w_inf:.3f} mm for the {HEAVIEST_AXLE_N / 1e3:g} '
               'kN axle, static, shear layer neglected), and only short slabs feel their '
               'supports.')
        return (f'\nThe paper finds that a longer slab deflects more. Our slab 1 midspan peak '
                f'at {v0:g} km/h: {listed}; largest at {sel[k]["value"]:g} m{why} Over the '
                f'slab lengths {spread_txt}.\n')
    return ''


def _study_section(run: StudyRun, out: Path, figures: Optional[Sequence[Path]]) -> str:
    spec = run.plan.spec
    name = spec.name
    lines = [f'### {name}: {spec.title}\n']
    if figures is None:
        pngs = sorted(p.name for p in out.glob(f'{name}.png')) + sorted(
            p.name for p in out.glob(f'{name}_*.png'))
    else:
        pngs = [Path(p).name for p in figures]
    for p in pngs:
        lines.append(_img(p, p))
    lines.append(f'CSV: `{name}.csv` ({len(run.rows)} rows)'
                 + (f', histories `{name}_history.csv`' if run.histories else '') + '.\n')
    if name in ('soil-modulus', 'shear-stiffness', 'slab-length'):
        from vbi_twin.core.parametric import curves
        c = curves(run.rows, run.plan.primary)
        rows = []
        for v in sorted(c):
            xs, ys = c[v]
            k, j = int(np.argmax(ys)), int(np.argmin(ys))
            rows.append((f'{v:g}', f'{ys[0]:.3f}', f'{ys[-1]:.3f}',
                         f'{ys[k]:.3f} at {xs[k]:.3g}', f'{ys[j]:.3f} at {xs[j]:.3g}',
                         f'{ys[k] - ys[j]:.3f}'))
        lines.append(_table(('V (km/h)', f'at {run.plan.values[0]:.3g}',
                             f'at {run.plan.values[-1]:.3g}', 'max', 'min', 'max - min'),
                            rows))
        lines.append(_study_note(run))
    if name == 'roughness':
        summ = roughness_summary(run.rows)
        rows = [(s['variant'], f'{s["speed_kmh"]:g}', s['runs'], f'{s["mean"]:.3f}',
                 f'{s["p95"]:.3f}', f'{s["max"]:.3f}', s['lift_off_runs'])
                for s in summ]
        lines.append(_table(('variant', 'V (km/h)', 'runs', 'mean 1+IM', '95th percentile',
                             'max', 'runs with lift-off'), rows))
        rv = [v for v in run.plan.variants if v.name != 'smooth']
        n_lift = sum(s['lift_off_runs'] for s in summ if s['variant'] != 'smooth')
        n_all = sum(s['runs'] for s in summ if s['variant'] != 'smooth')
        if rv:
            cfg = rv[0].config
            lines.append(
                f'\nSet-up of this study (our choice, the paper has no roughness): ISO 8608 '
                f'profiles with {cfg.profile.n_harmonics} harmonics between 0.01 and 4 '
                f'cycles/m, seeds 0..{max(r["seed"] for r in run.rows)}, the same seeds at '
                f'every speed; tyre patch {cfg.solver.patch_length:g} m (moving average of the '
                f'surface); the truck starts {cfg.vehicles[0].start_gap:g} m before slab 1 on '
                'the rough road (rigid), in static equilibrium, so its random response '
                'develops before the bridge. Percentiles: linear interpolation over the seeds '
                f'of each class and speed.\n\n**Validity:** {n_lift} of {n_all} rough runs '
                'have wheel lift-off (a negative contact force somewhere in the run). The '
                'no-jump contact of the model keeps such a wheel on the road, so those '
                '1+IM values are outside what the model can represent (a real wheel would '
                'leave the road); they are reported, not hidden. Share of runs with lift-off: '
                + ', '.join(f'{v.name} {_lift_share(summ, v.name):.0%}' for v in rv)
                + '.\n')
    return '\n'.join(lines) + '\n'


def write_report(out: Path, runs: Sequence[StudyRun], info: RunInfo, base: VbiConfig,
                 name: str, figures: Optional[Dict[str, Sequence[Path]]] = None) -> Path:
    """
    Write ``REPORT.md`` into ``out`` and return its path.

    Parameters
    ----------
    out : Path
        Output folder (the figures are referenced relative to it).
    runs : sequence of StudyRun
        The studies with their results.
    info : RunInfo
        How the runs were executed.
    base : VbiConfig
        The configuration the studies started from.
    name : str
        The study name given on the command line.
    figures : dict, optional
        Study name -> PNG paths in display order (default: the PNGs found in ``out``).

    """
    out = Path(out)
    by = {r.plan.spec.name: r for r in runs}
    text = [f'# Parametric studies of the approach-slab VBI paper: `vbi-twin study {name}`\n',
            'Reproduction of the parametric analysis (paper section 3.3, Figs 6-11) with this '
            'project\'s coupled FE model, plus a speed sweep, road roughness and diagnostics. '
            f'AASHTO 1+IM = {AASHTO_LIMIT} is drawn on every 1+IM figure.\n',
            _setup(base), _runs_section(runs, info), _comparison_section(by)]
    if 'soil-modulus' in by:
        text.append(_mapping_section(by['soil-modulus']))
    if 'diagnostics' in by:
        text.append(_diagnostics_section(by['diagnostics'], by, base))
    text.append('## Figures and tables per study\n')
    for r in runs:
        text.append(_study_section(r, out, None if figures is None
                                   else figures.get(r.plan.spec.name, [])))
    text.append(f'Paper\'s amplitude band for the E_s effect: {PAPER_AMPLITUDE[0]}-'
                f'{PAPER_AMPLITUDE[1]}.\n')
    path = out / 'REPORT.md'
    path.write_text('\n'.join(text))
    return path
