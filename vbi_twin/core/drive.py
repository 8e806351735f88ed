"""
The coupled time-step loop of one process: a model run from a state, with snapshots.

:func:`drive` is the one driver :func:`vbi_twin.core.simulate.simulate` is built on.  It runs
the model from a :class:`~vbi_twin.core.drive_state.State` (step 0 at rest,
:func:`~vbi_twin.core.drive_state.initial_state`, or any recorded state) to its last step with
the scheme of ``solver.coupling`` and returns the per-step outputs; with ``snapshot_every`` or
``snapshot_at`` it also keeps the whole coupled state
(:class:`~vbi_twin.core.drive_state.Snapshots`) at every ``snapshot_every``-th step or at the
chosen steps, so that the viewer and the session writers
read deflected shapes, velocities and body states from the run instead of stepping the model
again.

Without snapshots the run is one call of the compiled loop (:func:`kernels.run_steps` or
:func:`kernels.run_block_steps`).  With snapshots, the staggered and block schemes take their
blocks with the kernels the bridge and truck nodes call (:func:`kernels.predict_surfaces`,
:func:`kernels.vehicle_steps`, :func:`kernels.structure_steps`; the staggered scheme is the
block scheme with ``K = 1``), one step at a time within a block, which gives the numbers of
the compiled loop; the iterated scheme runs the compiled loop one step at a time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core import kernels, tensionless
from vbi_twin.core.config import SolverConfig
from vbi_twin.core.drive_kept import kept_blocks, kept_iterated
from vbi_twin.core.drive_state import (  # noqa: F401 - initial_state: a drive's start
    initial_state, SnapshotKeeper, Snapshots, State)
from vbi_twin.core.kernels.coupled_loops import _record
from vbi_twin.core.model import Model, StructuralModel
from vbi_twin.core.profiles import ProfileArrays
from vbi_twin.core.vehicles import Fleet


@dataclass(frozen=True)
class Run:
    """
    Outputs of :func:`drive`; row 0 is the initial state, row ``i`` the step ``k0 + i``.

    Attributes
    ----------
    x, f, body, wheel : ndarray (m + 1, n_axles)
        Axle positions (m), contact forces (N), body and wheel displacements (m).
    rec : ndarray (m + 1, n_probes)
        The probes' responses.
    done : int
        Steps taken; fewer than ``m`` when the state became non-finite.
    iterations : int
        Coupling exchanges.
    snapshots : Snapshots or None
        With ``snapshot_every``.
    final : State
        The state after the last step taken.
    contact : ContactRun or None
        Contact of the tensionless slabs (:mod:`vbi_twin.core.tensionless`), if any.

    """

    x: np.ndarray
    f: np.ndarray
    body: np.ndarray
    wheel: np.ndarray
    rec: np.ndarray
    done: int
    iterations: int
    snapshots: Optional[Snapshots]
    final: State
    contact: Optional[Any] = None


def block_steps(solver: SolverConfig) -> int:
    """Return the steps per exchange: ``solver.block_steps`` for the block coupling, else 1."""
    return int(solver.block_steps) if solver.coupling == 'block' else 1


def kernel_args(structure: StructuralModel, profile: ProfileArrays, fleet: Fleet,
                state: Tuple[np.ndarray, ...]) -> tuple:
    """
    Return the leading arguments of the coupled kernels, in their order.

    Mesh and profile arrays, the structure's banded matrices and Newmark constants, the
    fleet's axle arrays, then ``state = (u, v, a, z)`` (updated in place by the kernels).
    """
    sm, pa, asm = structure, profile, structure.asm
    return (asm.geo, asm.edofs, pa.prof, pa.amp, pa.wn, pa.ph, pa.kinks, sm.m_kernel,
            sm.c_kernel, sm.k_eff_kernel, sm.nm, np.ascontiguousarray(fleet.veh),
            np.ascontiguousarray(fleet.kin)) + tuple(state)


def run_coupled(structure: StructuralModel, profile: ProfileArrays, solver: SolverConfig,
                fleet: Fleet, state: Tuple[np.ndarray, ...], f_hold: np.ndarray, k0: int,
                n: int, operators: Tuple[np.ndarray, ...],
                outs: Tuple[np.ndarray, ...]) -> Tuple[int, int]:
    """
    Run ``n`` coupled steps in place with the compiled loop of ``solver.coupling``.

    Parameters
    ----------
    structure, profile : StructuralModel, ProfileArrays
        The structures and the road profile.
    solver : SolverConfig
        Coupling scheme, block length, iteration tolerance and limit.
    fleet : Fleet
        The axles (``veh``, ``kin``).
    state : (u, v, a, z)
        Structural state (free DOFs) and body states (n_axles, 3) at step ``k0``, updated.
    f_hold : ndarray (n_axles,)
        Contact forces (N) at step ``k0`` (held by the first block of the block coupling),
        updated to those of the last step run.
    k0, n : int
        Global index of the first step's start, and the number of steps.
    operators : (rec_n, rec_d, rec_w)
        Recorded responses (:func:`vbi_twin.core.kernels.record_operators`).
    outs : (out_x, out_f, out_z, out_s, out_rec)
        Output arrays of :func:`vbi_twin.core.kernels.run_steps`, ``n`` rows.

    Returns
    -------
    (steps_done, exchanges) : tuple of int
        ``steps_done < n`` when the state became non-finite; ``exchanges`` counts coupling
        iterations (staggered, iterated) or blocks (block).

    """
    common = kernel_args(structure, profile, fleet, state)
    if solver.coupling == 'block':
        done, exchanges = kernels.run_block_steps(*common, f_hold, k0, n, solver.block_steps,
                                                  *operators, *outs)
    else:
        done, exchanges = kernels.run_steps(*common, k0, n, solver.coupling == 'iterated',
                                            solver.tolerance, solver.max_iterations,
                                            *operators, *outs)
        if done:
            f_hold[:] = outs[1][done - 1]
    return int(done), int(exchanges)


def drive(model: Model, solver: SolverConfig, state: State, probes: np.ndarray,
          snapshot_every: int = 0, snapshot_at: Sequence[int] = (),
          steps: Optional[int] = None) -> Run:
    """
    Run ``model`` from ``state`` with ``solver``'s coupling scheme.

    Parameters
    ----------
    model : Model
        The built model; it is not changed.
    solver : SolverConfig
        ``coupling`` (staggered, block with ``block_steps``, iterated with ``tolerance``
        and ``max_iterations``).  Its ``dt`` is the model's.
    state : State
        The state to start from (not changed); blocks of the block coupling start there.
    probes : ndarray (n_probes, 3)
        ``(x, side, order)`` of the recorded responses (:func:`kernels.record_operators`).
    snapshot_every : int
        Keep the state at every step that is a multiple of it (and at the first and last
        step); 0 keeps none.
    snapshot_at : sequence of int
        Keep the state at these steps too (and at the first and last step).
    steps : int, optional
        Steps to take (default: to the model's last step, ``model.n_steps``); a run can go on
        from :attr:`Run.final`.

    """
    sm, asm, pa, fleet = model.structure, model.structure.asm, model.profile, model.fleet
    k0, n = int(state.step), int(model.n_steps)
    if not 0 <= k0 <= n:
        raise ValueError(f'the initial state is at step {k0}, outside the run (0..{n})')
    m = n - k0 if steps is None else int(steps)
    if not 0 <= m <= n - k0:
        raise ValueError(f'{m} steps from step {k0} leave the run (0..{n})')
    nax = fleet.n_axles
    u, v, a, z = (np.array(s, dtype=float) for s in (state.u, state.v, state.a, state.z))
    f_hold = np.array(state.f, dtype=float)
    rec_n, rec_d, rec_w = kernels.record_operators(asm.geo, asm.edofs, probes)
    out_x, out_f, out_z, out_s = (np.zeros((m + 1, nax)) for _ in range(4))
    out_rec = np.zeros((m + 1, probes.shape[0]))
    xdot = np.zeros(nax)
    kernels.kinematics(fleet.kin, k0 * solver.dt, out_x[0], xdot)
    out_f[0], out_z[0], out_s[0] = f_hold, z[:, 0], state.surf[:, 0]
    _record(rec_n, rec_d, rec_w, u, out_rec[0])
    common = kernel_args(sm, pa, fleet, (u, v, a, z))
    rec = (rec_n, rec_d, rec_w)
    keep = None
    if snapshot_every > 0 or len(snapshot_at):
        keep = SnapshotKeeper(snapshot_every, snapshot_at, k0 + m)
        keep.take(k0, u, v, a, z, f_hold, state.surf)
    outs = (out_x, out_f, out_z, out_s, out_rec)
    contact = None
    if tensionless.contact_model_of(model) is not None:
        hold = f_hold.copy() if keep is None else f_hold
        done, iters, contact = tensionless.run_contact(model, solver, (u, v, a, z), hold, k0, m,
                                                       rec, outs, keep)
    elif keep is None:
        done, iters = run_coupled(sm, pa, solver, fleet, (u, v, a, z), f_hold.copy(), k0, m,
                                  rec, tuple(o[1:] for o in outs))
    elif solver.coupling == 'iterated':
        done, iters = _iterated_steps(common, solver, k0, m, rec, outs, keep)
    else:
        done, iters = _block_steps(common, block_steps(solver), f_hold, k0, m, rec, outs, keep)
    snaps = keep.snapshots() if keep is not None else None
    if snaps is not None and snaps.steps[-1] == k0 + done:
        surf = snaps.surf[-1]
    else:
        surf = np.zeros((nax, 4))
        surf[:, 0] = out_s[done]
    final = State(k0 + done, u, v, a, z, out_f[done].copy(), surf.copy())
    return Run(out_x, out_f, out_z, out_s, out_rec, done, iters, snaps, final, contact)


def _block_steps(common: tuple, block: int, f_hold: np.ndarray, k0: int, m: int, rec: tuple,
                 outs: tuple, keep: SnapshotKeeper) -> Tuple[int, int]:
    """Run blocks of ``block`` steps with the nodes' kernels, keeping the due states."""
    geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, veh, kin, u, v, a, z = common
    us, vs = np.zeros((1, u.shape[0])), np.zeros((1, u.shape[0]))

    def predict(xs, xds, xprev, f_hold, surfs):
        kernels.predict_surfaces(geo, edofs, prof, amp, wn, ph, kinks, mt, ct, ut, nm, u, v, a,
                                 xs, xds, xprev, f_hold, surfs)

    def step(x1, f1, r):
        kernels.structure_steps(geo, edofs, prof[4], mt, ct, ut, nm, u, v, a, x1, f1, us, vs)
        return True

    return kept_blocks(kin, veh, nm, (u, v, a, z), block, f_hold, k0, m, rec, outs, keep,
                       predict, step)


def _iterated_steps(common: tuple, solver: SolverConfig, k0: int, m: int, rec: tuple,
                    outs: tuple, keep: SnapshotKeeper) -> Tuple[int, int]:
    """Run the iterated scheme one compiled step at a time, keeping the due states."""
    nm, kin, u, v, a, z = common[10], *common[12:]

    def step(r):
        return kernels.run_steps(*common, k0 + r - 1, 1, True, solver.tolerance,
                                 solver.max_iterations, *rec, *(o[r:r + 1] for o in outs))[1]

    return kept_iterated(common[:7], kin, float(nm[6]), (u, v, a, z), k0, m, outs, keep, step)
