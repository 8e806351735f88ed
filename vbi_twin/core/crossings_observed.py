"""
Crossings seen step by step from the axles on the deck, with the faults that cut them short.

The window rule of :mod:`vbi_twin.core.crossings` for a reader that only has the response and
the axle positions, block by block (the monitor node): a crossing opens at the first step with
an axle on the deck and ends at the first step without one at least ``free_vibration`` (within
half a step) after the last step with one; the steps in between belong to it, so crossings
that overlap merge.

A fault while a crossing is open (:meth:`ObservedCrossings.fault`: a truck dropped; a gap of
missing steps, :meth:`ObservedCrossings.gap`) *freezes* it at the first step the fault touches:
its 1+IM and extremes are those of the steps before, over which every one of its vehicles'
forces was applied (``applied_end_s``), it is incomplete, and the steps up to its end count
for nothing else.  A fault with no crossing open marks the next crossing incomplete.
"""

from __future__ import annotations

import math
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from vbi_twin.core.crossings import CrossingResult, Extremes


class OpenCrossing(Extremes):
    """
    A crossing being observed.

    Attributes
    ----------
    start, end, last_on : int
        First step, last step seen, last step with an axle on the deck.
    seen : dict
        ``(vehicle, step)`` -> None: a vehicle on the deck at that step (first and last ones).
    reasons : list of str
        Why it is incomplete (empty: complete).
    applied_end : int or None
        Last step in the values once frozen (None: not frozen).

    """

    def __init__(self, k: int) -> None:
        super().__init__()
        self.start = self.last_on = k
        self.end = k - 1
        self.seen: Dict[Tuple[int, int], None] = {}
        self.reasons: List[str] = []
        self.applied_end: Optional[int] = None

    @property
    def frozen(self) -> bool:
        """Whether a fault stopped the values (the steps no longer count)."""
        return self.applied_end is not None

    def mark(self, reason: str) -> None:
        """Mark the crossing incomplete without freezing it."""
        if reason not in self.reasons:
            self.reasons.append(reason)

    def freeze(self, k: int, reason: str) -> None:
        """Mark it incomplete by a fault at step ``k``: keep the steps before ``k``."""
        self.mark(reason)
        if self.applied_end is None:
            self.applied_end = min(self.end, k - 1) if self.steps else k - 1

    @property
    def window_end(self) -> int:
        """Last step whose values are taken."""
        return self.end if self.applied_end is None else self.applied_end


