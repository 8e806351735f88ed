"""
Running the cases of a study: the coupled runs and their flat result rows.

:func:`run_case` runs one case through :func:`vbi_twin.core.simulate.simulate` (the one
driver loop); :func:`run_chunk` runs the cases that share a structural model together
through :func:`vbi_twin.core.batch.simulate_group` (the same numbers, bit for bit), in
batches of at most :data:`BATCH`, and the others one by one; cases that need the same run
(:func:`~.spec.run_key`: the same configuration and start) take it once.  The start variants of the
diagnostics study change the model (``on-slab``: the vehicles moved) or the initial state
(``dropped``: suspension springs unloaded at t = 0, run one by one).
"""

from __future__ import annotations

from dataclasses import replace
import math
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.batch import batch_key, batch_pays, not_batched, simulate_group
from vbi_twin.core.config import VbiConfig
from vbi_twin.core.foundation import foundation_for
from vbi_twin.core.impact import impact_factor
from vbi_twin.core.responses import quasi_static
from vbi_twin.core.model import build_model, Model
from vbi_twin.core.parametric.spec import Case, CaseResult, HL93_NOMINAL_LOADS, run_key
from vbi_twin.core.simulate import initial_state, Result, simulate

#: Most scenarios advanced together by one batched run.
BATCH = 64


def _shifted_start(model: Model) -> Model:
    """Return the model with the vehicles moved so that the rear axle starts at the slab end."""
    kin = model.fleet.kin.copy()
    for vi in np.unique(model.fleet.vehicle):
        sel = model.fleet.vehicle == vi
        d = kin[sel, 1][0]
        rear = kin[sel, 0][np.argmin(d * kin[sel, 0])]
        edge = 0.0 if d > 0 else model.config.corridor_length
        kin[sel, 0] += edge - rear
    return replace(model, fleet=replace(model.fleet, kin=kin))


def _model_of(case: Case) -> Model:
    """Return the model of a case (the vehicles moved for the ``on-slab`` start)."""
    model = build_model(case.config)
    return _shifted_start(model) if case.start == 'on-slab' else model


def _simulate(case: Case, model: Model) -> Result:
    """Run a case one by one (the ``dropped`` start unloads the springs at t = 0)."""
    offset = None
    if case.start == 'dropped':
        veh = model.fleet.veh
        offset = np.where(veh[:, 4] > 0, veh[:, 0] * model.config.solver.gravity / veh[:, 2], 0.0)
    return simulate(case.config, model, initial=initial_state(model, offset))


def _arrays(res: Result) -> Dict[str, np.ndarray]:
    return {'t': res.t, 'x': res.x, 'f': res.contact_force, 'deck_mid': res.deck_mid,
            'deck_mid_static': res.deck_mid_static, 'deck_moment': res.deck_moment,
            'deck_moment_static': res.deck_moment_static, 'slab1_mid': res.slab1_mid,
            'slab2_mid': res.slab2_mid, 'wheels': res.wheel_contact(), 'contact': res.contact}


def _alternative_factors(model: Model, a: Dict[str, np.ndarray]) -> Dict[str, float]:
    """Other 1+IM definitions one could read into the paper's wording, from the same run."""
    dyn, st = a['deck_mid'], a['deck_mid_static']
    i = int(np.argmax(np.abs(dyn)))
    out = {'impact_factor_at_peak': float(abs(dyn[i]) / abs(st[i])) if st[i] != 0 else math.nan}
    veh = model.fleet.veh

    def with_loads(loads: np.ndarray) -> float:
        fleet = replace(model.fleet, veh=np.column_stack([veh[:, :5], loads]))
        ws, _ = quasi_static(replace(model, fleet=fleet), a['x'])
        return impact_factor(dyn, ws)

    g = model.config.solver.gravity
    out['impact_factor_body_static'] = with_loads(veh[:, 0] * g) if np.all(veh[:, 0] > 0) \
        else math.nan
    if model.config.vehicles[0].preset == 'hl93' and len(model.config.vehicles) == 1:
        out['impact_factor_nominal_static'] = with_loads(np.array(HL93_NOMINAL_LOADS))
    else:
        out['impact_factor_nominal_static'] = math.nan
    x0, x1 = model.structure.span('deck')
    span = x1 - x0
    ei = model.deck_ei
    out['impact_factor_total_static'] = float(
        np.max(np.abs(dyn)) / (np.sum(veh[:, 5]) * span ** 3 / (48.0 * ei)))
    return out


