"""
What the monitor reports (ROS-free): crossing entries and log lines, problems, history files.

A crossing entry is the JSON object on ``/vbi/crossings``, an element of ``crossings`` in the
result file and (with ``n_vehicles``, ``limit`` and ``;``-joined vehicles) a row of the
crossings CSV.  An incomplete crossing (``complete`` false, ``incomplete_reason`` says why)
has its 1+IM and extremes over the steps up to ``applied_end_s`` (see
:class:`vbi_twin.nodes.crossing_state.Extremes`) and is never an exceedance.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Sequence

import numpy as np

from vbi_twin.nodes.crossing_state import Extremes

#: Columns of the ``crossings_csv`` summary.
CROSSING_CSV_COLUMNS = ('index', 'start_s', 'end_s', 'n_vehicles', 'vehicles', 'impact_factor',
                        'impact_factor_moment', 'exceeds_limit', 'limit', 'deck_midspan_min_m',
                        'deck_midspan_static_min_m', 'contact_force_min_N', 'complete',
                        'incomplete_reason', 'applied_end_s')
#: Columns of ``midspans.csv`` (history keys) and its header.
HISTORY_COLUMNS = ('t', 'deck_mid', 'deck_mid_static', 'deck_moment', 'deck_moment_static',
                   'slab1_mid', 'slab2_mid')
HISTORY_HEADER = ('t_s,deck_mid_m,deck_mid_static_m,deck_moment_Nm,deck_moment_static_Nm,'
                  'slab1_mid_m,slab2_mid_m')


def crossing_entry(c: Extremes, index: int, dt: float, limit: float,
                   vehicles: Iterable[str]) -> Dict[str, Any]:
    """Return the entry of a finished crossing ``c`` (times in s, forces in N, w in m)."""
    return {
        'index': index,
        'start_s': c.start * dt,
        'end_s': c.end * dt,
        'impact_factor': c.impact_factor,
        'impact_factor_moment': c.impact_factor_moment,
        'deck_midspan_min_m': float(c.w_min),
        'deck_midspan_static_min_m': float(c.ws_min),
        'contact_force_min_N': float(c.f_min) if np.isfinite(c.f_min) else None,
        'vehicles': sorted(set(vehicles)),
        'complete': c.complete,
        'exceeds_limit': c.exceeds(limit),
        'incomplete_reason': '; '.join(c.reasons),
        'applied_end_s': c.window_end * dt,
    }


def csv_row(entry: Dict[str, Any], limit: float) -> Dict[str, Any]:
    """Return the crossings-CSV row of a crossing entry."""
    return {**entry, 'vehicles': ';'.join(entry['vehicles']),
            'n_vehicles': len(entry['vehicles']), 'limit': limit}


def crossing_text(entry: Dict[str, Any], limit: float) -> str:
    """Return the log line of a crossing entry."""
    note = '' if entry['complete'] else (f' (incomplete: {entry["incomplete_reason"]}; taken '
                                         f'up to {entry["applied_end_s"]:.3f} s)')
    return (f'crossing {entry["index"]} ({", ".join(entry["vehicles"])}): 1+IM = '
            f'{entry["impact_factor"]:.4f}{note}'
            + (f' above the limit {limit:g}' if entry['exceeds_limit'] else ''))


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
