"""
Engines of a traffic stream: advance the structures and the vehicles present over a segment.

A segment is a run of steps over a fixed axle set (a
:class:`~vbi_twin.core.vehicle_schedule.DynamicFleet` between two changes) from the global
step index of the :class:`~vbi_twin.core.stepper.BridgeStepper`.  Two engines give the same
numbers to round-off:

- :class:`CompiledEngine` runs the segment in one compiled loop, :func:`run_coupled`:
  :func:`vbi_twin.core.kernels.run_steps` for the staggered and iterated couplings,
  :func:`~vbi_twin.core.kernels.run_block_steps` for the block coupling (the loops of
  :func:`~vbi_twin.core.simulate.simulate`);
- :class:`StepEngine` makes the calls the ROS nodes make, one exchange per Python call: per
  block of ``K`` steps the structure predicts the surfaces with the held contact forces
  (:meth:`~vbi_twin.core.stepper.BridgeStepper.predict_surfaces`), the vehicles take the ``K``
  steps on them (:meth:`~vbi_twin.core.stepper.FleetStepper.step_block`), then the structure
  takes the ``K`` steps with the vehicles' forces
  (:meth:`~vbi_twin.core.stepper.BridgeStepper.step_block`).  ``K = 1`` is the staggered
  scheme (``K = solver.block_steps`` for the block coupling); it does not iterate.

Held forces
-----------
The block coupling predicts the surfaces of a block with the contact forces of the step before
it held.  Those are :attr:`DynamicFleet.forces` (an arriving vehicle: its static loads, the
force of a vehicle standing in static equilibrium), updated by both engines to the forces of
the segment's last step.  A segment that starts on a block boundary (``k % K == 0``) and ends
on one (or at the end of the run) thus runs the blocks of one uninterrupted
:func:`~vbi_twin.core.kernels.run_block_steps` from step 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vbi_twin.core import kernels
from vbi_twin.core.config import SolverConfig
from vbi_twin.core.errors import DivergenceError
from vbi_twin.core.model import Model
from vbi_twin.core.stepper import BridgeStepper
from vbi_twin.core.drive import block_steps, run_coupled
from vbi_twin.core.vehicle_schedule import DynamicFleet

#: The engines, by name.
ENGINES = ('compiled', 'step')


@dataclass(frozen=True)
class Segment:
    """
    What a segment of ``n`` steps produced (steps ``k0 + 1 .. k0 + n``).

    Attributes
    ----------
    x, f : ndarray (n, n_axles)
        Axle positions (m) and contact forces (N, compression +).
    w, m : ndarray (n,)
        Deck midspan displacement (m, up +) and moment ``EI w''`` (N m, sagging +).
    exchanges : int
        Coupling exchanges done.

    """

    x: np.ndarray
    f: np.ndarray
    w: np.ndarray
    m: np.ndarray
    exchanges: int


class _Engine:
    """Recording of the deck midspan responses, common to both engines."""

    def __init__(self, model: Model, solver: SolverConfig) -> None:
        self.model = model
        self.solver = solver
        self.block = block_steps(solver)
        asm = model.structure.asm
        xm = model.deck_mid
        probes = np.array([(xm, 1, 0), (xm, -1, 2), (xm, 1, 2)], dtype=float)
        # deflection (row 0), curvature left and right of the midspan (rows 1, 2)
        self.operators = kernels.record_operators(asm.geo, asm.edofs, probes)

    def _segment(self, x: np.ndarray, f: np.ndarray, rec: np.ndarray,
                 exchanges: int) -> Segment:
        m = 0.5 * self.model.deck_ei * (rec[:, 1] + rec[:, 2])
        return Segment(x, f, rec[:, 0].copy(), m, exchanges)

    def advance(self, bridge: BridgeStepper, fleet: DynamicFleet, n: int) -> Segment:
        """
        Advance ``bridge`` and ``fleet`` ``n`` steps in place.

        Raises
        ------
        DivergenceError
            When the state becomes non-finite (the segment is lost).

        """
        raise NotImplementedError


class CompiledEngine(_Engine):
    """A segment in one compiled loop (:func:`run_coupled`)."""

    def advance(self, bridge: BridgeStepper, fleet: DynamicFleet, n: int) -> Segment:
        """Advance ``bridge`` and ``fleet`` ``n`` steps in place (see :class:`_Engine`)."""
        fl = fleet.fleet
        k0 = bridge.step_index
        nax = fl.n_axles
        out_x, out_f = np.zeros((n, nax)), np.zeros((n, nax))
        rec = np.zeros((n, 3))
        done, exchanges = run_coupled(
            self.model.structure, self.model.profile, self.solver, fl,
            (bridge.u, bridge.v, bridge.a, fleet.stepper.z), fleet.forces, k0, n,
            self.operators, (out_x, out_f, np.zeros((n, nax)), np.zeros((n, nax)), rec))
        if done < n:
            raise DivergenceError('the state became non-finite at t = '
                                  f'{(k0 + done) * bridge.dt:.4f} s')
        bridge.step_index += n
        return self._segment(out_x, out_f, rec, exchanges)


class StepEngine(_Engine):
    """A segment block by block through the steppers (the calls of the ROS nodes)."""

    def __init__(self, model: Model, solver: SolverConfig) -> None:
        super().__init__(model, solver)
        rec_n, rec_d, rec_w = self.operators
        self._rows = np.zeros((len(rec_n), model.structure.asm.n_free))
        for p, count in enumerate(rec_n):
            np.add.at(self._rows[p], rec_d[p, :count], rec_w[p, :count])

    def advance(self, bridge: BridgeStepper, fleet: DynamicFleet, n: int) -> Segment:
        """Advance ``bridge`` and ``fleet`` ``n`` steps in place (see :class:`_Engine`)."""
        kin = fleet.fleet.kin
        nax = fleet.fleet.n_axles
        k0 = bridge.step_index
        dt = bridge.dt
        xs, xds = np.zeros((n, nax)), np.zeros((n, nax))
        for i in range(n):
            kernels.kinematics(kin, (k0 + i + 1) * dt, xs[i], xds[i])
        f = np.zeros((n, nax))
        rec = np.zeros((n, self._rows.shape[0]))
        xprev, _ = fleet.stepper.kinematics(k0 * dt)
        blocks = 0
        for s in range(0, n, self.block):
            e = min(s + self.block, n)
            surfs = bridge.predict_surfaces(xs[s:e], xds[s:e], xprev, fleet.forces)
            f[s:e] = fleet.stepper.step_block(surfs)
            rec[s:e] = bridge.step_block(xs[s:e], f[s:e])[0] @ self._rows.T
            fleet.forces[:] = f[e - 1]
            xprev = xs[e - 1]
            blocks += 1
        bad = ~np.isfinite(rec[:, 0])
        if bad.any():
            k_bad = k0 + 1 + int(np.argmax(bad))
            raise DivergenceError(f'the state became non-finite at t = {k_bad * dt:.4f} s')
        return self._segment(xs, f, rec, blocks)


def make_engine(name: str, model: Model, solver: SolverConfig) -> _Engine:
    """Return the engine ``name`` (one of :data:`ENGINES`) for ``model`` and ``solver``."""
    return {'compiled': CompiledEngine, 'step': StepEngine}[name](model, solver)
