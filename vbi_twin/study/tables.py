"""
The CSV files of the studies: one row per run, and the time histories of the history runs.

Floats are written at full precision (``repr``), so that a file read back gives the numbers
of the run and two runs of a study compare byte for byte.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, TYPE_CHECKING, Union

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from vbi_twin.study.runner import StudyRun


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def write_csv(path: Union[str, Path], rows: Sequence[Dict[str, Any]]) -> Path:
    """Write rows (columns in order of first appearance; floats at full precision)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fields: List[str] = []
    for r in rows:
        for k in r:
            if k not in fields:
                fields.append(k)
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh, lineterminator='\n')
        w.writerow(fields)
        for r in rows:
            w.writerow([_fmt(r.get(k, '')) for k in fields])
    return path


def _parse(text: str) -> Any:
    if text in ('true', 'false'):
        return text == 'true'
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_csv(path: Union[str, Path]) -> List[Dict[str, Any]]:
    """Read a CSV written by :func:`write_csv` back into typed rows."""
    with open(path, newline='') as fh:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def write_history_csv(path: Union[str, Path], run: 'StudyRun') -> Optional[Path]:
    """
    Write the history runs of a study: ``t_s`` and per value the slab 1 and deck midspans.

    Columns ``slab1_mid_m@VALUE``, ``deck_mid_m@VALUE``, ``deck_mid_static_m@VALUE`` (m, up +);
    histories of different lengths are padded with empty cells.
    """
    hist = run.histories
    if not hist:
        return None
    n = max(len(h['t']) for _, h in hist)
    longest = max(hist, key=lambda ch: len(ch[1]['t']))[1]['t']
    cols = {'t_s': longest}
    for c, h in hist:
        for k in ('slab1_mid', 'deck_mid', 'deck_mid_static'):
            cols[f'{k}_m@{c.value:g}'] = h[k]
    path = Path(path)
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh, lineterminator='\n')
        w.writerow(list(cols))
        for i in range(n):
            w.writerow([repr(float(v[i])) if i < len(v) else '' for v in cols.values()])
    return path
