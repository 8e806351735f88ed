"""
The settlement study (issue 14, approach-slab distress): its series, cases and crossings.

Every run has the wheels on tyres (``solver.tyres``) and both slabs on a tensionless
foundation (``soil.tensionless``): a slab over a washout, or pressed by a truck over a settled
soil, may lift off the soil, and a wheel may leave the road.  The series, each a set of
variants (curve families) against one parameter, one curve per speed:

* ``slab 1``, ``both slabs``: settlement Delta of the embankment (m, positive down) under slab
  1, or under both slabs, over the study grid (default 0-100 mm);
* ``slab 1, V m void``: the settlement series of slab 1 over a void of the longest void length;
* ``slab 1, no jump``, ``both slabs, no jump``: the same series with the wheels glued to the
  road (no tyres): what the no-jump model says (a negative contact force is lift-off);
* ``void slab 1``, ``void both slabs``: the void length (m, from the abutment end) at the
  settlement :data:`VOID_SETTLEMENT`;
* ``slab 1 L = x m``: the settlement series of slab 1 (every other grid value) with slab 1
  ``x`` m long (elements scaled to keep their length); the base length is the ``slab 1``
  series.

:func:`limit_crossing` reads off where a curve reaches the AASHTO 1+IM.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.parametric.spec import AASHTO_LIMIT, Case, history_speed, SPECS, \
    StudyPlan, Variant, with_speed
from vbi_twin.core.vehicles import vehicle_axles

#: Void lengths (m) of the void series.
DEFAULT_VOIDS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
#: Slab 1 lengths (m) of the slab-length series (3-12 m, as the paper's slab-length study).
DEFAULT_SLAB_LENGTHS = (3.0, 4.5, 6.0, 9.0, 12.0)
#: Settlement (m) of the void series.
VOID_SETTLEMENT = 0.05

#: The series of the study, by variant-name prefix (the CSV ``variant`` column).
SERIES_SETTLEMENT = ('slab 1', 'both slabs')
NO_JUMP = ', no jump'
VOID_PREFIX = 'void '
LENGTH_PREFIX = 'slab 1 L = '


def _rounded(values: Sequence[float]) -> Tuple[float, ...]:
    """Values rounded to 1e-9 (a linspace of 0..0.1 gives 0.30000000000000004)."""
    return tuple(round(float(v), 9) + 0.0 for v in values)


def without_tyres(cfg: VbiConfig) -> VbiConfig:
    """Return ``cfg`` with every wheel glued to the road (no tyre anywhere: no-jump model)."""
    ov: Dict[str, Any] = {'solver.tyres': False}
    for i, v in enumerate(cfg.vehicles):
        ov[f'vehicles.{i}.tyres'] = False
        if v.preset != 'hl93' and any(a.tyred for a in v.axles):
            ov[f'vehicles.{i}.axles'] = tuple(replace(a, tyre_stiffness=0.0, tyre_damping=0.0)
                                              for a in v.axles)
    return with_overrides(cfg, ov)


def distress_base(base: VbiConfig) -> VbiConfig:
    """Return the study's base: tyres on every interacting axle, tensionless soil on both sides."""
    ov: Dict[str, Any] = {'solver.tyres': True, 'soil.tensionless': True}
    for side in (1, 2):
        if getattr(base, f'soil{side}').get('tensionless') is not None:
            ov[f'soil{side}.tensionless'] = True
    return with_overrides(base, ov)


def _on(cfg: VbiConfig, key: str, sides: Sequence[int], value: float) -> VbiConfig:
    return with_overrides(cfg, {f'soil{s}.{key}': float(value) for s in sides})


