"""
Impact factor 1+IM: dynamic response over the quasi-static response of the same deck model.

``1 + IM = max_t |w_dyn(t)| / max_t |w_static(t)|`` where ``w_static`` is the deck midspan
deflection under the static axle loads placed at the same positions at each time (a
quasi-static sweep with the deck stiffness matrix, :func:`vbi_twin.core.responses.quasi_static`).
The moment-based factor uses the midspan bending moment ``EI w''`` instead.
"""

from __future__ import annotations

import numpy as np

__all__ = ['impact_factor']


def impact_factor(dynamic: np.ndarray, static: np.ndarray) -> float:
    """``max |dynamic| / max |static|``; NaN when the static response is zero."""
    smax = float(np.max(np.abs(static))) if len(static) else 0.0
    if smax == 0.0:
        return float('nan')
    return float(np.max(np.abs(dynamic))) / smax