def side_columns(cfg: VbiConfig) -> Dict[str, Any]:
    """Slab and soil values of each side (``slab1_length_m``, ``soil2_winkler_Pa`` ...)."""
    out: Dict[str, Any] = {}
    for n in (1, 2):
        slab, soil = cfg.slab_of(n), cfg.soil_of(n)
        fd = foundation_for(slab, soil) if slab.length > 0.0 else None
        out.update({
            f'slab{n}_length_m': slab.length, f'slab{n}_faulting_m': slab.faulting,
            f'soil{n}_mapping': soil.mapping, f'soil{n}_modulus_Pa': soil.modulus,
            f'soil{n}_winkler_Pa': fd.winkler if fd else 0.0,
            f'soil{n}_shear_N': fd.shear if fd else 0.0,
            f'soil{n}_foundation_mass_kg_m': fd.mass if fd else 0.0,
            f'soil{n}_settlement_m': soil.settlement,
            f'soil{n}_void_length_m': soil.void_length, f'soil{n}_tensionless': soil.tensionless,
        })
    return out


def _distress_columns(a: Dict[str, Any]) -> Dict[str, Any]:
    """Wheels off the road and slab contact of a run."""
    w = a['wheels']
    out: Dict[str, Any] = {'tyres': bool(any(w['tyred'])),
                           'separations': int(sum(w['separations'])),
                           'airborne_max_s': float(max(w['airborne_s'], default=0.0))}
    contact = a['contact']
    for n in (1, 2):
        name = f'slab{n}'
        if contact is not None and name in contact.names:
            i = contact.names.index(name)
            out[f'{name}_contact_min_m'] = float(np.min(contact.lengths[:, i]))
        else:
            out[f'{name}_contact_min_m'] = math.nan
    out['contact_refactorizations'] = int(contact.refactorizations) if contact else 0
    return out


def run_case(case: Case) -> CaseResult:
    """
    Run one case and return its flat row (and its histories for history cases).

    Row keys: the case identification, the foundation constants actually used, the
    deflection- and moment-based 1+IM, the peaks (m, N m; up +), the contact-force extremes
    (N, compression +; ``lift_off`` when the minimum is negative) and the step count; the
    diagnostics add alternative 1+IM definitions.  The slab and soil columns are those of
    side 1; a case with ``sides`` adds every side's (:func:`side_columns`), the wheels that
    left the road and the smallest contact lengths of the slabs (nan: linear foundation).
    No wall times: rows are reproducible.
    """
    model = _model_of(case)
    return _case_result(case, model, _simulate(case, model))


