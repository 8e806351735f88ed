"""
Many crossings at once: ``simulate_batch(configs) -> [Result]``.

Configurations whose structural models are the same (deck, slabs, soil, supports, damping,
time step: the banded matrices, the factor and the Newmark constants, byte for byte) and
that use the same coupling (staggered, or block with the same ``solver.block_steps``) form
a group that advances together in one compiled loop (:func:`kernels.batched.run_batch`):
one banded multi-right-hand-side solve per step for the whole group, each scenario with its
own fleet (speeds, loads, axle counts), profile and run length.  Each result equals the one
:func:`~vbi_twin.core.simulate.simulate` gives for its configuration bit for bit (the
same operations in the same order; tested).  A group runs its scenarios longest first;
:func:`simulate_batch` runs a group smaller than :data:`MIN_BATCH` one by one, as single
runs: below that size a batch costs more per scenario-step than the single run.

Not batched, and run one by one with :func:`simulate` instead (logged, and refused with
``fallback=False``): the iterated coupling and tensionless slabs (both need per-scenario
iterations or refactorizations).
"""

from __future__ import annotations

import hashlib
import logging
import math
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core import kernels, tensionless
from vbi_twin.core.config import VbiConfig
from vbi_twin.core.drive import block_steps, initial_state, Run, State
from vbi_twin.core.errors import ConfigError, DivergenceError
from vbi_twin.core.kernels.batched import run_batch
from vbi_twin.core.kernels.coupled_loops import _record
from vbi_twin.core.model import build_model, Model
from vbi_twin.core.simulate import Result, result_of_run, run_probes, simulate

_LOG = logging.getLogger(__name__)

__all__ = ['MIN_BATCH', 'batch_key', 'batch_pays', 'not_batched', 'run_probes',
           'simulate_batch', 'simulate_group']

#: The smallest group, by coupling, that steps faster batched than one by one.  Measured on the
#: case study (``vbi-twin bench --batch B``, 2026-12-18, quiet 2-core machine): block coupling
#: B = 7 costs 1.05 x and B = 8 0.88 x the single run per scenario-step; staggered B = 3
#: 1.04 x, B = 5 0.84 x.  A smaller structure gains earlier (the Yang et al. 2004 beam: block
#: B = 4 0.99 x, staggered B = 2 1.08 x), so these are on the safe side for it.
MIN_BATCH = {'block': 8, 'staggered': 4}


def not_batched(model: Model) -> Optional[str]:
    """Return why ``model`` cannot join a batch (one line), or None if it can."""
    if model.config.solver.coupling == 'iterated':
        return 'solver.coupling: iterated (per-scenario iterations)'
    if tensionless.contact_model_of(model) is not None:
        return 'tensionless slabs (per-scenario contact and refactorizations)'
    return None


def batch_pays(models: Sequence[Model], min_batch: Optional[int] = None) -> bool:
    """
    Whether the models of one group step faster batched than one by one.

    ``min_batch`` is the smallest group to batch (default :data:`MIN_BATCH` of the group's
    coupling); a group of one is never batched.
    """
    if not models:
        return False
    if min_batch is None:
        min_batch = MIN_BATCH.get(models[0].config.solver.coupling, 2)
    return len(models) >= max(int(min_batch), 2)


