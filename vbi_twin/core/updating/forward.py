"""
The forward model of an update: configuration -> crossing -> virtual sensors at measured times.

A :class:`Crossing` is one measured crossing with the configuration of its vehicles; its
residuals at trial parameters are ``twin - measured`` on the samples that were measured
(NaN gaps left out) of the sensors the file has.  :class:`Runner` runs many configurations
(the trial point and its perturbations) serially or in a pool of processes, batched by
structural model (:mod:`vbi_twin.core.updating.batching`) or one by one.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
from dataclasses import dataclass
import logging
import multiprocessing
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.errors import ConfigError, VbiError

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class Crossing:
    """
    One measured crossing.

    Attributes
    ----------
    data : dict
        Nested params mapping of its configuration at the start values (the run lasts
        until the last measured time).
    names : tuple of str
        Sensors compared (measured columns, in the order of the config's sensors).
    t : ndarray (n,)
        Measured times (s) within the run.
    measured : dict
        Sensor -> measured values (n,), NaN where missing.
    masks : dict
        Sensor -> bool (n,): samples that enter the fit.
    source : str
        Where the measurements came from.

    """

    data: Dict[str, Any]
    names: Tuple[str, ...]
    t: np.ndarray
    measured: Mapping[str, np.ndarray]
    masks: Mapping[str, np.ndarray]
    source: str = ''

    @property
    def samples(self) -> int:
        """Number of residuals of this crossing."""
        return int(sum(int(np.sum(self.masks[n])) for n in self.names))

    def residuals(self, predicted: Mapping[str, np.ndarray]) -> np.ndarray:
        """Return ``predicted - measured`` on the fitted samples, sensor after sensor."""
        parts = [np.asarray(predicted[n], dtype=float)[self.masks[n]]
                 - self.measured[n][self.masks[n]] for n in self.names]
        return np.concatenate(parts) if parts else np.zeros(0)


def sensor_names(cfg: VbiConfig) -> Tuple[str, ...]:
    """Return the names of the sensors of ``cfg`` (empty without a ``sensors`` section)."""
    sensors = getattr(cfg, 'sensors', None)
    return tuple(sensors.names) if sensors is not None else ()


def make_crossing(cfg: VbiConfig, data: Dict[str, Any], meas: Any, where: str) -> Crossing:
    """
    Check a measurement against its configuration and return the crossing.

    Parameters
    ----------
    cfg : VbiConfig
        The configuration at the start values (with a ``sensors`` section).
    data : dict
        Its nested params mapping (``solver.duration`` is set to the last measured time
        when unset, in place).
    meas : Measurements
        The measured crossing (:class:`vbi_twin.core.sensors.Measurements`).
    where : str
        Name of the measurement in messages (a file name).

    Raises
    ------
    ConfigError
        If the configuration has no sensors, a measured column matches no sensor, or no
        sample is left to fit.

    """
    known = sensor_names(cfg)
    if not known:
        raise ConfigError('sensors', None, f'a sensors section in the configuration of {where}'
                          ' (the sensors the measurements come from)')
    columns = list(meas.values)
    unknown = [c for c in columns if c not in known]
    if unknown:
        raise ConfigError(f'{where}: column {unknown[0]}', unknown[0],
                          'a sensor of the configuration: ' + ', '.join(known))
    t = np.asarray(meas.t, dtype=float)
    keep = np.isfinite(t) & (t >= 0.0)
    t = t[keep]
    if not len(t):
        raise ConfigError(where, 'no rows', 'measurements at times t >= 0 s')
    solver = data.setdefault('solver', {})
    if solver.get('duration') is None:
        solver['duration'] = max(float(t[-1]), float(cfg.solver.dt))
    else:
        keep_t = t <= float(solver['duration']) + 1e-9
        t = t[keep_t]
        keep[np.flatnonzero(keep)[~keep_t]] = False
    names = tuple(n for n in known if n in columns)
    measured = {n: np.asarray(meas.values[n], dtype=float)[keep] for n in names}
    masks = {n: np.isfinite(measured[n]) for n in names}
    crossing = Crossing(data, names, t, measured, masks, getattr(meas, 'source', '') or where)
    if crossing.samples == 0:
        raise ConfigError(where, 'no samples', 'at least one measured value of a sensor')
    return crossing


def predict(cfg: VbiConfig, t: np.ndarray, names: Sequence[str]) -> Dict[str, np.ndarray]:
    """Run a crossing of ``cfg`` and return its virtual sensors ``names`` at times ``t`` (s)."""
    from vbi_twin.core import sensors
    from vbi_twin.core.simulate import simulate
    return sensors.sample(simulate(cfg), np.asarray(t, dtype=float), tuple(names))


#: One forward run: the configuration, the times and the sensors.
Job = Tuple[VbiConfig, np.ndarray, Tuple[str, ...]]


def _run(job: Job) -> Optional[Dict[str, np.ndarray]]:
    cfg, t, names = job
    try:
        return predict(cfg, t, names)
    except VbiError as exc:          # a diverging or unphysical trial point is rejected
        _LOG.debug('forward run failed: %s', exc)
        return None


def one_blas_thread() -> Any:
    """
    Return a context that limits BLAS to one thread (when threadpoolctl is installed).

    Building a model at new structural values solves small dense eigenproblems; on a
    shared machine a multi-threaded BLAS makes them ten times slower, not faster.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:             # pragma: no cover - threadpoolctl ships with scipy stacks
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api='blas')


def _init_worker() -> None:
    global _LIMIT
    _LIMIT = one_blas_thread()
    if hasattr(_LIMIT, '__enter__'):
        _LIMIT.__enter__()


_LIMIT: Any = None


def _context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context('fork' if 'fork' in methods else None)


class Runner:
    """
    Run forward jobs serially (``workers <= 1``) or in a pool of ``workers`` processes.

    With ``batched`` (the default) the jobs that share a structural model are one unit of
    work and run through the batched engine (:mod:`vbi_twin.core.updating.batching`: the same
    numbers as one by one); the units are what the pool's workers get.  ``batched=False``
    runs every job alone with :func:`predict` (the reference).

    The pool starts on the first parallel map and lives until :meth:`close` (use as a
    context manager); with the ``fork`` start method the workers inherit the compiled
    kernels of the parent.
    """

    def __init__(self, workers: int = 1, batched: bool = True) -> None:
        self.workers = max(1, int(workers))
        self.batched = bool(batched)
        self._pool: Optional[concurrent.futures.ProcessPoolExecutor] = None

    def __enter__(self) -> 'Runner':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Shut the pool down (if one was started)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def _mapper(self, units: int) -> Any:
        if self.workers <= 1 or units <= 1:
            return None
        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=_context(), initializer=_init_worker)
        return self._pool.map

    def map(self, jobs: Sequence[Job]) -> List[Optional[Dict[str, np.ndarray]]]:
        """Return the sensors of each job (None for a run that failed), in order."""
        if self.batched:
            from vbi_twin.core.updating import batching
            groups = batching.units(jobs, self.workers)
            mapper = self._mapper(len(groups))
            if mapper is None:
                with one_blas_thread():
                    return batching.run_units(jobs, groups)
            return batching.run_units(jobs, groups, mapper)
        mapper = self._mapper(len(jobs))
        if mapper is None:
            with one_blas_thread():
                return [_run(j) for j in jobs]
        return list(mapper(_run, jobs))
