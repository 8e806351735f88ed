"""


Analysis of study rows: curves per speed, the mapping metrics and roughness statistics.

These helpers work on the result rows only (from a run or read back from the CSVs).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, Iterable, List, Sequence, Tuple

import numpy as np


def curves(rows: Iterable[Dict[str, Any]], variant: str, y: str = 'impact_factor'
           ) -> Dict[float, Tuple[np.ndarray, np.ndarray]]:
    """``{speed_kmh: (values, y)}`` of one variant, values ascending."""
    out: Dict[float, List[Tuple[float, float]]] = {}
    for r in rows:
        if r['variant'] == variant:
            out.setdefault(r['speed_kmh'], []).append((r['value'], r[y]))
    res = {}
    for v, pts in out.items():
        pts.sort()
        res[v] = (np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return res


def variant_curve(rows: Iterable[Dict[str, Any]], variant: str, y: str = 'impact_factor'
                  ) -> Tuple[np.ndarray, np.ndarray]:
    """``(speeds, y)`` of one variant of a speed-type study (one row per speed)."""
    pts = sorted((r['value'], r[y]) for r in rows if r['variant'] == variant)
    return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])


def _interp(xs: np.ndarray, ys: np.ndarray, x: float, log: bool) -> float:
    if log:
        return float(np.interp(math.log10(x), np.log10(xs), ys))
    return float(np.interp(x, xs, ys))


@dataclass(frozen=True)
class MappingMetrics:
    """
    How one soil-modulus variant's curves compare with the paper's description of Fig. 7.

    The paper says: 1+IM decreases with stiffer soil, the change is significant between
    E_s = 1e6 and 5e7 Pa ("a considerable decrease from 1e6"), and its amplitude is
    0.026-0.038 for all speeds.

    Attributes
    ----------
    variant : str
        Variant name.
    amplitude : dict
        ``max - min`` of 1+IM over E_s per speed.
    band_fraction : dict
        Share of the drop from the softest to the stiffest soil that happens between 1e6 and
        5e7 Pa, per speed.
    below_fraction : dict
        Share of that drop that happens below 1e6 Pa, per speed.
    e_half : dict
        E_s (Pa) where 1+IM is first halfway between its values at the ends of the grid.
    monotone : dict
        Share of the grid steps over which 1+IM does not rise (by more than 1e-4), per speed.
    at_softest : dict
        1+IM at the softest soil per speed.
    trend_score : float
        ``(1 - mean band fraction) + (1 - mean monotone share)``: 0 when every curve falls
        monotonically and only inside 1e6..5e7 Pa; lower is closer to the paper's trends.
    amplitude_error : float
        Mean distance (over speeds) of the amplitude from [0.026, 0.038].

    """

    variant: str
    amplitude: Dict[float, float]
    band_fraction: Dict[float, float]
    below_fraction: Dict[float, float]
    e_half: Dict[float, float]
    monotone: Dict[float, float]
    at_softest: Dict[float, float]
    trend_score: float
    amplitude_error: float


PAPER_AMPLITUDE = (0.026, 0.038)
PAPER_BAND = (1e6, 5e7)
#: Rise of 1+IM (between neighbouring grid values) still counted as "not rising".
MONOTONE_TOLERANCE = 1e-4


def mapping_metrics(rows: Sequence[Dict[str, Any]], variant: str) -> MappingMetrics:
    """Compute :class:`MappingMetrics` of one variant of the soil-modulus rows."""
    amp, band, below, ehalf, mono, soft = {}, {}, {}, {}, {}, {}
    for v, (xs, ys) in sorted(curves(rows, variant).items()):
        amp[v] = float(np.max(ys) - np.min(ys))
        soft[v] = float(ys[0])
        drop = float(ys[0] - ys[-1])
        steps = np.diff(ys)
        mono[v] = float(np.mean(steps <= MONOTONE_TOLERANCE)) if steps.size else math.nan
        lo, hi = max(PAPER_BAND[0], xs[0]), min(PAPER_BAND[1], xs[-1])
        if abs(drop) > 1e-12 and hi > lo:
            band[v] = (_interp(xs, ys, lo, True) - _interp(xs, ys, hi, True)) / drop
            below[v] = (float(ys[0]) - _interp(xs, ys, lo, True)) / drop
        else:
            band[v] = below[v] = math.nan
        mid = 0.5 * (ys[0] + ys[-1])
        ehalf[v] = math.nan
        for k in range(len(xs) - 1):
            a, b = ys[k] - mid, ys[k + 1] - mid
            if a == 0.0:
                ehalf[v] = float(xs[k])
                break
            if a * b < 0.0:
                la, lb = math.log10(xs[k]), math.log10(xs[k + 1])
                ehalf[v] = float(10.0 ** (la + (lb - la) * a / (a - b)))
                break
    lo_a, hi_a = PAPER_AMPLITUDE
    dist = [max(lo_a - a, 0.0, a - hi_a) for a in amp.values()]
    bands = [b for b in band.values() if math.isfinite(b)]
    monos = [m for m in mono.values() if math.isfinite(m)]
    trend = (1.0 - float(np.mean(bands)) if bands else 1.0) \
        + (1.0 - float(np.mean(monos)) if monos else 1.0)
    return MappingMetrics(variant, amp, band, below, ehalf, mono, soft, trend,
                          float(np.mean(dist)) if dist else math.nan)


def percentile95(x: Sequence[float]) -> float:
    """95th percentile with linear interpolation (numpy's default)."""
    return float(np.percentile(np.asarray(x, dtype=float), 95.0))


def roughness_summary(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Per variant and speed: runs, mean, standard deviation, 95th percentile, maximum of 1+IM."""
    groups: Dict[Tuple[str, float], List[Dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r['variant'], r['speed_kmh']), []).append(r)
    out = []
    for (var, v), rs in groups.items():
        im = np.array([r['impact_factor'] for r in rs])
        imm = np.array([r['impact_factor_moment'] for r in rs])
        out.append({'variant': var, 'speed_kmh': v, 'runs': len(rs),
                    'mean': float(np.mean(im)), 'std': float(np.std(im)),
                    'p95': percentile95(im), 'max': float(np.max(im)),
                    'mean_moment': float(np.mean(imm)), 'p95_moment': percentile95(imm),
                    'lift_off_runs': int(sum(bool(r['lift_off']) for r in rs)),
                    'contact_force_min_N': float(min(r['contact_force_min_N'] for r in rs))})
    return out
