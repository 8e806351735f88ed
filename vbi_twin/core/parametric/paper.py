"""Our numbers beside every number the paper states (section 3.3): :func:`paper_comparison`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.parametric.analysis import curves, mapping_metrics, PAPER_AMPLITUDE
from vbi_twin.core.parametric.spec import PAPER_SPEEDS_KMH


@dataclass(frozen=True)
class Comparison:
    """
    One number the paper states beside ours.

    Attributes
    ----------
    quantity : str
        What is compared.
    paper : str
        The paper's statement.
    ours : str
        Our number(s).
    agrees : str
        ``'yes'``, ``'no'``, ``'partly'`` or ``'n/a'`` (the grid lacks the point).
    note : str
        Short pointer to the explanation.

    """

    quantity: str
    paper: str
    ours: str
    agrees: str
    note: str = ''


def _at(c: Dict[float, Tuple[np.ndarray, np.ndarray]], speed: float, x: float
        ) -> Optional[float]:
    if speed not in c:
        return None
    xs, ys = c[speed]
    hit = np.nonzero(np.isclose(xs, x, rtol=1e-9))[0]
    return float(ys[hit[0]]) if hit.size else None


def _close(ours: float, paper: float, tol: float = 0.01) -> str:
    return 'yes' if abs(ours - paper) <= tol else 'no'


def paper_comparison(rows: Dict[str, Sequence[Dict[str, Any]]], primary: Dict[str, str]
                     ) -> List[Comparison]:
    """
    Set our numbers beside every number the paper states (section 3.3).

    Parameters
    ----------
    rows : dict
        Study name -> CSV rows (studies not run are skipped).
    primary : dict
        Study name -> primary variant name.

    """
    out: List[Comparison] = []
    if 'soil-modulus' in rows:
        c = curves(rows['soil-modulus'], primary['soil-modulus'])
        for v, paper in ((100.0, 1.223), (120.0, 1.254)):
            y = _at(c, v, 1e5)
            if v in c:
                xs, ys = c[v]
                k = int(np.argmax(ys))
                ours = (f'{y:.3f} at 1e5; max {ys[k]:.3f} at E_s = {xs[k]:.3g} Pa'
                        if y is not None else f'max {ys[k]:.3f} at E_s = {xs[k]:.3g} Pa')
                agree = _close(y if y is not None else float(ys[k]), paper)
                if agree == 'no' and np.isclose(xs[k], 1e5):
                    agree = 'partly'
                out.append(Comparison(f'max 1+IM over E_s at {v:g} km/h (Fig. 7)',
                                      f'{paper} at E_s = 1e5 Pa', ours, agree,
                                      'location of the maximum vs its value'))
            else:
                out.append(Comparison(f'max 1+IM over E_s at {v:g} km/h (Fig. 7)',
                                      f'{paper} at E_s = 1e5 Pa', 'speed not run', 'n/a'))
        amps = mapping_metrics(rows['soil-modulus'], primary['soil-modulus']).amplitude
        if amps:
            lo, hi = min(amps.values()), max(amps.values())
            inside = [PAPER_AMPLITUDE[0] - 1e-3 <= a <= PAPER_AMPLITUDE[1] + 1e-3
                      for a in amps.values()]
            out.append(Comparison(
                'range of change of 1+IM with E_s, per speed (Fig. 7)', '0.026 to 0.038',
                f'{lo:.3f} to {hi:.3f} (' + ', '.join(f'{v:g}: {a:.3f}'
                                                      for v, a in sorted(amps.items())) + ')',
                'yes' if all(inside) else 'partly' if any(inside) else 'no'))
            c_all = curves(rows['soil-modulus'], primary['soil-modulus'])
            chg = {v: float(ys[-1] - ys[0]) for v, (_, ys) in c_all.items()}
            out.append(Comparison('trend of 1+IM from E_s = 1e5 to 1e8 Pa',
                                  'decreases with stiffer soil',
                                  ', '.join(f'{v:g}: {d:+.3f}' for v, d in sorted(chg.items())),
                                  'yes' if all(d < 0 for d in chg.values()) else 'partly'))
    if 'shear-stiffness' in rows:
        c = curves(rows['shear-stiffness'], primary['shear-stiffness'])
        for v, paper in zip(PAPER_SPEEDS_KMH, (1.121, 1.131, 1.112, 1.211, 1.247)):
            if v not in c:
                out.append(Comparison(f'peak 1+IM over k_s at {v:g} km/h (Fig. 9)', f'{paper}',
                                      'speed not run', 'n/a'))
                continue
            xs, ys = c[v]
            k = int(np.argmax(ys))
            out.append(Comparison(f'peak 1+IM over k_s at {v:g} km/h (Fig. 9)', f'{paper}',
                                  f'{ys[k]:.3f} at k_s = {xs[k]:.3g} N', _close(ys[k], paper)))
        trend = {v: float(c[v][1][-1] - c[v][1][0]) for v in PAPER_SPEEDS_KMH if v in c}
        if trend:
            ok = [(d > 0) == (v == 80.0) for v, d in trend.items()]
            out.append(Comparison('change of 1+IM from k_s = 1e5 to 1e8 N',
                                  'decreases (limited); increases at 80 km/h',
                                  ', '.join(f'{v:g}: {d:+.4f}' for v, d in trend.items()),
                                  'yes' if all(ok) else 'partly' if any(ok) else 'no'))
    if 'slab-length' in rows:
        c = curves(rows['slab-length'], primary['slab-length'])
        for v in (40.0, 60.0, 80.0):
            if v in c:
                xs, ys = c[v]
                k = int(np.argmax(ys))
                out.append(Comparison(f'max 1+IM over slab length at {v:g} km/h (Fig. 11)',
                                      '< 1.12 for all lengths',
                                      f'{ys[k]:.3f} at {xs[k]:g} m',
                                      'yes' if ys[k] < 1.12 else 'no'))
        if 100.0 in c:
            xs, ys = c[100.0]
            k = int(np.argmax(ys))
            out.append(Comparison('slab length of the 1+IM peak at 100 km/h (Fig. 11)',
                                  '9 m (then decreasing to 12 m)',
                                  f'{xs[k]:g} m (1+IM {ys[k]:.3f}; {ys[-1]:.3f} at '
                                  f'{xs[-1]:g} m)',
                                  'yes' if abs(xs[k] - 9.0) <= 0.5 else 'no'))
        if 120.0 in c:
            xs, ys = c[120.0]
            slope = float(np.polyfit(xs, ys, 1)[0])
            out.append(Comparison('trend of 1+IM with slab length at 120 km/h (Fig. 11)',
                                  'increases with the length',
                                  f'linear-fit slope {slope * 1e3:+.2f}e-3 per m; '
                                  f'{ys[0]:.3f} at {xs[0]:g} m, {ys[-1]:.3f} at {xs[-1]:g} m',
                                  'yes' if slope > 0 else 'no'))
    allv = [r['impact_factor'] for name in ('soil-modulus', 'shear-stiffness', 'slab-length')
            for r in rows.get(name, ())]
    if allv:
        out.append(Comparison('all 1+IM of the three parametric studies (every variant) below '
                              'the AASHTO value', '< 1.33 (all cases)',
                              f'max {max(allv):.3f}', 'yes' if max(allv) < 1.33 else 'no'))
    return out
