"""
The coupled state of a run: its start, a state at one step, the snapshots kept along a run.

:class:`State` is what :func:`vbi_twin.core.drive.drive` starts from and ends in;
:func:`initial_state` the state at step 0 (structures at rest, bodies in static equilibrium on
the profile); :class:`Snapshots` the states kept at chosen steps of a run (the viewer, the
session writers and the what-if replay read them instead of stepping the model again).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import Model
from vbi_twin.core.vehicle_models import has_rigid_bodies
from vbi_twin.core.vehicles import rest_state


@dataclass(frozen=True)
class State:
    """
    The coupled state at the end of step :attr:`step` (time ``step * dt``).

    Attributes
    ----------
    step : int
        Steps taken (0 at the start of the run).
    u, v, a : ndarray (n_free,)
        Structural displacement (m, rad), velocity and acceleration of the free DOFs.
    z : ndarray (n_axles, 6)
        Body displacement from static equilibrium (m, up +), velocity and acceleration; then
        the wheel's (the surface under a wheel without a tyre).
    f : ndarray (n_axles,)
        Contact forces (N, compression +) of the step; the static loads at the start.  The
        block coupling holds them over the next block.
    surf : ndarray (n_axles, 4)
        Surface state ``(s, ds/dt, d2s/dt2, ds/dx)`` under each axle that the step was taken
        on (for the iterated scheme: at the converged structural state).  Only ``s`` is set
        in the state at step 0 (the road profile under the wheels) and in the final state
        of a run without snapshots (there, for a wheel on a tyre, the wheel's displacement:
        the first row of the ``wheel`` output of a run that goes on from it).

    """

    step: int
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    z: np.ndarray
    f: np.ndarray
    surf: np.ndarray


def initial_body_state(model: Model) -> np.ndarray:
    """Body and wheel states at t = 0: static equilibrium on the profile at the start."""
    return rest_state(model.fleet, model.profile)


def initial_state(model: Model, body_offset: Optional[np.ndarray] = None) -> State:
    """
    Return the state at step 0: structures at rest, bodies in static equilibrium on the profile.

    ``body_offset`` (m, up +, one per axle) is added to the bodies' equilibrium (e.g.
    suspension springs unloaded at t = 0), with the body acceleration ``-k_v offset / M_v``
    of a body released off its equilibrium.
    """
    n = model.structure.asm.n_free
    nax = model.fleet.n_axles
    z = initial_body_state(model)
    surf = np.zeros((nax, 4))
    surf[:, 0] = z[:, 0]
    if body_offset is not None:
        off = np.asarray(body_offset, dtype=float)
        veh = model.fleet.veh
        if has_rigid_bodies(veh):
            raise ConfigError('body_offset', off.tolist(), 'body offsets of sprung-mass axles '
                              'only (a rigid-body vehicle is released from its equilibrium)')
        z[:, 0] += off
        inter = (veh[:, 4] > 0) & (veh[:, 0] > 0)
        z[inter, 2] = -veh[inter, 2] * off[inter] / veh[inter, 0]
        wheel = inter & model.fleet.tyred & (veh[:, 1] > 0)   # the spring pushes the wheel
        z[wheel, 5] = veh[wheel, 2] * off[wheel] / veh[wheel, 1]
    return State(0, np.zeros(n), np.zeros(n), np.zeros(n), z,
                 np.array(model.fleet.static_loads, dtype=float), surf)


@dataclass(frozen=True)
class Snapshots:
    """
    The coupled state at chosen steps of a run: row ``i`` is the :class:`State` at ``steps[i]``.

    Attributes
    ----------
    steps : ndarray (m,) of int
        The steps, increasing: the run's first step, every multiple of the interval, the last.
    u, v, a : ndarray (m, n_free)
    z : ndarray (m, n_axles, 3)
    f : ndarray (m, n_axles)
    surf : ndarray (m, n_axles, 4)
        As the fields of :class:`State`.

    """

    steps: np.ndarray
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    z: np.ndarray
    f: np.ndarray
    surf: np.ndarray

    def state(self, i: int) -> State:
        """Return row ``i`` as a :class:`State` (copies)."""
        return State(int(self.steps[i]), self.u[i].copy(), self.v[i].copy(), self.a[i].copy(),
                     self.z[i].copy(), self.f[i].copy(), self.surf[i].copy())

    def rows(self, every: int) -> np.ndarray:
        """
        Rows of the steps that are multiples of ``every``, and of the last step.

        Raises
        ------
        ValueError
            If the snapshots do not hold all of them (taken at a coarser interval).

        """
        every = max(1, int(every))
        k0, k1 = int(self.steps[0]), int(self.steps[-1])
        want = [k for k in range(-(-k0 // every) * every, k1 + 1, every)]
        if not want or want[-1] != k1:
            want.append(k1)
        index = {int(k): i for i, k in enumerate(self.steps)}
        missing = [k for k in want if k not in index]
        if missing:
            raise ValueError(f'the run has no snapshot of step {missing[0]}: simulate it with '
                             f'a snapshot interval that divides {every}')
        return np.array([index[k] for k in want], dtype=np.int64)


class SnapshotKeeper:
    """The snapshots of a run, taken at the due steps (:func:`~vbi_twin.core.drive.drive`)."""

    def __init__(self, every: int, at: Sequence[int], last: int) -> None:
        self.every = int(every)
        self.at = frozenset(int(k) for k in at)
        self.last = int(last)
        self.rows: List[Tuple] = []

    def due(self, k: int) -> bool:
        """Whether the state after step ``k`` is kept."""
        return (self.every > 0 and k % self.every == 0) or k in self.at or k == self.last

    def take(self, k: int, u: np.ndarray, v: np.ndarray, a: np.ndarray, z: np.ndarray,
             f: np.ndarray, surf: np.ndarray) -> None:
        """Keep the state after step ``k`` (copies)."""
        self.rows.append((k, u.copy(), v.copy(), a.copy(), z.copy(), f.copy(), surf.copy()))

    def snapshots(self) -> Snapshots:
        """Return the kept states."""
        cols = list(zip(*self.rows))
        return Snapshots(np.array(cols[0], dtype=np.int64), *(np.array(c) for c in cols[1:]))
