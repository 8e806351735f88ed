"""
``vbi-twin study vehicle-model``: what the paper's sprung-mass HL93 misses against rigid bodies.

The case study (or the given configuration) crossed by the HL93 truck in three models: the
paper's three independent sprung masses (``sprung_mass``), one rigid body over the three axles
(``rigid_truck``) and a tractor and semitrailer joined at the fifth wheel over the drive axle
(``tractor_semitrailer``), both with the pitch radius of gyration :data:`PITCH_RADIUS` (no
published HL93 pitch inertia is used: ``docs/vehicles.md``), at every speed of ``--speeds``
(default 40-120 km/h in steps of 10), on the intact approaches and with embankment 1 settled
by :data:`SETTLEMENT` (``soil1.settlement``) with the wheels on the HL93 tyres
(:func:`states`).  The runs are the study engine's (:func:`vbi_twin.study.runner.execute`:
the runs of each approach state in batches, sprung masses and rigid bodies together).
Written into ``--out``: ``vehicle-model.csv`` (one row per run, the study rows of
:func:`vbi_twin.core.parametric.run_case` plus ``model`` and ``state``),
``vehicle-model.png`` (1+IM and the contact-force extremes against the speed) and
``REPORT.md`` with the section on the differences.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.parametric import (AASHTO_LIMIT, Case, StudyPlan, StudySpec, Variant,
                                      with_speed)

#: Name of the study.
NAME = 'vehicle-model'
#: Default speeds (km/h).
SPEEDS_KMH = tuple(float(v) for v in range(40, 121, 10))
#: Settlement (m) of embankment 1 in the settled state.
SETTLEMENT = 0.05
#: Pitch radius of gyration over body length of the rigid-body HL93 models (not sourced).
PITCH_RADIUS = 0.3
#: The HL93 models: (label, vehicle keys).
MODELS: Tuple[Tuple[str, Dict[str, Any]], ...] = (
    ('sprung', {'model': 'sprung_mass'}),
    ('rigid', {'model': 'rigid_truck', 'pitch_radius': PITCH_RADIUS}),
    ('articulated', {'model': 'tractor_semitrailer', 'pitch_radius': PITCH_RADIUS}),
)

SPEC = StudySpec(NAME, 'speed', 'vehicle speed $V$ (km/h)', 40.0, 120.0, 9, False, (), '', '',
                 'HL93 as sprung masses, one rigid body and a tractor-semitrailer')


def states(base: VbiConfig, settlement: float = SETTLEMENT) -> Tuple[Tuple[str, VbiConfig], ...]:
    """
    Return the approach states: intact (the configuration) and settled embankment 1.

    The settled state puts the wheels on tyres (``solver.tyres``: unilateral contact), as the
    settlement study does: over the settlement's step the no-jump contact of the paper pulls
    the wheels down with tensile contact forces of the order of the axle loads.
    """
    settled = with_overrides(base, {'soil1.settlement': float(settlement),
                                    'solver.tyres': True})
    return (('intact', base), (f'settled {settlement * 1e3:g} mm, tyres', settled))


def variant_name(model: str, state: str) -> str:
    """Return the variant label of a model in a state (``'rigid, intact'``)."""
    return f'{model}, {state}'


def plan(base: VbiConfig, speeds_kmh: Sequence[float] = SPEEDS_KMH,
         settlement: float = SETTLEMENT) -> StudyPlan:
    """
    Return the study's cases: every HL93 model, state and speed.

    Every vehicle of ``base`` takes the model's keys (the case study has the one HL93).
    """
    variants: List[Variant] = []
    for state, cfg in states(base, settlement):
        for model, keys in MODELS:
            over = {f'vehicles.{i}.{k}': v for i in range(len(cfg.vehicles))
                    for k, v in keys.items()}
            variants.append(Variant(variant_name(model, state), with_overrides(cfg, over),
                                    note=f'{model} HL93, {state} approach'))
    cases = []
    for var in variants:
        for v in speeds_kmh:
            cases.append(Case(NAME, var.name, len(cases), 'speed', float(v), float(v),
                              with_speed(var.config, float(v))))
    speeds = tuple(float(v) for v in speeds_kmh)
    return StudyPlan(SPEC, speeds, speeds, tuple(variants), tuple(cases), speeds[0])


def table(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Return the CSV rows: the study rows with ``model`` and ``state`` split out."""
    out = []
    for r in rows:
        model, state = r['variant'].split(', ', 1)
        out.append({'model': model, 'state': state, **r})
    return out