def settlement_plan(base: VbiConfig, speeds_kmh: Sequence[float],
                    values: Optional[Sequence[float]] = None,
                    voids: Sequence[float] = DEFAULT_VOIDS,
                    slab_lengths: Sequence[float] = DEFAULT_SLAB_LENGTHS,
                    history_speed_kmh: Optional[float] = None) -> StudyPlan:
    """
    Build the cases of the settlement study (module docstring).

    Parameters
    ----------
    base : VbiConfig
        The configuration (the case study by default); slab 1 must exist.
    speeds_kmh : sequence of float
        Speeds of the curves (km/h).
    values : sequence of float, optional
        Settlements Delta (m, >= 0), default 0, 10, ..., 100 mm.
    voids : sequence of float
        Void lengths (m) of the void series; the longest also makes the void variant of the
        settlement series (none when it is 0).
    slab_lengths : sequence of float
        Slab 1 lengths (m) of the slab-length series (the base length is left out: the
        ``slab 1`` series is it).
    history_speed_kmh : float, optional
        Speed of the time-history runs (settlements 0, 50, 100 mm), default the first
        vehicle's.

    Raises
    ------
    ConfigError
        For a base without slab 1, a negative settlement or void or slab length, or a value
        the configuration refuses (a void longer than the slab).

    """
    spec = SPECS['settlement']
    if base.slab_of(1).length <= 0.0:
        raise ConfigError('slab1.length', 0.0, 'an approach slab 1 for the settlement study')
    vals = _rounded(values if values is not None else spec.default_values())
    voids = _rounded(sorted(set(voids)))
    lengths = _rounded(sorted(set(slab_lengths)))
    for key, seq in (('--values', vals), ('--voids', voids), ('--slab-lengths', lengths)):
        if not seq or any(not (math.isfinite(v) and v >= 0.0) for v in seq):
            raise ConfigError(key, seq, 'one or more finite values >= 0')
    if any(v <= 0.0 for v in lengths):
        raise ConfigError('--slab-lengths', lengths, 'slab lengths > 0 m')
    hs = history_speed(base, history_speed_kmh)
    tyred = distress_base(base)
    glued = without_tyres(tyred)
    slab1 = base.slab_of(1)
    series: List[Tuple[Variant, str, Tuple[int, ...], Tuple[float, ...]]] = []
    for cfg, tail, note in ((tyred, '', 'wheels on tyres'),
                            (glued, NO_JUMP, 'no tyres: wheels glued to the road')):
        series.append((Variant('slab 1' + tail, cfg, note=f'settlement of slab 1, {note}'),
                       'soil1.settlement', (1,), vals))
        series.append((Variant('both slabs' + tail, cfg,
                               note=f'the same settlement under both slabs, {note}'),
                       'soil1+2.settlement', (1, 2), vals))
        if not tail and voids[-1] > 0.0:
            cv = _on(tyred, 'void_length', (1,), voids[-1])
            series.append((Variant(f'slab 1, {voids[-1]:g} m void', cv,
                                   note=f'settlement of slab 1 over a {voids[-1]:g} m void'),
                           'soil1.settlement', (1,), vals))
    if len(voids) > 1:
        for name, sides in (('slab 1', (1,)), ('both slabs', (1, 2))):
            cv = _on(tyred, 'settlement', sides, VOID_SETTLEMENT)
            series.append((Variant(VOID_PREFIX + name, cv,
                                   note=f'void length at {VOID_SETTLEMENT * 1e3:g} mm '
                                        f'settlement of {name}'),
                           ('soil1.void_length' if sides == (1,) else 'soil1+2.void_length'),
                           sides, voids))
    coarse = vals[::2] if vals[-1] in vals[::2] else vals[::2] + (vals[-1],)
    for length in lengths:
        if abs(length - slab1.length) < 1e-9:
            continue
        n_el = max(2, int(round(slab1.n_elements * length / slab1.length)))
        cl = with_overrides(tyred, {'slab1.length': length, 'slab1.n_elements': n_el})
        series.append((Variant(f'{LENGTH_PREFIX}{length:g} m', cl,
                               note=f'settlement of slab 1 {length:g} m long ({n_el} '
                                    'elements)'),
                       'soil1.settlement', (1,), coarse))
    cases: List[Case] = []
    for var, param, sides, xs in series:
        key = 'void_length' if 'void' in param else 'settlement'
        for x in xs:
            cfg_x = _on(var.config, key, sides, x)
            for v in speeds_kmh:
                cases.append(Case('settlement', var.name, len(cases), param, float(x),
                                  float(v), with_speed(cfg_x, v), sides=True))
    for x in _rounded(h for h in spec.history_values if h <= vals[-1] + 1e-12):
        cfg_x = _on(tyred, 'settlement', (1,), x)
        cases.append(Case('settlement', 'slab 1', len(cases), 'soil1.settlement', x, float(hs),
                          with_speed(cfg_x, hs), history=True, sides=True))
    variants = tuple(s[0] for s in series)
    return StudyPlan(spec, vals, tuple(float(v) for v in speeds_kmh), variants, tuple(cases),
                     float(hs))


def any_tyres(cfg: VbiConfig) -> bool:
    """Whether some axle of ``cfg`` rides on a tyre."""
    return any(a.tyred for v in cfg.vehicles for a in vehicle_axles(v, cfg.solver.tyres))


def limit_crossing(xs: Sequence[float], ys: Sequence[float], limit: float = AASHTO_LIMIT
                   ) -> Optional[float]:
    """
    Return the first ``x`` at which the curve ``ys(xs)`` reaches ``limit``, or None.

    Linear interpolation between the last grid point below the limit and the first at or
    above it; ``xs[0]`` if the curve starts at or above it; None if no point reaches it
    ("not reached up to ``xs[-1]``").  ``xs`` must be increasing.
    """
    x = np.asarray(xs, dtype=float)
    y = np.asarray(ys, dtype=float)
    hit = np.nonzero(y >= limit)[0]
    if not hit.size:
        return None
    k = int(hit[0])
    if k == 0:
        return float(x[0])
    x0, x1, y0, y1 = x[k - 1], x[k], y[k - 1], y[k]
    return float(x0 + (x1 - x0) * (limit - y0) / (y1 - y0))


def crossings(rows: Sequence[Dict[str, Any]], variant: str, y: str = 'impact_factor',
              limit: float = AASHTO_LIMIT) -> Dict[float, Optional[float]]:
    """Return ``{speed_kmh: x where y reaches limit, or None}`` of a variant (limit_crossing)."""
    from vbi_twin.core.parametric.analysis import curves
    return {v: limit_crossing(xs, ys, limit)
            for v, (xs, ys) in sorted(curves(rows, variant, y).items())}


def series_variants(names: Sequence[str]) -> Dict[str, List[str]]:
    """Group variant names into the study's series: settlement, no-jump, void, slab length."""
    out: Dict[str, List[str]] = {'settlement': [], 'no-jump': [], 'void': [], 'length': []}
    for n in names:
        if n.endswith(NO_JUMP):
            out['no-jump'].append(n)
        elif n.startswith(VOID_PREFIX):
            out['void'].append(n)
        elif n.startswith(LENGTH_PREFIX):
            out['length'].append(n)
        else:
            out['settlement'].append(n)
    return out