def batch_key(model: Model) -> str:
    """
    Return the key of ``model``'s group: equal for models that can advance together.

    A digest of the structure's kernel arrays (mesh, ``M``, ``C``, the factor, the Newmark
    constants), the recorded probes and the steps per exchange.
    """
    sm, asm = model.structure, model.structure.asm
    h = hashlib.sha256()
    for arr in (asm.geo, asm.edofs, sm.m_kernel, sm.c_kernel, sm.k_eff_kernel, sm.nm,
                run_probes(model), np.array([block_steps(model.config.solver)])):
        arr = np.ascontiguousarray(arr)
        h.update(str((arr.dtype.str, arr.shape)).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def _padded(arrays: Sequence[np.ndarray]) -> Tuple[np.ndarray, np.ndarray]:
    """
    Stack arrays zero-padded to the largest shape; and their lengths along the first axis.

    Trailing axes differ only for the fleets' ``veh`` arrays, which rigid-body vehicles widen:
    zero columns are what a sprung-mass axle holds there.
    """
    lens = np.array([a.shape[0] for a in arrays], dtype=np.int64)
    tail = tuple(int(n) for n in np.max([a.shape[1:] for a in arrays], axis=0))
    out = np.zeros((len(arrays), max(1, int(lens.max()))) + tail)
    for b, a in enumerate(arrays):
        out[(b,) + tuple(slice(0, n) for n in a.shape)] = a
    return out, lens


def simulate_group(models: Sequence[Model]) -> List[Result]:
    """
    Run models of one group (equal :func:`batch_key`) together from rest.

    Raises
    ------
    ValueError
        If the models are not of one group, or one cannot be batched (:func:`not_batched`).
    DivergenceError
        If a scenario's state becomes non-finite (naming its position in ``models``).

    """
    keys = {batch_key(m) for m in models}
    if len(keys) != 1:
        raise ValueError(f'the models are of {len(keys)} structural groups, not one')
    for i, m in enumerate(models):
        why = not_batched(m)
        if why:
            raise ValueError(f'model {i} cannot be batched: {why}')
    order = sorted(range(len(models)), key=lambda i: -models[i].n_steps)   # longest first
    results: List[Optional[Result]] = [None] * len(models)
    for i, res in zip(order, _run_group([models[i] for i in order], order)):
        results[i] = res
    return [r for r in results if r is not None]


def _run_group(models: Sequence[Model], positions: Sequence[int]) -> List[Result]:
    """:func:`simulate_group` of models ordered by decreasing ``n_steps`` (at ``positions``)."""
    first = models[0]
    sm, asm = first.structure, first.structure.asm
    nb, n_free = len(models), asm.n_free
    probes = run_probes(first)
    rec_n, rec_d, rec_w = kernels.record_operators(asm.geo, asm.edofs, probes)
    states = [initial_state(m) for m in models]
    prof, n_prof = _padded([m.profile.prof for m in models])
    amp, n_harm = _padded([m.profile.amp for m in models])
    wn, _ = _padded([m.profile.wn for m in models])
    ph, _ = _padded([m.profile.ph for m in models])
    kinks, n_kinks = _padded([m.profile.kinks for m in models])
    veh, n_axles = _padded([m.fleet.veh for m in models])
    kin, _ = _padded([m.fleet.kin for m in models])
    z, _ = _padded([s.z for s in states])
    f_hold, _ = _padded([s.f for s in states])
    n_steps = np.array([m.n_steps for m in models], dtype=np.int64)
    rows, nmax = int(n_steps.max()) + 1, veh.shape[1]
    out_x, out_f, out_z, out_s = (np.zeros((nb, rows, nmax)) for _ in range(4))
    out_rec = np.zeros((nb, rows, probes.shape[0]))
    u, v, a = (np.zeros((n_free, nb)) for _ in range(3))
    for b, (m, s) in enumerate(zip(models, states)):
        na = int(n_axles[b])
        kernels.kinematics(np.ascontiguousarray(m.fleet.kin), 0.0, out_x[b, 0, :na],
                           np.zeros(na))
        out_f[b, 0, :na], out_z[b, 0, :na], out_s[b, 0, :na] = s.f, s.z[:, 0], s.surf[:, 0]
        _record(rec_n, rec_d, rec_w, s.u, out_rec[b, 0])
    done = np.zeros(nb, dtype=np.int64)
    block = block_steps(first.config.solver)
    t0 = time.perf_counter()
    run_batch(asm.geo, asm.edofs, sm.m_kernel, sm.c_kernel, sm.k_eff_kernel, sm.nm, prof,
              n_prof, amp, wn, ph, n_harm, kinks, n_kinks, veh, kin, n_axles, u, v, a, z,
              f_hold, n_steps, block, rec_n, rec_d, rec_w, out_x, out_f, out_z, out_s,
              out_rec, done)
    wall = (time.perf_counter() - t0) / nb
    results = []
    for b, m in enumerate(models):
        if done[b] < n_steps[b]:
            raise DivergenceError(f'scenario {positions[b]} of the batch: the state became '
                                  f'non-finite at step {done[b]} (t = {done[b] * m.dt:.4f} s)')
        na, r = int(n_axles[b]), int(n_steps[b]) + 1
        surf = np.zeros((na, 4))
        surf[:, 0] = out_s[b, r - 1, :na]
        final = State(r - 1, u[:, b].copy(), v[:, b].copy(), a[:, b].copy(), z[b, :na].copy(),
                      out_f[b, r - 1, :na].copy(), surf)
        run = Run(out_x[b, :r, :na].copy(), out_f[b, :r, :na].copy(), out_z[b, :r, :na].copy(),
                  out_s[b, :r, :na].copy(), out_rec[b, :r].copy(), r - 1,
                  int(math.ceil((r - 1) / block)), None, final)
        results.append(result_of_run(m.config, m, run, 0, wall))
    return results


def simulate_batch(cfgs: Sequence[VbiConfig], models: Optional[Sequence[Model]] = None, *,
                   fallback: bool = True, min_batch: Optional[int] = None) -> List[Result]:
    """
    Run the crossings of ``cfgs`` from rest, batched by structural model; results in order.

    Parameters
    ----------
    cfgs : sequence of VbiConfig
        The configurations, in any mix of structures.
    models : sequence of Model, optional
        Models already built from ``cfgs`` (one per configuration).
    fallback : bool
        Run a configuration that cannot be batched (:func:`not_batched`) one by one with
        :func:`simulate` (logged at INFO); False refuses it.
    min_batch : int, optional
        The smallest group run batched (:func:`batch_pays`; default :data:`MIN_BATCH` of
        the coupling); smaller groups run one by one, with the same numbers.

    Raises
    ------
    ConfigError
        With ``fallback=False``, for the first configuration that cannot be batched.
    DivergenceError
        If a state becomes non-finite.

    """
    models = list(models) if models is not None else [build_model(c) for c in cfgs]
    if len(models) != len(cfgs):
        raise ValueError(f'{len(models)} models for {len(cfgs)} configurations')
    results: List[Optional[Result]] = [None] * len(cfgs)
    groups: Dict[str, List[int]] = {}
    for i, m in enumerate(models):
        why = not_batched(m)
        if why is None:
            groups.setdefault(batch_key(m), []).append(i)
        elif not fallback:
            raise ConfigError('solver.coupling', m.config.solver.coupling,
                              f'a batchable configuration (configuration {i}: {why})')
        else:
            _LOG.info('configuration %d runs on its own, not batched: %s', i, why)
            results[i] = simulate(cfgs[i], m)
    for idx in groups.values():
        group = [models[i] for i in idx]
        if not batch_pays(group, min_batch):    # a small batch costs more than single runs
            for i in idx:
                results[i] = simulate(cfgs[i], models[i])
            continue
        for i, res in zip(idx, simulate_group(group)):
            results[i] = res
    _LOG.debug('%d configurations in %d batched groups', len(cfgs), len(groups))
    return [r for r in results if r is not None]