def _series(rows: Sequence[Dict[str, Any]], model: str, state: str, key: str
            ) -> Tuple[np.ndarray, np.ndarray]:
    sel = sorted((r['speed_kmh'], r[key]) for r in rows
                 if r['model'] == model and r['state'] == state)
    return np.array([s for s, _ in sel]), np.array([v for _, v in sel], dtype=float)


def plot(rows: Sequence[Dict[str, Any]], path: Path) -> Path:
    """
    Draw 1+IM and the contact-force extremes against the speed (one column per state).

    A :class:`~matplotlib.figure.Figure` of its own, written by ``savefig`` with the Agg
    renderer the ``.png`` suffix selects: no pyplot, no process-wide backend switch.
    """
    from matplotlib.figure import Figure
    state_names = list(dict.fromkeys(r['state'] for r in rows))
    fig = Figure(figsize=(5.0 * len(state_names), 7.5))
    axes = fig.subplots(2, len(state_names), squeeze=False)
    styles = {'sprung': ('tab:blue', 'o', '-'), 'rigid': ('tab:orange', 's', '--'),
              'articulated': ('tab:green', '^', '-.')}
    for j, state in enumerate(state_names):
        ax_i, ax_f = axes[0, j], axes[1, j]
        for model, (color, marker, ls) in styles.items():
            v, i = _series(rows, model, state, 'impact_factor')
            if not len(v):
                continue
            ax_i.plot(v, i, color=color, marker=marker, ls=ls, ms=4, label=model)
            for key, lw in (('contact_force_max_N', 1.5), ('contact_force_min_N', 1.0)):
                v, f = _series(rows, model, state, key)
                ax_f.plot(v, f * 1e-3, color=color, marker=marker, ls=ls, ms=3, lw=lw,
                          label=f'{model} {"max" if "max" in key else "min"}')
        ax_i.axhline(AASHTO_LIMIT, color='tab:red', ls=':', lw=1.0,
                     label=f'AASHTO {AASHTO_LIMIT:g}')
        ax_i.set_title(f'1+IM, {state}', fontsize=10)
        ax_f.set_title(f'contact-force extremes, {state}', fontsize=10)
        ax_i.set_ylabel('1+IM (deck midspan deflection)')
        ax_f.set_ylabel('contact force (kN, compression +)')
        for ax in (ax_i, ax_f):
            ax.set_xlabel(SPEC.label)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def differences(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """
    Return, per state and rigid-body model, the largest differences from the sprung masses.

    ``d_impact`` (1+IM difference, model minus sprung, the largest in magnitude over the
    speeds, with its speed) and ``d_force_max`` / ``d_force_min`` (N, the same for the
    extreme contact forces).
    """
    out = []
    for state in dict.fromkeys(r['state'] for r in rows):
        ref = {k: _series(rows, 'sprung', state, k) for k in
               ('impact_factor', 'contact_force_max_N', 'contact_force_min_N')}
        for model in ('rigid', 'articulated'):
            entry: Dict[str, Any] = {'state': state, 'model': model}
            for key, label in (('impact_factor', 'd_impact'),
                               ('contact_force_max_N', 'd_force_max'),
                               ('contact_force_min_N', 'd_force_min')):
                v, y = _series(rows, model, state, key)
                vr, yr = ref[key]
                if not len(v) or not np.array_equal(v, vr):
                    continue
                d = y - yr
                k = int(np.argmax(np.abs(d)))
                entry[label] = float(d[k])
                entry[label + '_speed_kmh'] = float(v[k])
            out.append(entry)
    return out


def report_section(rows: Sequence[Dict[str, Any]], figure: Optional[str]) -> str:
    """Return the REPORT section: what the sprung-mass simplification misses."""
    lines = ['## Vehicle model: what the sprung-mass HL93 misses\n',
             'The paper models the HL93 truck as three independent sprung masses (Table 3). '
             'The same axles, static loads and suspensions as one rigid body (bounce and '
             'pitch) and as a tractor and semitrailer joined over the drive axle, both with a '
             f'pitch radius of gyration of {PITCH_RADIUS:g} x the body length (the pitch '
             'inertia is not published for the HL93: the differences below scale with it; '
             'with the inertias lumped at the axles the articulated model is the paper\'s '
             'three sprung masses exactly). Largest differences from the sprung masses over '
             'the speeds (model minus sprung):\n',
             '| state | model | d(1+IM) | at km/h | d(max contact force) kN | at km/h | '
             'd(min contact force) kN | at km/h |', '|---|---|---|---|---|---|---|---|']
    for d in differences(rows):
        lines.append(
            f'| {d["state"]} | {d["model"]} | {d.get("d_impact", np.nan):+.4f} | '
            f'{d.get("d_impact_speed_kmh", np.nan):g} | '
            f'{d.get("d_force_max", np.nan) * 1e-3:+.2f} | '
            f'{d.get("d_force_max_speed_kmh", np.nan):g} | '
            f'{d.get("d_force_min", np.nan) * 1e-3:+.2f} | '
            f'{d.get("d_force_min_speed_kmh", np.nan):g} |')
    lines.append('\nThe settled runs put the wheels on the HL93 tyres (unilateral contact); the '
                 'intact runs keep the paper\'s no-jump contact.')
    imax = max(rows, key=lambda r: r['impact_factor'])
    lines.append(f'\nLargest 1+IM of all runs: {imax["impact_factor"]:.4f} ({imax["model"]}, '
                 f'{imax["state"]}, {imax["speed_kmh"]:g} km/h); AASHTO allows '
                 f'{AASHTO_LIMIT:g}. Rows: `vehicle-model.csv`.\n')
    if figure:
        lines.append(f'![1+IM and contact forces against the speed]({figure})\n')
    return '\n'.join(lines)


def run(args: argparse.Namespace, base: VbiConfig) -> int:
    """Run the study for the ``study`` command (its options) and write its outputs."""
    from vbi_twin.core.parametric import parse_speeds
    from vbi_twin.io.outputs import check_output_dir
    from vbi_twin.study import runner
    speeds = parse_speeds(args.speeds) if args.speeds else SPEEDS_KMH
    p = plan(base, speeds)
    out = check_output_dir('--out', args.out)
    jobs = args.jobs if args.jobs is not None else runner.default_jobs()
    runs, info = runner.execute([p], jobs, args.scheduler, None)
    rows = table(runs[0].rows)
    written = [runner.write_csv(out / f'{NAME}.csv', rows)]
    figure = None if args.no_plots else plot(rows, out / f'{NAME}.png')
    if figure is not None:
        written.append(figure)
    meta = {'study': NAME, 'mode': info.mode, 'workers': info.workers, 'runs': info.runs,
            'wall_s': info.wall_s, 'runs_per_s': info.runs_per_s,
            'differences': differences(rows)}
    (out / 'run_info.json').write_text(json.dumps(meta, indent=2) + '\n')
    report = out / 'REPORT.md'
    report.write_text(f'# `vbi-twin study {NAME}`\n\n'
                      + report_section(rows, figure.name if figure else None))
    written.append(report)
    if not args.quiet:
        sys.stdout.write(f'{info.runs} runs ({info.mode}, {info.workers} worker'
                         f'{"s" if info.workers != 1 else ""}) in {info.wall_s:.1f} s\n')
        for path in written:
            sys.stdout.write(f'  {path}\n')
    return 0
