"""
Plausibility of a long run: the response bound of a traffic stream and the damping warning.

A traffic stream integrates the structures for hours of traffic, so a response that grows
without bound (a numerical instability, or a resonance of an undamped model) would otherwise
fill the results with numbers no bridge can produce.  :class:`ResponseGuard` stops it: the
dynamic deck midspan deflection may not exceed :data:`RESPONSE_RATIO` times the largest
quasi-static midspan deflection seen so far in the stream (the static response of the
heaviest axle group that crossed).  That ratio is a dynamic amplification ``1+IM``; measured
and computed ``1+IM`` of road bridges stay below about 2 (design codes use 1.33), so a ratio
of 10 is far outside anything physical and never stops a run that is right.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from vbi_twin.core.config import SolverConfig
from vbi_twin.core.errors import UnphysicalResponseError

#: Largest |dynamic| / max |quasi-static| deck midspan deflection a stream accepts.
RESPONSE_RATIO = 10.0


class ResponseGuard:
    """
    Stop a stream whose deck response is no longer physical.

    Parameters
    ----------
    ratio : float
        Bound on ``max |w| / max |w_static|`` (see the module docstring).

    Attributes
    ----------
    static_max : float
        Largest quasi-static midspan deflection magnitude seen so far (m).

    """

    def __init__(self, ratio: float = RESPONSE_RATIO) -> None:
        self.ratio = float(ratio)
        self.static_max = 0.0

    def check(self, k0: int, dt: float, w: np.ndarray, ws: np.ndarray) -> None:
        """
        Check the steps ``k0 + 1 .. k0 + n`` of a segment.

        Parameters
        ----------
        k0 : int
            Step before the segment.
        dt : float
            Time step (s).
        w, ws : ndarray (n,)
            Dynamic and quasi-static deck midspan deflection (m, up +).

        Raises
        ------
        UnphysicalResponseError
            At the first step where ``|w|`` exceeds ``ratio`` times the largest ``|ws|`` seen
            up to that step.

        """
        if not len(w):
            return
        seen = np.maximum.accumulate(np.maximum(np.abs(ws), self.static_max))
        bad = np.flatnonzero((np.abs(w) > self.ratio * seen) & (seen > 0.0))
        self.static_max = float(seen[-1])
        if not len(bad):
            return
        i = int(bad[0])
        t = (k0 + 1 + i) * dt
        bound = self.ratio * float(seen[i])
        raise UnphysicalResponseError(
            f'the deck midspan deflection {w[i]:.4g} m at t = {t:.4f} s is more than '
            f'{self.ratio:g} times the largest static deflection {float(seen[i]):.4g} m: the '
            'response is no longer physical', t, float(w[i]), bound)


def zero_damping_warning(solver: SolverConfig) -> Optional[str]:
    """
    Return the warning for a traffic run on undamped structures, None if they are damped.

    Parameters
    ----------
    solver : SolverConfig
        The solver settings (``damping_ratios``).

    """
    if any(r > 0.0 and math.isfinite(r) for r in solver.damping_ratios):
        return None
    return ('solver.damping_ratios is (0, 0): the structures are undamped. Real bridges have '
            '1-3 % of critical damping; the case study of the paper has none because its '
            'single-crossing comparisons are undamped, which changes 1+IM little over one '
            'crossing, but over many crossings an undamped deck keeps every vibration the '
            'vehicles leave. Set e.g. --set solver.damping_ratios=[0.02,0.02] for traffic.')
