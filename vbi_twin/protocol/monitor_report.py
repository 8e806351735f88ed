"""
What the monitor reports (ROS-free): the run's summary and problems, its status, log lines, files.

A crossing's entry (the JSON object on ``/vbi/crossings``, an element of ``crossings`` in the
result file) is :meth:`vbi_twin.core.crossings.CrossingResult.entry`, its CSV row
:meth:`~vbi_twin.core.crossings.CrossingResult.as_row` (the columns of ``vbi-twin traffic``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.crossings import CROSSING_COLUMNS, CrossingResult, Extremes

#: Columns of ``midspans.csv`` (history keys) and its header.
#: Columns of the live twin's crossings CSV: the run (``vbi/reset`` starts the next) first,
#: then those of ``vbi-twin traffic``'s (:data:`~vbi_twin.core.crossings.CROSSING_COLUMNS`).
LIVE_CROSSING_COLUMNS = ('run',) + CROSSING_COLUMNS

HISTORY_COLUMNS = ('t', 'deck_mid', 'deck_mid_static', 'deck_moment', 'deck_moment_static',
                   'slab1_mid', 'slab2_mid')
HISTORY_HEADER = ('t_s,deck_mid_m,deck_mid_static_m,deck_moment_Nm,deck_moment_static_Nm,'
                  'slab1_mid_m,slab2_mid_m')


def _fin(value: float, default: float = 0.0) -> float:
    return float(value) if math.isfinite(value) else default


def _float(text: Optional[str]) -> float:
    try:
        return float(text) if text is not None else math.nan
    except ValueError:
        return math.nan


def summary(run: Extremes, slab_min: Sequence[float], steps: int, iterations: int,
            wall_s: Optional[str]) -> Dict[str, Any]:
    """Whole-run values with the keys of ``vbi-twin crossing --json`` (0 for none)."""
    return {
        'impact_factor': run.impact_factor,
        'impact_factor_moment': run.impact_factor_moment,
        'deck_midspan_min_m': _fin(run.w_min),
        'deck_midspan_static_min_m': _fin(run.ws_min),
        't_deck_midspan_min_s': _fin(run.t_w_min),
        'deck_moment_max_Nm': _fin(run.m_max),
        'deck_moment_static_max_Nm': _fin(run.ms_max),
        'slab1_midspan_min_m': _fin(slab_min[0]),
        'slab2_midspan_min_m': _fin(slab_min[1]),
        'contact_force_min_N': _fin(run.f_min),
        'contact_force_max_N': _fin(run.f_max),
        'lift_off': bool(run.f_min < 0.0),
        'steps': steps,
        # coupling exchanges, as simulate() counts them (one per block of block_steps)
        'iterations': iterations,
        'wall_s': _float(wall_s),
    }


def crossing_text(res: CrossingResult) -> str:
    """Return the log line of a finished crossing."""
    note = '' if res.complete else (f' (incomplete: {res.incomplete_reason}; taken up to '
                                    f'{res.applied_end:.3f} s)')
    return (f'crossing {res.index} ({", ".join(sorted(set(res.vehicles)))}): 1+IM = '
            f'{res.impact_factor:.4f}{note}'
            + (f' above the limit {res.limit:g}' if res.exceeds_limit else ''))


def crossing_values(res: CrossingResult) -> Tuple[bool, str, Dict[str, Any]]:
    """
    Return a finished crossing as a status: warn, its line of text, its CSV row.

    ``warn``: it exceeds its limit or is incomplete; the row: one value per
    :data:`~vbi_twin.core.crossings.CROSSING_COLUMNS` key, in that order.
    """
    row = res.as_row()
    return (bool(res.exceeds_limit or not res.complete), crossing_text(res),
            {k: row[k] for k in CROSSING_COLUMNS})


def live_crossing_row(res: CrossingResult, run: int) -> Dict[str, Any]:
    """Return the CSV row of a finished crossing of run ``run`` (:data:`LIVE_CROSSING_COLUMNS`)."""
    return {'run': int(run), **res.as_row()}


def run_problems(*, bridge_failed: str, finished: bool, steps_taken: int, steps_topic: str,
                 dropped: Dict[str, int], gap_steps: int,
                 crossings: Sequence[Dict[str, Any]]) -> List[str]:
    """
    Return why a run's result is incomplete or empty (an empty list: it is neither).

    Parameters
    ----------
    bridge_failed : str
        The bridge's failure ('' none).
    finished : bool
        Whether the bridge reported the end of the run and the monitor finished it.
    steps_taken : int
        Steps the monitor took (0: none).
    steps_topic : str
        Name of the steps topic, for the text.
    dropped : dict
        Truck name -> last step whose forces were applied.
    gap_steps : int
        Steps never received.
    crossings : sequence of dict
        The crossing entries.

    """
    out = []
    if bridge_failed:
        out.append(f'the bridge failed: {bridge_failed}')
    if not finished:
        out.append('the run did not finish')
    if not steps_taken:
        out.append(f'no step received on {steps_topic}')
    out += [f'truck {name} dropped after step {last}' for name, last in dropped.items()]
    if gap_steps:
        out.append(f'{gap_steps} step(s) missing on {steps_topic}')
    incomplete = sum(1 for c in crossings if not c['complete'])
    if incomplete:
        out.append(f'{incomplete} incomplete crossing(s)')
    return out


def diagnostics(crossings: Sequence[Dict[str, Any]], limit: float, step: int, finished: bool,
                lift_off: Sequence[Dict[str, Any]], f_min: float, dropped: Sequence[str],
                gap_steps: int, rejected: Mapping[str, int], bridge: Mapping[str, str],
                bridge_failed: str, running: Optional[float]
                ) -> Tuple[str, str, Dict[str, Any]]:
    """
    Return the monitor's status for ``/diagnostics``: level, message and key-values.

    The level is ``'error'`` when the bridge failed, ``'warn'`` with a problem (a crossing above
    ``limit``, lift-off, a dropped truck, an incomplete crossing, rejected messages), else
    ``'ok'``; ``running``: the open crossing's 1+IM (None: no crossing open).
    """
    c = crossings[-1] if crossings else None
    exceeded = sum(1 for e in crossings if e['exceeds_limit'])
    incomplete = sum(1 for e in crossings if not e['complete'])
    bridge_rej = {k: v for k, v in bridge.items() if k.startswith('rejected/')}
    n_rej = sum(int(v) for v in bridge_rej.values()) + sum(rejected.values())
    problems = []
    if exceeded:
        problems.append(f'1+IM above {limit:g} in {exceeded} crossing(s)')
    if lift_off:
        problems.append('wheel lift-off')
    if dropped:
        problems.append(f'{len(dropped)} truck(s) dropped')
    if incomplete or gap_steps:
        problems.append('incomplete crossing(s)')
    if n_rej:
        problems.append(f'{n_rej} message(s) rejected')
    level = 'warn' if problems else 'ok'
    if bridge_failed:
        level = 'error'
        problems.insert(0, f'bridge failed: {bridge_failed}')
    if c:
        head = (f'1+IM {c["impact_factor"]:.4f} (crossing {c["index"]}'
                + ('' if c['complete'] else ', incomplete') + ')')
    else:
        head = (f'running 1+IM {running:.4f}' if running is not None
                else 'waiting for a crossing')
    values: Dict[str, Any] = {
        'state': 'finished' if finished else 'running',
        'step': step,
        'impact_limit': limit,
        'running_impact_factor': running if running is not None else math.nan,
        'crossings': len(crossings),
        'last_crossing_impact_factor': c['impact_factor'] if c else math.nan,
        'last_crossing_complete': c['complete'] if c else True,
        'last_crossing_incomplete_reason': c['incomplete_reason'] if c else '',
        'max_crossing_impact_factor': max((e['impact_factor'] for e in crossings
                                           if e['complete']), default=math.nan),
        'crossings_above_limit': exceeded,
        'incomplete_crossings': incomplete,
        'lift_off': bool(lift_off),
        'lift_off_first': (f'{lift_off[0]["axle"]} at {lift_off[0]["t_s"]:.4f} s'
                           if lift_off else ''),
        'contact_force_min_N': f_min if math.isfinite(f_min) else math.nan,
        'dropped_trucks': ','.join(dropped),
        'gap_steps': gap_steps,
    }
    values.update({'bridge_' + k: v for k, v in bridge_rej.items()})
    values.update({f'rejected/{reason}': count for reason, count in rejected.items()})
    return level, head + ('; ' + '; '.join(problems) if problems else ''), values


def write_history(directory: Optional[str], ids: Sequence[str],
                  history: Optional[Dict[str, list]]) -> None:
    """Write ``histories.npz`` and ``midspans.csv`` of the steps taken (if any) to a directory."""
    if not directory or history is None or not history['t']:
        return
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    h = {k: np.concatenate(v) for k, v in history.items()}
    np.savez(d / 'histories.npz', axle_ids=np.array(ids), **h)
    np.savetxt(d / 'midspans.csv', np.column_stack([h[c] for c in HISTORY_COLUMNS]),
               delimiter=',', fmt='%.10e', header=HISTORY_HEADER, comments='')
