"""
``estimate(configs, measurements, params) -> Estimate``: the twin's model update.

Each measured crossing is simulated with its configuration at trial parameter values; the
residuals of all crossings and sensors form one weighted least-squares problem
(:func:`vbi_twin.core.updating.solve.solve`) in the scaled parameters of
:mod:`vbi_twin.core.updating.keys`.  The ``m + 1`` runs of an iteration (the trial point and
its perturbations, times the crossings) go to a :class:`~vbi_twin.core.updating.forward.Runner`
together: a pool of ``workers`` processes, or one process; the runs that share a structural
model run as one batch (:mod:`vbi_twin.core.updating.batching`).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.updating import keys as keymod
from vbi_twin.core.updating import smoothing
from vbi_twin.core.updating.forward import Crossing, make_crossing, Runner
from vbi_twin.core.updating.result import Estimate, Fit
from vbi_twin.core.updating.solve import solve
from vbi_twin.core.updating.uncertainty import interval, poorly_identified, value_std
from vbi_twin.core.config_mapping import to_dict

_LOG = logging.getLogger(__name__)

#: Decades around the start a log parameter is scanned over before the descent.
SCAN_DECADES = (-1.2, -0.9, -0.6, -0.3, 0.3, 0.6, 0.9, 1.2)
SCAN = tuple(d * math.log(10.0) for d in SCAN_DECADES)

#: Decades around a suspect fit each log parameter is searched over (0.1 decade apart).
RESCUE_DECADES = tuple(round(0.1 * i, 1) for i in range(-13, 14) if i)
RESCUE = tuple(d * math.log(10.0) for d in RESCUE_DECADES)

#: Std (s) of the low-pass filter of the smoothed fit: the ringing of decks and slabs
#: (above ~2 Hz) goes, the quasi-static response of a crossing stays.
SMOOTH_S = 0.1

#: Noise std: one number for every sensor, or sensor -> std (SI unit of its quantity).
NoiseStd = Optional[Union[float, Mapping[str, float]]]


class Problem:
    """
    The crossings, parameters and residual layout of one update.

    Attributes
    ----------
    crossings : list of Crossing
        The measured crossings.
    keys : list of list of ParamKey
        The parameters resolved per crossing (same names and start values).
    sensors : list of str
        Sensor names over all crossings (the noise groups).
    groups : ndarray of int
        Sensor index of each residual.
    segments : list of (group, start, stop)
        Slices of the residual vector per crossing and sensor.

    """

    def __init__(self, configs: Sequence[VbiConfig], measurements: Sequence[Any],
                 params: Sequence[str], sources: Sequence[str] = ()) -> None:
        if not measurements:
            raise ConfigError('measurements', [], 'at least one measured crossing')
        if len(configs) not in (1, len(measurements)):
            raise ConfigError('--config', len(configs), f'one configuration for all crossings '
                              f'or one per measurement ({len(measurements)})')
        configs = list(configs) * (len(measurements) if len(configs) == 1 else 1)
        self.configs = configs
        self.measurements = list(measurements)
        self.crossings: List[Crossing] = []
        self.keys: List[List[keymod.ParamKey]] = []
        for i, (cfg, meas) in enumerate(zip(configs, measurements)):
            where = sources[i] if i < len(sources) else (getattr(meas, 'source', '')
                                                         or f'measurement {i + 1}')
            data = to_dict(cfg)
            keys = keymod.resolve(cfg, data, list(params))
            if self.keys:                 # one parameter vector: the first crossing's start
                keys = [keymod.same_scaling(k, k0) for k, k0 in zip(keys, self.keys[0])]
            self.keys.append(keys)
            self.crossings.append(make_crossing(cfg, data, meas, where))
        self.sensors: List[str] = []
        for c in self.crossings:
            self.sensors += [n for n in c.names if n not in self.sensors]
        groups, segments, k = [], [], 0
        self.segment_times: List[np.ndarray] = []
        self.segment_measured: List[np.ndarray] = []
        self.segment_quantities: List[str] = []
        for c, cfg in zip(self.crossings, configs):
            for n in c.names:
                size = int(np.sum(c.masks[n]))
                g = self.sensors.index(n)
                groups += [g] * size
                segments.append((g, k, k + size))
                self.segment_times.append(c.t[c.masks[n]])
                self.segment_measured.append(c.measured[n][c.masks[n]])
                self.segment_quantities.append(cfg.sensors.get(n).quantity)
                k += size
        self.groups = np.array(groups, dtype=int)
        self.segments = segments

    def smoother(self, sigma_s: float, given: Sequence[float] = ()
                 ) -> Optional[Callable[[np.ndarray], np.ndarray]]:
        """
        Return the residual transform of the smoothed fit (:mod:`.smoothing`), or None.

        ``sigma_s`` is the std (s) of its Gaussian kernel (a response of one half at about
        ``0.19 / sigma_s`` Hz); 0 gives None.  ``given`` is the noise std per sensor (NaN
        where unknown, :meth:`given_noise`).
        """
        noise = [float(given[g]) if g < len(given) else math.nan for g, _, _ in self.segments]
        return smoothing.smoother(self.segments, self.segment_times, self.segment_measured,
                                  self.segment_quantities, sigma_s, noise)

    @property
    def names(self) -> List[str]:
        """Parameter names."""
        return [k.name for k in self.keys[0]]

    def bounds(self) -> Tuple[np.ndarray, np.ndarray]:
        """Bounds of the scaled parameters."""
        b = np.array([k.bounds for k in self.keys[0]], dtype=float).reshape(-1, 2)
        return b[:, 0], b[:, 1]

    def jobs(self, theta: np.ndarray) -> Optional[List[Any]]:
        """Return the forward jobs of ``theta`` (None if a value is out of its key's range)."""
        out = []
        for c, keys in zip(self.crossings, self.keys):
            try:
                cfg = keymod.config_at(c.data, keys, theta)
            except ConfigError as exc:
                _LOG.debug('trial point refused: %s', exc)
                return None
            out.append((cfg, c.t, c.names))
        return out

    def given_noise(self, noise_std: NoiseStd) -> np.ndarray:
        """
        Noise std per sensor: ``noise_std``, else the sensors' ``noise``, else NaN.

        NaN (estimated from the residuals) also for a configured ``noise`` of 0.
        """
        out = np.full(len(self.sensors), math.nan)
        for g, name in enumerate(self.sensors):
            value = None
            if isinstance(noise_std, Mapping):
                value = noise_std.get(name)
            elif noise_std is not None:
                value = noise_std
            if value is None:
                for cfg in self.configs:
                    sensors = getattr(cfg, 'sensors', None)
                    if sensors is not None and name in sensors.names:
                        value = sensors.get(name).noise or None   # 0: noiseless, unknown
                        if value is not None:
                            break
            if value is not None:
                value = float(value)
                if not (math.isfinite(value) and value > 0.0):
                    raise ConfigError(f'noise std of {name}', value, 'a number > 0')
                out[g] = value
        if isinstance(noise_std, Mapping):
            for name in noise_std:
                if name not in self.sensors:
                    raise ConfigError('--noise-std', name, 'a measured sensor: '
                                      + ', '.join(self.sensors))
        return out


class _Evaluator:
    """``evaluate(thetas)`` of :func:`solve`: runs the jobs together, keeps the last fits."""

    def __init__(self, problem: Problem, runner: Runner) -> None:
        self.problem = problem
        self.runner = runner
        self.runs = 0
        self.predictions: Dict[bytes, List[Dict[str, np.ndarray]]] = {}

    def __call__(self, thetas: Sequence[np.ndarray]) -> List[Optional[np.ndarray]]:
        jobs, owner = [], []
        for i, th in enumerate(thetas):
            js = self.problem.jobs(np.asarray(th, dtype=float))
            if js is not None:
                jobs += js
                owner += [i] * len(js)
        self.runs += len(jobs)
        results = self.runner.map(jobs)
        per: Dict[int, List[Any]] = {}
        for i, res in zip(owner, results):
            per.setdefault(i, []).append(res)
        out: List[Optional[np.ndarray]] = []
        for i, th in enumerate(thetas):
            preds = per.get(i)
            if preds is None or any(p is None for p in preds):
                out.append(None)
                continue
            parts = [c.residuals(p) for c, p in zip(self.problem.crossings, preds)]
            r = np.concatenate(parts)
            if not np.all(np.isfinite(r)):
                out.append(None)
                continue
            if i == 0:                     # the trial point of a batch: keep its signals
                self.predictions[np.asarray(th, dtype=float).tobytes()] = preds
            out.append(r)
        return out


def _progress(names: Sequence[str], keys: Sequence[keymod.ParamKey]) -> Any:
    def report(it: int, cost: float, theta: np.ndarray, lam: float) -> None:
        vals = ', '.join(f'{n}={k.value(float(t)):.5g}' for n, k, t in zip(names, keys, theta))
        _LOG.info('iteration %d: misfit %.6g, %s (damping %.2g)', it, 2.0 * cost, vals, lam)
    return report


def estimate(configs: Sequence[VbiConfig], measurements: Sequence[Any],
             params: Sequence[str], *, noise_std: NoiseStd = None, max_iterations: int = 40,
             workers: int = 1, central: bool = False, sources: Sequence[str] = (),
             correlated: bool = True, smooth_s: float = SMOOTH_S,
             scan: bool = False, rescue: bool = True, batched: bool = True) -> Estimate:
    """
    Update the parameters ``params`` of the twin from measured crossings.

    Parameters
    ----------
    configs : sequence of VbiConfig
        One configuration per measured crossing (its vehicles, its sensors), or one for all;
        the values of ``params`` in the (first) configuration are the start.
    measurements : sequence of Measurements
        The measured crossings (:class:`vbi_twin.core.sensors.Measurements`).
    params : sequence of str
        Configuration keys to estimate (:mod:`vbi_twin.core.updating.keys`).
    noise_std : float or mapping, optional
        Noise std of every sensor, or per sensor name; a sensor not given takes its
        ``noise`` from the configuration, else its noise is estimated from the residuals.
    max_iterations : int
        Cap on the Levenberg-Marquardt steps of one round.
    workers : int
        Processes running the forward models (1: in this process; on a loaded 2-core
        machine one process is faster than a pool of two, docs/estimation.md).
    central : bool
        Central-difference Jacobian (2 m runs per step instead of m).
    sources : sequence of str
        Names of the measurements in messages (file names).
    correlated : bool
        Widen the covariance for residuals correlated in time (model discrepancy).
    smooth_s : float
        Std (s) of the Gaussian low-pass filter of the first, smoothed fit
        (:mod:`vbi_twin.core.updating.solve`); 0 fits the raw signals only.
    scan : bool
        Also search each log parameter over :data:`SCAN_DECADES` around its start before
        the descent.
    rescue : bool
        When the fit looks like a local minimum (a sensor's misfit above twice its given
        noise, or residuals correlated over more than 3 samples), search each log
        parameter alone over :data:`RESCUE_DECADES` around it and refit from a better
        point.
    batched : bool
        Run the forward runs that share a structural model together through the batched
        engine (the crossings of a trial point, perturbations of vehicle keys; the same
        numbers); False runs each alone (the reference).

    Returns
    -------
    Estimate
        The estimates, their std, 95 % intervals, correlation and warnings.

    Raises
    ------
    ConfigError
        For an unknown or non-numeric parameter key, a configuration without sensors, a
        measured column that matches no sensor, or measurements with nothing to fit.

    """
    t0 = time.perf_counter()
    problem = Problem(configs, measurements, params, sources)
    names = problem.names
    keys = problem.keys[0]
    given = problem.given_noise(noise_std)
    theta0 = np.zeros(len(names))
    with Runner(workers, batched) as runner:
        ev = _Evaluator(problem, runner)
        first = problem.jobs(theta0)
        if first is None:
            raise ConfigError('--params', names, 'start values the configuration accepts')
        try:
            sol = solve(ev, theta0, problem.groups, problem.segments, given,
                        bounds=problem.bounds(), group_names=problem.sensors,
                        max_iterations=max_iterations, central=central,
                        scan=[SCAN if scan and k.log else () for k in keys],
                        rescue=[RESCUE if rescue and k.log else () for k in keys],
                        smooth=problem.smoother(smooth_s, given),
                        correlated=correlated, progress=_progress(names, keys))
        except ValueError as exc:
            raise ConfigError('start', names, f'a start configuration that runs ({exc})') \
                from None
        preds = ev.predictions.get(sol.theta.tobytes())
        if preds is None:
            ev([sol.theta])
            preds = ev.predictions.get(sol.theta.tobytes())
    return _estimate_of(problem, sol, preds, ev.runs, time.perf_counter() - t0)


def _estimate_of(problem: Problem, sol: Any, preds: Optional[List[Dict[str, np.ndarray]]],
                 runs: int, wall: float) -> Estimate:
    keys = problem.keys[0]
    names = problem.names
    std_t = sol.cov.std
    values, std, ci, initial, logs, rel = {}, {}, {}, {}, {}, []
    for j, k in enumerate(keys):
        v = k.value(float(sol.theta[j]))
        values[k.name] = v
        std[k.name] = value_std(k.log, v, k.scale, float(std_t[j]))
        ci[k.name] = interval(k.value, float(sol.theta[j]), float(std_t[j]))
        initial[k.name] = k.initial
        logs[k.name] = k.log
        ref = abs(v) if (k.log or v != 0.0) else k.scale
        rel.append(std[k.name] / ref if ref > 0.0 else math.inf)
    warnings = list(sol.warnings)
    for c, meas in zip(problem.crossings, problem.measurements):
        skipped = int(getattr(meas, 'skipped', 0) or 0)
        if skipped:
            warnings.append(f'{c.source}: {skipped} rows, cells or columns were skipped while '
                            'reading (see the log)')
    warnings += poorly_identified(names, rel, sol.cov.unidentified)
    if sol.cov.condition > 1e8 and not sol.cov.unidentified:
        warnings.append(f'near-singular J^T W J (condition {sol.cov.condition:.2g}): the '
                        'parameters are strongly correlated; see the correlation matrix')
    if not sol.converged:
        warnings.append('the fit did not converge: the estimates are the best point found')
    lo, hi = problem.bounds()
    for j, n in enumerate(names):
        if math.isfinite(lo[j]) and sol.theta[j] <= lo[j] + 1e-9 or \
                math.isfinite(hi[j]) and sol.theta[j] >= hi[j] - 1e-9:
            warnings.append(f'{n}: the estimate is at the bound of the key\'s range')
    for w in warnings:
        _LOG.warning('%s', w)
    rms = {}
    for g, s in enumerate(problem.sensors):
        rg = sol.residuals[problem.groups == g]
        rms[s] = math.sqrt(float(np.mean(rg ** 2))) if len(rg) else math.nan
    fits = []
    if preds is not None:
        for c, p in zip(problem.crossings, preds):
            fits.append(Fit(c.source, c.t, dict(c.measured), dict(p)))
    return Estimate(tuple(names), values, std, initial, ci, logs, sol.cov.correlation(), rms,
                    {s: float(sol.sigma[g]) for g, s in enumerate(problem.sensors)},
                    {s: float(sol.tau[g]) for g, s in enumerate(problem.sensors)},
                    runs, wall, sol.iterations, sol.converged, tuple(warnings), 'lm',
                    tuple(fits))