def _case_result(case: Case, model: Model, res: Result) -> CaseResult:
    """Return the row (and history) of a case from its run ``res`` on ``model``."""
    cfg = case.config
    a = _arrays(res)
    f = a['f'][1:]
    i = int(np.argmin(a['deck_mid']))
    fd = foundation_for(cfg.slab_of(1), cfg.soil_of(1))
    soil1 = cfg.soil_of(1)
    row: Dict[str, Any] = {
        'study': case.study, 'variant': case.variant, 'case': case.index,
        'param': case.param, 'value': case.value, 'speed_kmh': case.speed_kmh,
        'speed_ms': cfg.vehicles[0].speed, 'seed': case.seed,
        'iso_class': cfg.profile.iso_class if cfg.profile.kind == 'iso8608' else '',
        'start': case.start,
        'mapping': soil1.mapping, 'soil_depth_m': soil1.depth,
        'soil_modulus_Pa': soil1.modulus, 'winkler_Pa': fd.winkler, 'shear_N': fd.shear,
        'foundation_mass_kg_m': fd.mass, 'slab_length_m': cfg.slab_of(1).length,
        'deck_span_m': cfg.deck.span,
        'impact_factor': impact_factor(a['deck_mid'], a['deck_mid_static']),
        'impact_factor_moment': impact_factor(a['deck_moment'], a['deck_moment_static']),
        'deck_midspan_min_m': float(a['deck_mid'][i]),
        'deck_midspan_static_min_m': float(np.min(a['deck_mid_static'])),
        't_deck_midspan_min_s': float(a['t'][i]),
        'deck_moment_max_Nm': float(np.max(a['deck_moment'])),
        'deck_moment_static_max_Nm': float(np.max(a['deck_moment_static'])),
        'slab1_midspan_min_m': float(np.min(a['slab1_mid'])),
        'slab2_midspan_min_m': float(np.min(a['slab2_mid'])),
        'contact_force_min_N': float(np.min(f)) if f.size else 0.0,
        'contact_force_max_N': float(np.max(f)) if f.size else 0.0,
        'lift_off': bool(f.size and float(np.min(f)) < 0.0),
        'steps': int(len(a['t']) - 1),
    }
    if case.sides:
        row.update(side_columns(cfg))
        row.update(_distress_columns(a))
    if case.extras:
        row.update(_alternative_factors(model, a))
    hist = None
    if case.history:
        hist = {k: np.asarray(a[k]).copy() for k in
                ('t', 'deck_mid', 'deck_mid_static', 'slab1_mid', 'slab2_mid')}
        f_all = a['f']
        hist['contact_min'] = np.min(f_all, axis=1) if f_all.size else np.zeros(len(a['t']))
    return CaseResult(case.index, row, hist)


def _finish(cases: Sequence[Case], idx: Sequence[int], model: Model, res: Result,
            out: List[Optional[CaseResult]], cpu_s: float) -> None:
    """Put the rows of the cases ``idx`` (one run ``res``) into ``out``, with their CPU time."""
    for n, i in enumerate(idx):
        t0 = time.process_time()
        r = _case_result(cases[i], model, res)
        out[i] = replace(r, cpu_s=(cpu_s if n == 0 else 0.0) + time.process_time() - t0)


def run_chunk(cases: Sequence[Case], min_batch: Optional[int] = None) -> List[CaseResult]:
    """
    Run cases in this process and return their results in order.

    Cases with the same :func:`~.spec.run_key` take one run.  Those whose models share
    :func:`~vbi_twin.core.batch.batch_key` run together in batches of at most :data:`BATCH`
    (:func:`~vbi_twin.core.batch.simulate_group`); the ``dropped`` start, the iterated
    coupling, tensionless slabs and batches too small to pay
    (:func:`~vbi_twin.core.batch.batch_pays`, ``min_batch``) run one by one.  The rows are
    those of :func:`run_case`, byte for byte.
    """
    out: List[Optional[CaseResult]] = [None] * len(cases)
    twins: Dict[tuple, List[int]] = {}
    for i, case in enumerate(cases):
        twins.setdefault(run_key(case), []).append(i)
    groups: Dict[str, List[Tuple[List[int], Model, float]]] = {}
    for idx in twins.values():
        t0 = time.process_time()
        case = cases[idx[0]]
        model = _model_of(case)
        if case.start == 'dropped' or not_batched(model):
            res = _simulate(case, model)
            _finish(cases, idx, model, res, out, time.process_time() - t0)
        else:
            groups.setdefault(batch_key(model), []).append((idx, model,
                                                            time.process_time() - t0))
    for members in groups.values():
        for k in range(0, len(members), BATCH):
            part = members[k:k + BATCH]
            t0 = time.process_time()
            if not batch_pays([m for _, m, _ in part], min_batch):
                for idx, model, built in part:   # a small batch costs more than single runs
                    t0 = time.process_time()
                    res = _simulate(cases[idx[0]], model)
                    _finish(cases, idx, model, res, out, built + time.process_time() - t0)
                continue
            results = simulate_group([m for _, m, _ in part])
            per_step = (time.process_time() - t0) / sum(m.n_steps for _, m, _ in part)
            for (idx, model, built), res in zip(part, results):
                _finish(cases, idx, model, res, out, built + per_step * model.n_steps)
    return [r for r in out if r is not None]
