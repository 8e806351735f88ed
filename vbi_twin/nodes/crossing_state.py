"""
What the monitor keeps per event (a crossing, the whole run) and which step blocks it takes.

ROS-free: the monitor node feeds it decoded ``/vbi/steps`` rows; the tests feed it directly.

- :class:`Extremes`: running maxima and minima of one event.  An event made incomplete by a
  fault while it is open (a truck dropped, steps missing) is *frozen* at the first step the
  fault touches: its 1+IM and extremes are those of the steps before it, over which every one
  of its vehicles' forces was applied (``applied_end``), and it is never an exceedance.
- :class:`BlockSequence`: the step the next ``/vbi/steps`` block should start with; a block
  that starts later is taken, and the steps in between are a gap (counted, never waited for
  once a further block confirms it); a block that starts earlier (a duplicate, or one
  overtaken) or beyond the run is refused.
"""

from __future__ import annotations

from typing import Dict, List, Optional, Tuple

import numpy as np

#: Verdicts of :meth:`BlockSequence.take`.
TAKE, GAP, LATE = 'take', 'gap', 'late'


class Extremes:
    """
    Running maxima/minima of one event (a crossing or the whole run).

    Parameters
    ----------
    k : int
        First step of the event.

    Attributes
    ----------
    start, end : int
        First and last step of the event seen so far.
    last_on : int
        Last step with an axle on the deck (crossings).
    applied_end : int or None
        Last step whose values are in the extremes; None while the event is not frozen.
    reasons : list of str
        Why the event is incomplete (empty: complete).

    """

    def __init__(self, k: int) -> None:
        self.start = k
        self.last_on = k
        self.end = k
        self.dyn_abs = 0.0
        self.sta_abs = 0.0
        self.mom_abs = 0.0
        self.smom_abs = 0.0
        self.w_min = np.inf
        self.t_w_min = 0.0
        self.ws_min = np.inf
        self.mom_max = -np.inf
        self.smom_max = -np.inf
        self.f_min = np.inf
        self.f_max = -np.inf
        self.slab_min = [np.inf, np.inf]
        self.vehicles: set = set()
        self.reasons: List[str] = []
        self.applied_end: Optional[int] = None
        self._added = False

    @property
    def complete(self) -> bool:
        """Whether nothing made the event incomplete."""
        return not self.reasons

    @property
    def frozen(self) -> bool:
        """Whether the extremes no longer take steps (a fault while the event was open)."""
        return self.applied_end is not None

    def mark(self, reason: str) -> None:
        """Mark the event incomplete without freezing it (a fault before it started)."""
        if reason not in self.reasons:
            self.reasons.append(reason)

    def freeze(self, k: int, reason: str) -> None:
        """
        Mark the event incomplete because of a fault at step ``k``; keep the steps before ``k``.

        The extremes stop taking steps (:meth:`add` then only moves ``end``); a second fault
        adds its reason only.
        """
        self.mark(reason)
        if self.applied_end is None:
            self.applied_end = min(self.end, k - 1) if self._added else k - 1

    @property
    def window_end(self) -> int:
        """Last step over which the 1+IM and the extremes are taken."""
        return self.end if self.applied_end is None else self.applied_end

    def add(self, k: int, t: float, w: float, ws: float, mom: float, smom: float) -> None:
        """Take the midspan values of step ``k`` at time ``t`` (s)."""
        self.end = k
        if self.applied_end is not None:
            return
        self._added = True
        self.dyn_abs = max(self.dyn_abs, abs(w))
        self.sta_abs = max(self.sta_abs, abs(ws))
        self.mom_abs = max(self.mom_abs, abs(mom))
        self.smom_abs = max(self.smom_abs, abs(smom))
        if w < self.w_min:
            self.w_min, self.t_w_min = w, t
        self.ws_min = min(self.ws_min, ws)
        self.mom_max = max(self.mom_max, mom)
        self.smom_max = max(self.smom_max, smom)

    def add_block(self, ks: np.ndarray, t: np.ndarray, w: np.ndarray, ws: np.ndarray,
                  mom: np.ndarray, smom: np.ndarray) -> None:
        """:meth:`add` for consecutive steps at once (the same numbers)."""
        self.end = int(ks[-1])
        if self.applied_end is not None:
            return
        self._added = True
        self.dyn_abs = max(self.dyn_abs, float(np.abs(w).max()))
        self.sta_abs = max(self.sta_abs, float(np.abs(ws).max()))
        self.mom_abs = max(self.mom_abs, float(np.abs(mom).max()))
        self.smom_abs = max(self.smom_abs, float(np.abs(smom).max()))
        i = int(np.argmin(w))
        if w[i] < self.w_min:
            self.w_min, self.t_w_min = float(w[i]), float(t[i])
        self.ws_min = min(self.ws_min, float(ws.min()))
        self.mom_max = max(self.mom_max, float(mom.max()))
        self.smom_max = max(self.smom_max, float(smom.max()))

    def add_force(self, f_min: float) -> None:
        """Take the smallest contact force (N) of steps just added (ignored once frozen)."""
        if self.applied_end is None:
            self.f_min = min(self.f_min, f_min)

    @property
    def impact_factor(self) -> float:
        """Deflection 1+IM over the window taken (NaN: no static deflection)."""
        return self.dyn_abs / self.sta_abs if self.sta_abs > 0.0 else float('nan')

    @property
    def impact_factor_moment(self) -> float:
        """Moment 1+IM over the window taken (NaN: no static moment)."""
        return self.mom_abs / self.smom_abs if self.smom_abs > 0.0 else float('nan')

    def exceeds(self, limit: float) -> bool:
        """Whether a complete event's 1+IM is above ``limit`` (an incomplete one never is)."""
        return self.complete and bool(self.impact_factor > limit)


