"""
The coupled loops that keep snapshots, for the linear structures and the tensionless slabs.

With snapshots (:class:`~vbi_twin.core.drive_state.SnapshotKeeper`) a run cannot be one call
of a compiled loop: the state at every due step is copied out.  :func:`kept_blocks` is the
staggered (one step per block) and block schemes, :func:`kept_iterated` the iterated scheme,
both in Python around the compiled steps; the structure's step (linear or with contact) is
passed in, so :func:`vbi_twin.core.drive.drive` and :func:`vbi_twin.core.tensionless.run_contact`
share them.  The numbers are the compiled loops' (same kernels, same order).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Tuple

import numpy as np

from vbi_twin.core import kernels
from vbi_twin.core.kernels.coupled_loops import _record
from vbi_twin.core.vehicles import tyred_axles, wheel_row

#: ``predict(xs, xds, x_prev, f_hold, surfs)``: the bridge's surfaces of a block into ``surfs``.
Predict = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
#: ``step(x, f, r)``: one structure step under the axles ``x`` (1, n) with forces ``f`` (1, n)
#: to row ``r`` of the outputs; False if the step failed.
StructureStep = Callable[[np.ndarray, np.ndarray, int], bool]


def kept_blocks(kin: np.ndarray, veh: np.ndarray, nm: np.ndarray, state: Tuple[np.ndarray, ...],
                block: int, f_hold: np.ndarray, k0: int, m: int, rec: tuple, outs: tuple,
                keep: Any, predict: Predict, step: StructureStep) -> Tuple[int, int]:
    """
    Run ``m`` steps from step ``k0`` in blocks of ``block`` steps, keeping the due states.

    Parameters
    ----------
    kin, veh, nm : ndarray
        The fleet's kinematics and vehicle rows, the Newmark constants (``nm[6]``: dt, s).
    state : (u, v, a, z)
        The structure's and the vehicles' state, advanced in place.
    block : int
        Steps per exchange (>= 1).
    k0, m : int
        The step of ``state`` and the steps to run.
    f_hold : ndarray (n_axles,)
        Contact forces (N) of step ``k0``; the last block's on return.
    rec : tuple
        The probes' ``(rec_n, rec_d, rec_w)``.
    outs : (x, f, z, s, rec)
        Output rows ``0 .. m`` (row 0 the start, filled by the caller).
    keep : SnapshotKeeper
        Takes the states of the due steps.
    predict, step : callable
        The structure's surface prediction of a block and its step (:data:`Predict`,
        :data:`StructureStep`).

    Returns
    -------
    (steps_done, exchanges) : (int, int)
        ``steps_done < m`` when a step failed or went non-finite (its row is the last).

    """
    u, v, a, z = state
    out_x, out_f, out_z, out_s, out_rec = outs
    nax, dt = veh.shape[0], float(nm[6])
    tyred = tyred_axles(veh)
    xs, xds, fs, zs = (np.zeros((block, nax)) for _ in range(4))
    surfs = np.zeros((block, nax, 4))
    xprev = np.zeros(nax)
    kernels.kinematics(kin, k0 * dt, xprev, np.zeros(nax))
    k, exchanges = 0, 0
    while k < m:
        mb = min(block, m - k)
        for j in range(mb):
            kernels.kinematics(kin, (k0 + k + j + 1) * dt, xs[j], xds[j])
        predict(xs[:mb], xds[:mb], xprev, f_hold, surfs[:mb])
        exchanges += 1
        for j in range(mb):
            kernels.vehicle_steps(veh, z, surfs[j:j + 1], nm, fs[j:j + 1], zs[j:j + 1])
            r = k + j + 1
            ok = step(xs[j:j + 1], fs[j:j + 1], r)
            out_x[r], out_f[r], out_z[r] = xs[j], fs[j], zs[j]
            out_s[r] = wheel_row(surfs[j], z, tyred)
            _record(*rec, u, out_rec[r])
            if not ok or not math.isfinite(u.sum() + fs[j].sum()):   # inf or nan anywhere
                return r, exchanges
            if keep.due(k0 + r):
                keep.take(k0 + r, u, v, a, z, fs[j], surfs[j])
        xprev[:] = xs[mb - 1]
        f_hold[:] = fs[mb - 1]
        k += mb
    return m, exchanges


def kept_iterated(road: tuple, kin: np.ndarray, dt: float, state: Tuple[np.ndarray, ...],
                  k0: int, m: int, outs: tuple, keep: Any,
                  step: Callable[[int], int]) -> Tuple[int, int]:
    """
    Run the iterated scheme one compiled step at a time, keeping the due states.

    ``road``: the surface kernel's ``(geo, edofs, prof, amp, wn, ph, kinks)``; ``step(r)``
    takes the compiled step to row ``r`` of ``outs`` and returns its iterations.  Returns
    ``(steps_done, iterations)`` (``steps_done < m``: a step went non-finite).
    """
    u, v, a, z = state
    nax = kin.shape[0]
    surf, xdot, xprev = np.zeros((nax, 4)), np.zeros(nax), np.zeros(nax)
    buf = (np.zeros(kernels.MAXW, dtype=np.int64), np.zeros(kernels.MAXW), np.zeros(4),
           np.zeros(4))
    total = 0
    for r in range(1, m + 1):
        total += step(r)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(outs[1][r]))):
            return r, total
        if keep.due(k0 + r):
            kernels.kinematics(kin, (k0 + r) * dt, xprev, xdot)
            xprev[:] = outs[0][r - 1]
            kernels.surface(*road, u, v, a, outs[0][r], xdot, xprev, dt, surf, *buf)
            keep.take(k0 + r, u, v, a, z, outs[1][r], surf)
    return m, total
