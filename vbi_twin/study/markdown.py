"""Markdown pieces of the study report: tables, images, numbers."""

from __future__ import annotations

import math
from typing import Any, Dict, Sequence

import numpy as np


def table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """Return a Markdown table of ``rows`` under ``header``."""
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    for r in rows:
        lines.append('| ' + ' | '.join(str(x) for x in r) + ' |')
    return '\n'.join(lines) + '\n'


def image(path: str, alt: str) -> str:
    """Return a Markdown image line."""
    return f'![{alt}]({path})\n'


def fixed(x: float, nd: int = 3) -> str:
    """Return ``x`` with ``nd`` decimals, ``n/a`` for None or a non-finite value."""
    return 'n/a' if x is None or not math.isfinite(x) else f'{x:.{nd}f}'


def finite_mean(d: Dict[float, float]) -> float:
    """Return the mean of the finite values of ``d`` (nan: none)."""
    vals = [v for v in d.values() if math.isfinite(v)]
    return float(np.mean(vals)) if vals else math.nan