class BlockSequence:
    """
    The steps of the ``/vbi/steps`` blocks taken so far, and the gaps between them.

    A block that starts later than expected opens a gap; the gap counts as missing (the
    monitor passes it) once a further block has continued after that block, or at the end of
    the run.  Until then a block that starts the gap fills it: a single stray block from a later
    step (a stale or foreign publisher) costs its own steps, not the run's.  A block beyond the
    run's last step ``last`` is refused.

    Parameters
    ----------
    last : int, optional
        Last step of the run (None: no bound).

    Attributes
    ----------
    next : int
        The step the next block should start with.
    gaps : dict
        First missing step -> first step after the gap, for gaps not yet passed.

    """

    def __init__(self, last: Optional[int] = None) -> None:
        self.next = 0
        self.last = last
        self.gaps: Dict[int, int] = {}
        self._opened: Dict[int, int] = {}     # gap start -> end of the block that opened it

    def take(self, k0: int, rows: int) -> Tuple[str, int]:
        """
        Say whether to take a block of ``rows`` steps from ``k0``.

        Returns
        -------
        verdict : str
            :data:`TAKE` (the next steps, or the first steps of a gap), :data:`GAP` (later
            steps: take it; the steps from the expected one up to ``k0`` are a gap) or
            :data:`LATE` (steps already taken, passed or beyond the run: refuse it).
        expected : int
            The step that was expected.

        """
        expected = self.next
        end = k0 + rows
        if self.last is not None and end - 1 > self.last:
            return LATE, expected
        if k0 < expected:
            after = self.gaps.get(k0)
            if after is None or end > after:
                return LATE, expected
            del self.gaps[k0]                 # (a block that fills a gap's start)
            opened = self._opened.pop(k0)
            if end < after:
                self.gaps[end] = after
                self._opened[end] = opened
            return TAKE, expected
        self.next = end
        if k0 == expected:
            return TAKE, expected
        self.gaps[expected] = k0
        self._opened[expected] = end
        return GAP, expected

    def passable(self, k: int, final: bool = False) -> Optional[int]:
        """
        Return the first step after the gap at ``k`` if it counts as missing (else None).

        ``final``: the run has ended (every gap left counts as missing).
        """
        after = self.gaps.get(k)
        if after is None or not (final or self.next > self._opened[k]):
            return None
        del self.gaps[k]
        del self._opened[k]
        return after


def gap_reason(first: int, after: int) -> str:
    """Reason text of a gap of steps ``first .. after - 1``."""
    n = after - first
    return f'{n} step{"s" if n != 1 else ""} missing ({first}..{after - 1})'