class ObservedCrossings:
    """
    Crossings of the deck observed block by block (window rule in the module docstring).

    Parameters
    ----------
    dt : float
        Time step (s).
    free_vibration : float
        Time (s) after the last axle on the deck that still belongs to the crossing.
    limit : float
        1+IM above which a complete crossing is flagged.
    vehicle_of : ndarray of int
        Vehicle (group) of each axle.
    name : callable
        ``name(vehicle, step)`` -> the vehicle's name at that step.
    every : int
        Steps between running 1+IM values (those with ``k % every == 0``).

    Attributes
    ----------
    crossing : OpenCrossing or None
        The crossing open now.
    count : int
        Crossings ended so far.

    """

    def __init__(self, dt: float, free_vibration: float, limit: float, vehicle_of: np.ndarray,
                 name: Callable[[int, int], str], every: int = 1) -> None:
        self.dt, self.fv, self.limit, self.every = dt, free_vibration, float(limit), every
        self.vehicle_of = np.asarray(vehicle_of)
        self.axles_of = [np.flatnonzero(self.vehicle_of == v)
                         for v in range(int(self.vehicle_of.max(initial=-1)) + 1)]
        self.name = name
        self.crossing: Optional[OpenCrossing] = None
        self.count = 0
        self._pending: List[str] = []
        self._resume_k = -1

    @property
    def frozen(self) -> bool:
        """Tell whether a fault stopped the open crossing: its steps count for nothing."""
        return self.crossing is not None and self.crossing.frozen

    def fault(self, k: int, reasons: List[str]) -> None:
        """Take a fault at step ``k``: the open crossing stops there, or the next is marked."""
        if self.crossing is not None:
            for reason in reasons:
                self.crossing.freeze(k, reason)
        else:
            self._pending += reasons

    def gap(self, k: int, after: int) -> None:
        """Take missing steps ``k .. after - 1`` (a crossing starting at ``after`` is marked)."""
        if self.crossing is not None:
            self.crossing.freeze(k, gap_reason(k, after))
        self._resume_k = after

    def feed(self, kk: np.ndarray, w: np.ndarray, ws: np.ndarray, m: np.ndarray,
             ms: np.ndarray, inside: np.ndarray, fmin: np.ndarray, fmax: np.ndarray
             ) -> Tuple[np.ndarray, List[Tuple[int, float]], List[CrossingResult]]:
        """
        Take consecutive steps ``kk``.

        Parameters
        ----------
        kk : ndarray of int (n,)
            The steps.
        w, ws, m, ms : ndarray (n,)
            Dynamic and quasi-static midspan deflection (m) and moment (N m).
        inside : ndarray of bool (n, n_axles)
            Axles on the deck.
        fmin, fmax : ndarray (n,)
            Smallest and largest contact force (N) of each step (+-inf: none).

        Returns
        -------
        counted : ndarray of bool (n,)
            Steps that count for the run (False: inside a frozen crossing).
        running : list of (int, float)
            Running 1+IM of the open crossing at the steps with ``k % every == 0``.
        done : list of CrossingResult
            The crossings that ended.

        """
        n = len(kk)
        t = kk * self.dt
        on = inside.any(axis=1)
        counted = np.ones(n, dtype=bool)
        running: List[Tuple[int, float]] = []
        done: List[CrossingResult] = []
        i = 0
        while i < n:
            c = self.crossing
            if c is None:
                nz = np.flatnonzero(on[i:])
                if not len(nz):
                    break
                i += int(nz[0])
                c = self._open(int(kk[i]))
            seg = kk[i:]
            last_on = np.maximum.accumulate(np.where(on[i:], seg, c.last_on))
            ends = np.flatnonzero(~on[i:] & ((seg - last_on) * self.dt
                                             >= self.fv - 0.5 * self.dt))
            stop = i + int(ends[0]) + 1 if len(ends) else n
            sl = slice(i, stop)
            c.last_on = int(last_on[stop - 1 - i])
            for v in set(self.vehicle_of[np.flatnonzero(inside[sl].any(axis=0))].tolist()):
                rows = np.flatnonzero(inside[sl][:, self.axles_of[v]].any(axis=1))
                c.seen[(v, int(kk[i + rows[0]]))] = None
                c.seen[(v, int(kk[i + rows[-1]]))] = None
            pub = np.flatnonzero(kk[sl] % self.every == 0)
            if c.frozen:
                counted[sl] = False
                running += [(int(kk[i + r]), c.impact_factor) for r in pub]
            else:
                if len(pub):
                    dyn = np.maximum(c.w_abs, np.maximum.accumulate(np.abs(w[sl])))
                    sta = np.maximum(c.ws_abs, np.maximum.accumulate(np.abs(ws[sl])))
                    running += [(int(kk[i + r]), float(dyn[r] / sta[r]) if sta[r] > 0.0
                                 else math.nan) for r in pub]
                c.update(t[sl], w[sl], ws[sl], m[sl], ms[sl], fmin[sl], fmax[sl])
            c.end = int(kk[stop - 1])
            if len(ends):
                done.append(self._close())
            i = stop
        return counted, running, done

    def end(self) -> Optional[CrossingResult]:
        """End the run: return the open crossing, incomplete if its window was cut short."""
        c = self.crossing
        if c is None:
            return None
        if (c.end - c.last_on) * self.dt < self.fv - 0.5 * self.dt:
            c.mark('the run ended during the crossing')
        return self._close()

    def _open(self, k: int) -> OpenCrossing:
        c = self.crossing = OpenCrossing(k)
        for reason in self._pending:
            c.mark(reason)
        self._pending = []
        if k == self._resume_k:
            c.mark('started in missing steps')
        return c

    def _close(self) -> CrossingResult:
        c, self.crossing = self.crossing, None
        assert c is not None
        names: Dict[str, None] = {}
        for v, k in sorted(c.seen, key=lambda vk: vk[1]):
            names[self.name(v, k)] = None
        dt = self.dt
        res = c.result(self.count, self.limit,
                       (c.start * dt, c.end * dt, c.start * dt, c.last_on * dt),
                       tuple(names), tuple(c.reasons), applied_end=c.window_end * dt)
        self.count += 1
        return res


def gap_reason(first: int, after: int) -> str:
    """Reason text of a gap of steps ``first .. after - 1``."""
    n = after - first
    return f'{n} step{"s" if n != 1 else ""} missing ({first}..{after - 1})'
