"""The report's sections per study: the mapping comparison, figures, tables, what drives them."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from vbi_twin.core.parametric import MappingMetrics, mapping_metrics, roughness_summary
from vbi_twin.study.markdown import finite_mean, fixed, image, table
from vbi_twin.study.runner import StudyRun

#: Heaviest HL93 axle load of the sprung-mass model (N), for the Hetenyi estimate.
HEAVIEST_AXLE_N = 145.6e3


def mapping_section(run: StudyRun) -> str:
    """Return the section on which soil-to-foundation mapping reproduces the paper's trends."""
    mets: List[MappingMetrics] = [mapping_metrics(run.rows, v.name) for v in run.plan.variants]
    if not mets or not mets[0].amplitude:
        return ''
    speeds = sorted(mets[0].amplitude)
    rows = []
    for m in mets:
        rows.append((m.variant,
                     ', '.join(fixed(m.amplitude[v]) for v in speeds),
                     ', '.join(fixed(m.band_fraction[v], 2) for v in speeds),
                     ', '.join(fixed(m.below_fraction[v], 2) for v in speeds),
                     ', '.join('n/a' if not math.isfinite(m.e_half[v]) else f'{m.e_half[v]:.2g}'
                               for v in speeds),
                     ', '.join(fixed(m.monotone[v], 2) for v in speeds),
                     fixed(m.trend_score, 2), fixed(m.amplitude_error, 4)))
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
        table(('variant', 'amplitude max-min', 'share of the drop in 1e6..5e7 Pa',
               'share below 1e6 Pa', 'E_s at half the drop (Pa)', 'share of steps not rising',
               'trend score', 'amplitude error'), rows),
        '\ntrend score = (1 - mean share of the drop inside 1e6..5e7 Pa) + (1 - mean share '
        'of grid steps where 1+IM does not rise); 0 would be a monotonic fall entirely inside '
        'the paper\'s band. amplitude error = mean distance of the amplitude from '
        '[0.026, 0.038].\n',
        '\nRanking by trend score: ' + '; '.join(f'{m.variant} {m.trend_score:.2f}'
                                                 for m in ranking) + '.\n',
        f'\n**From these runs, {best.variant} reproduces the paper\'s trends best** (trend score '
        f'{best.trend_score:.2f}: {100 * finite_mean(best.band_fraction):.0f} % of the drop '
        f'inside 1e6-5e7 Pa on average, {100 * finite_mean(best.below_fraction):.0f} % below '
        '1e6 Pa, '
        f'half the drop reached at E_s ≈ {finite_mean(best.e_half):.2g} Pa). '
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
            return ', '.join(f'{100 * finite_mean(m.below_fraction):.0f} %' for m in ms)

        text.append(
            ' Vesic puts ' + below(ve) + ' of the drop below 1e6 Pa (H = '
            + ', '.join(depth(m) for m in ve) + ' m); Vlasov ' + below(vl)
            + ' (H = ' + ', '.join(depth(m) for m in vl) + ' m): '
            'a shallow Vlasov layer is stiff already at low E_s, so the change happens '
            'earlier than the paper describes.')
    return '\n'.join(text) + '\n\n'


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


def study_section(run: StudyRun, out: Path, figures: Optional[Sequence[Path]]) -> str:
    """Return the section of one study: its figures, CSVs, table and note."""
    spec = run.plan.spec
    name = spec.name
    lines = [f'### {name}: {spec.title}\n']
    if figures is None:
        pngs = sorted(p.name for p in out.glob(f'{name}.png')) + sorted(
            p.name for p in out.glob(f'{name}_*.png'))
    else:
        pngs = [Path(p).name for p in figures]
    for p in pngs:
        lines.append(image(p, p))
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
        lines.append(table(('V (km/h)', f'at {run.plan.values[0]:.3g}',
                            f'at {run.plan.values[-1]:.3g}', 'max', 'min', 'max - min'),
                           rows))
        lines.append(_study_note(run))
    if name == 'roughness':
        summ = roughness_summary(run.rows)
        rows = [(s['variant'], f'{s["speed_kmh"]:g}', s['runs'], f'{s["mean"]:.3f}',
                 f'{s["p95"]:.3f}', f'{s["max"]:.3f}', s['lift_off_runs'])
                for s in summ]
        lines.append(table(('variant', 'V (km/h)', 'runs', 'mean 1+IM', '95th percentile',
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
