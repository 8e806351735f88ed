"""
Forward runs of an update in batches: runs that share a structural model run together.

The runs an update asks for at once (a trial point and its perturbations, times the measured
crossings) are grouped into *units of work* by the structural part of their configurations
(:func:`unit_key`): all measured crossings of one trial point (their vehicles, speeds,
profiles and run lengths differ, their structure does not) are one unit, and so are the
perturbations of vehicle-only keys (a speed, an axle load); a perturbation of a structural
key (a modulus, a foundation, a damping ratio) is a unit of its own.  A unit runs through
:func:`vbi_twin.core.batch.simulate_batch`, which groups its models exactly by
:func:`~vbi_twin.core.batch.batch_key`, so a wrong guess of the unit key costs speed, never
numbers: each run's sensors equal those of its one-by-one
:func:`~vbi_twin.core.updating.forward.predict` (the batched kernel's results are those of
:func:`~vbi_twin.core.simulate.simulate`, bit for bit).

Runs the batched kernel does not cover (:func:`~vbi_twin.core.batch.not_batched`: the
iterated coupling, tensionless slabs) run one by one inside their unit.  A unit whose batch
fails (a trial point that diverges) is rerun one by one, so that only the failed runs are
None.  Units are what the :class:`~vbi_twin.core.updating.forward.Runner`'s pool hands to
its workers.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.errors import VbiError

_LOG = logging.getLogger(__name__)

#: One forward run: the configuration, the measured times (s) and the sensors.
Job = Tuple[VbiConfig, np.ndarray, Tuple[str, ...]]

#: Sensors of one run at the measured times, or None for a run that failed.
Prediction = Optional[Dict[str, np.ndarray]]


def unit_key(cfg: VbiConfig) -> Tuple[Any, ...]:
    """
    Return the key of the structural model ``cfg`` runs on (equal keys: one unit of work).

    The deck, the slabs and soils of both approaches, the solver without the run length
    (``duration``, ``free_vibration``, ``max_steps``: crossings of different lengths share a
    batch) and the sensors (their probes are recorded by the structure's loop).
    """
    solver = dataclasses.replace(cfg.solver, duration=None, free_vibration=0.0, max_steps=1)
    return (cfg.deck, cfg.slab_of(1), cfg.soil_of(1), cfg.slab_of(2), cfg.soil_of(2), solver,
            cfg.sensors)


def units(jobs: Sequence[Job], workers: int = 1) -> List[List[int]]:
    """
    Group job indices into units of work that share a structural model (:func:`unit_key`).

    Units are in the order of their first job; while there are fewer units than ``workers``
    the largest is split in two, so that a pool keeps its workers busy.  Returned largest
    first (the pool's queue then balances best).
    """
    groups: Dict[Tuple[Any, ...], List[int]] = {}
    for i, (cfg, _, _) in enumerate(jobs):
        groups.setdefault(unit_key(cfg), []).append(i)
    out = list(groups.values())
    while len(out) < max(1, int(workers)):
        k = max(range(len(out)), key=lambda j: len(out[j])) if out else 0
        if not out or len(out[k]) < 2:
            break
        big = out.pop(k)
        half = (len(big) + 1) // 2
        out[k:k] = [big[:half], big[half:]]
    return sorted(out, key=len, reverse=True)


def _one(job: Job, model: Any = None) -> Prediction:
    """Run ``job`` alone (on ``model`` when built); return its sensors, or None."""
    from vbi_twin.core import sensors
    from vbi_twin.core.simulate import simulate
    cfg, t, names = job
    try:
        return sensors.sample(simulate(cfg, model), np.asarray(t, dtype=float), tuple(names))
    except VbiError as exc:          # a diverging or unphysical trial point is rejected
        _LOG.debug('forward run failed: %s', exc)
        return None


def _model(cfg: VbiConfig, solver: Any) -> Any:
    """
    Build the model of ``cfg`` on the structure of ``solver`` when they differ in the duration.

    The structural model does not depend on the run length, but its cache is keyed by the
    whole solver section: crossings of one structure with their own durations would each
    build (and factor) it again.  Built with ``solver`` (another crossing's) and given back
    its own configuration and number of steps, the model is the one of ``cfg``.
    """
    from vbi_twin.core.model import build_model
    sv = cfg.solver
    if sv.duration is None or solver is None or sv == solver \
            or dataclasses.replace(sv, duration=solver.duration) != solver:
        return build_model(cfg)
    n_steps = int(math.ceil(sv.duration / sv.dt - 1e-9))
    if n_steps > sv.max_steps:
        return build_model(cfg)      # refused there, with its message
    model = build_model(dataclasses.replace(cfg, solver=solver))
    return dataclasses.replace(model, config=cfg, n_steps=n_steps)


def run_unit(jobs: Sequence[Job]) -> List[Prediction]:
    """
    Run the jobs of one unit, batched where their models share one, and sample their sensors.

    Returns the sensors of each job at its times (None for a run that failed: a
    configuration the model build refuses, a state that becomes non-finite), in order.
    """
    from vbi_twin.core import sensors
    from vbi_twin.core.batch import not_batched, simulate_batch
    if len(jobs) <= 1:
        return [_one(j) for j in jobs]
    out: List[Prediction] = [None] * len(jobs)
    together, models = [], []
    solver = jobs[0][0].solver if jobs[0][0].solver.duration is not None else None
    for i, (cfg, t, names) in enumerate(jobs):
        try:
            model = _model(cfg, solver)
        except VbiError as exc:
            _LOG.debug('forward run %d refused: %s', i, exc)
            continue
        why = not_batched(model)
        if why is not None:
            _LOG.debug('forward run %d runs on its own: %s', i, why)
            out[i] = _one(jobs[i], model)
            continue
        together.append(i)
        models.append(model)
    if not together:
        return out
    try:
        results = simulate_batch([jobs[i][0] for i in together], models)
    except VbiError as exc:      # one scenario fails its group: find it one by one
        _LOG.debug('batch of %d failed (%s): one by one', len(together), exc)
        for i, model in zip(together, models):
            out[i] = _one(jobs[i], model)
        return out
    for i, res in zip(together, results):
        _, t, names = jobs[i]
        try:
            out[i] = sensors.sample(res, np.asarray(t, dtype=float), tuple(names))
        except VbiError as exc:
            _LOG.debug('forward run %d: %s', i, exc)
    return out


def run_units(jobs: Sequence[Job], groups: Sequence[Sequence[int]],
              mapper: Any = map) -> List[Prediction]:
    """
    Run ``jobs`` unit by unit (``groups`` of indices, :func:`units`) and return them in order.

    ``mapper(run_unit, [unit jobs, ...])`` runs the units: the built-in ``map`` in this
    process, or a pool's ``map``.
    """
    out: List[Prediction] = [None] * len(jobs)
    done = mapper(run_unit, [[jobs[i] for i in g] for g in groups])
    for g, preds in zip(groups, done):
        for i, p in zip(g, preds):
            out[i] = p
    return out
