"""
Which ``/vbi/steps`` blocks the monitor takes, and the gaps between them.

:class:`BlockSequence` keeps the step the next block should start with; a block that starts
later is taken, and the steps in between are a gap (counted, never waited for once a further
block confirms it); a block that starts earlier (a duplicate, or one overtaken) or beyond the
run is refused.
"""

from __future__ import annotations

from typing import Dict, Optional, Tuple

#: Verdicts of :meth:`BlockSequence.take`.
TAKE, GAP, LATE = 'take', 'gap', 'late'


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
