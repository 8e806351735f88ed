"""
What the estimator node does with the crossings, without ROS: jobs, bands, history.

After each finished, complete crossing (the monitor's ``/vbi/crossings`` entry: ``index``,
``start_s``, ``end_s``, ``vehicles``, ``complete``) the estimator node updates the chosen
parameters from the measurements of that crossing's window:

- :func:`crossing_config` is the configuration of the crossing alone: the twin's bridge with
  the crossing's vehicles (the configured ones of those names, or the records of a traffic
  feed), its clock shifted so that it starts at the last block boundary at or before the
  first vehicle's entry (the block phase of the live run is kept), and lasting to the end of
  the window;
- :func:`window` cuts the measurements to the window, on that shifted clock;
- :func:`run_update` (run in a worker process) calls
  :func:`vbi_twin.core.updating.estimate` and returns a plain dict;
- :class:`ParameterTrack` keeps the history and the band of every parameter: the band is
  ``reference x (1 -/+ band)`` around the mean of the first ``reference_updates`` estimates;
  a later estimate outside it is an alarm (``soilN.winkler`` down: a softened, settled or
  washed-out embankment under that approach slab).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
import time
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError


@dataclass(frozen=True)
class UpdateJob:
    """
    One update: the crossing's configuration and measurements, the parameters.

    Attributes
    ----------
    crossing : int
        The crossing's index (the monitor's).
    t_s : float
        End of the crossing (s, run clock).
    config : VbiConfig
        The crossing alone (:func:`crossing_config`), started from the last estimate.
    measurements : Measurements
        On the configuration's clock (:func:`window`).
    params : tuple of str
        Parameter names (configuration keys).
    options : dict
        Keyword arguments of ``estimate`` (``noise_std``, ``max_iterations``, ``workers``,
        ``scan``; those it does not take are left out).

    """

    crossing: int
    t_s: float
    config: VbiConfig
    measurements: Any
    params: Tuple[str, ...]
    options: Dict[str, Any] = field(default_factory=dict)


def run_update(job: UpdateJob) -> Dict[str, Any]:
    """
    Run one update (in a worker process); return ``values``, ``std``, ``estimate``, ``wall_s``.

    ``estimate`` is the JSON object of the update (``Estimate.to_json()``); an error is
    returned as ``{'error': text}`` (the node logs it and goes on).
    """
    t0 = time.perf_counter()
    try:
        import inspect
        from vbi_twin.core.updating import estimate
        known = inspect.signature(estimate).parameters
        options = {k: v for k, v in job.options.items() if k in known}
        est = estimate([job.config], [job.measurements], list(job.params), **options)
        values = {p: float(est.values[p]) for p in job.params}
        std = {p: float(est.std[p]) for p in job.params}
        doc = est.to_json()
    except Exception as exc:  # noqa: BLE001 - one failed update must not stop the node
        return {'error': f'{type(exc).__name__}: {exc}', 'wall_s': time.perf_counter() - t0}
    return {'values': values, 'std': std, 'estimate': doc, 'wall_s': time.perf_counter() - t0}


def lower_priority(nice: int) -> None:
    """Add ``nice`` to the CPU niceness of this process (the worker's initializer)."""
    import os
    if nice:
        os.nice(int(nice))


def warm_worker() -> float:
    """Import the estimator in the worker before the first crossing; return the wall s."""
    t0 = time.perf_counter()
    import vbi_twin.core.updating  # noqa: F401 - the import is the work
    return time.perf_counter() - t0


def feed_vehicles(path: str, fmt: str, cfg: VbiConfig, start_gap: float = 5.0,
                  model: str = 'sprung') -> Dict[str, Any]:
    """
    Return the vehicles of a traffic feed by name (the names the monitor's crossings carry).

    As the truck node makes them (:mod:`vbi_twin.protocol.traffic_feed`): the same records,
    ``start_gap`` (m, its ``traffic_start_gap``), gravity and vehicle model (its
    ``traffic_vehicle_model``); the records it cannot build are left out as it leaves them.
    """
    from vbi_twin.core.traffic import vehicles_from_records
    from vbi_twin.io.traffic import read_feed
    return {v.name: v for v in vehicles_from_records(
        read_feed(path, fmt), start_gap=start_gap, gravity=cfg.solver.gravity, model=model)}


def crossing_config(base: VbiConfig, vehicles: Mapping[str, Any], crossing: Mapping[str, Any],
                    block_steps: int = 1) -> Tuple[VbiConfig, float]:
    """
    Return the configuration of one crossing alone and its clock shift (s).

    Parameters
    ----------
    base : VbiConfig
        The twin's configuration (bridge, sensors, solver).
    vehicles : mapping
        Vehicle name -> VehicleConfig (the configured vehicles or a feed's).
    crossing : mapping
        The monitor's entry (``vehicles``, ``end_s``).
    block_steps : int
        Steps per exchange of the live run: the shift is a whole number of blocks.

    Raises
    ------
    ConfigError
        For a crossing with no vehicle, or one whose vehicle is not known.

    """
    names = list(crossing.get('vehicles') or ())
    if not names:
        raise ConfigError('crossing.vehicles', names, 'at least one vehicle')
    missing = [n for n in names if n not in vehicles]
    if missing:
        raise ConfigError('crossing.vehicles', missing[0], 'a vehicle of the configuration '
                          'or of the traffic feed')
    chosen = [vehicles[n] for n in names]
    dt = float(base.solver.dt)
    block = max(1, int(block_steps)) * dt
    first = min(float(v.entry_time) for v in chosen)
    shift = math.floor(first / block + 1e-9) * block if first > 0 else 0.0
    chosen = [dataclasses.replace(v, entry_time=max(0.0, float(v.entry_time) - shift))
              for v in chosen]
    end = float(crossing['end_s']) - shift
    steps = max(1, int(math.ceil(end / dt - 1e-9)))
    solver = dataclasses.replace(base.solver, duration=steps * dt)
    return dataclasses.replace(base, vehicles=tuple(chosen), solver=solver), shift


def window(meas: Any, start: float, end: float, shift: float) -> Any:
    """Return the measurements in ``[start, end]`` (s, run clock), clock shifted by ``shift``."""
    from vbi_twin.core.sensors import Measurements
    t = np.asarray(meas.t, dtype=float)
    keep = (t >= start - 1e-9) & (t <= end + 1e-9)
    return Measurements(t[keep] - shift, {n: np.asarray(v)[keep] for n, v in
                                          meas.values.items()},
                        source=f'{meas.source} [{start:g}, {end:g}] s', skipped=0)


class MeasurementBuffer:
    """
    Measurements arriving one sample at a time (a measurement topic), on the run's clock.

    Samples out of time order (not after the last one) are rejected and counted.
    """

    def __init__(self) -> None:
        self.t: List[float] = []
        self.rows: List[Dict[str, float]] = []
        self.names: List[str] = []
        self.rejected = 0

    def add(self, t: float, names: Sequence[str], values: Sequence[float]) -> bool:
        """Append one sample; return whether it was taken."""
        if not math.isfinite(t) or (self.t and t <= self.t[-1]) or len(names) != len(values):
            self.rejected += 1
            return False
        row = {}
        for n, v in zip(names, values):
            if n not in self.names:
                self.names.append(n)
            row[n] = float(v)
        self.t.append(float(t))
        self.rows.append(row)
        return True

    def measurements(self, source: str = 'topic') -> Any:
        """Return the samples so far as :class:`~vbi_twin.core.sensors.Measurements`."""
        from vbi_twin.core.sensors import Measurements
        vals = {n: np.array([r.get(n, np.nan) for r in self.rows]) for n in self.names}
        return Measurements(np.array(self.t), vals, source=source, skipped=self.rejected)

    def drop_before(self, t: float) -> None:
        """Forget the samples before ``t`` (s): their crossings are done."""
        i = int(np.searchsorted(np.array(self.t), t - 1e-9)) if self.t else 0
        del self.t[:i], self.rows[:i]


def start_values(cfg: VbiConfig, values: Mapping[str, float]) -> VbiConfig:
    """Return the configuration with the parameters set to ``values`` (the last estimate)."""
    return with_overrides(cfg, {k: float(v) for k, v in values.items()}) if values else cfg


def value_of(cfg: Any, key: str) -> float:
    """Return the configured value of a dotted key (per-side keys through the effective side)."""
    head, _, rest = key.partition('.')
    obj: Any
    if head in ('slab1', 'slab2', 'soil1', 'soil2') and '.' not in rest:
        side = int(head[-1])
        obj = getattr(cfg.slab_of(side) if head.startswith('slab') else cfg.soil_of(side), rest)
    else:
        obj = cfg
        for part in key.split('.'):
            obj = obj[int(part)] if part.isdigit() else getattr(obj, part)
    if obj is None:
        raise ValueError('it has no value in the configuration')
    return float(obj)


def check_params(cfg: VbiConfig, params: Sequence[str], option: str) -> None:
    """
    Check that every parameter is a numeric key of ``cfg`` that has a value.

    Raises
    ------
    ConfigError
        Naming ``option`` and the first bad parameter.

    """
    for p in params:
        try:
            start_values(cfg, {p: value_of(cfg, p)})
        except (ConfigError, KeyError, AttributeError, TypeError, ValueError,
                IndexError) as exc:
            raise ConfigError(option, p, f'a numeric configuration key with a value ({exc})'
                              ) from None


@dataclass
class Update:
    """One update of the history."""

    crossing: int
    t_s: float
    values: Dict[str, float]
    std: Dict[str, float]
    wall_s: float
    out_of_band: Tuple[str, ...] = ()


class ParameterTrack:
    """
    History and bands of the estimated parameters (see the module docstring).

    Parameters
    ----------
    params : sequence of str
        Parameter names.
    band : float
        Half-width of the band, a fraction of the reference (0.3: +-30 %).
    reference_updates : int
        Number of first updates whose mean is the band's centre.

    """

    def __init__(self, params: Sequence[str], band: float = 0.3,
                 reference_updates: int = 1) -> None:
        self.params = tuple(params)
        self.band = float(band)
        self.reference_updates = max(1, int(reference_updates))
        self.history: List[Update] = []
        self.reference: Dict[str, float] = {}
        self.alarms: List[Dict[str, Any]] = []

    def limits(self, p: str) -> Tuple[float, float]:
        """Return the band ``(lo, hi)`` of a parameter (NaN until the reference is known)."""
        ref = self.reference.get(p)
        if ref is None:
            return math.nan, math.nan
        lo, hi = ref * (1.0 - self.band), ref * (1.0 + self.band)
        return (lo, hi) if lo <= hi else (hi, lo)

    def add(self, crossing: int, t_s: float, values: Mapping[str, float],
            std: Mapping[str, float], wall_s: float = math.nan) -> Update:
        """Record an update; return it with the parameters out of their band."""
        up = Update(int(crossing), float(t_s), {p: float(values[p]) for p in self.params},
                    {p: float(std.get(p, math.nan)) for p in self.params}, float(wall_s))
        self.history.append(up)
        if not self.reference and len(self.history) >= self.reference_updates:
            first = self.history[:self.reference_updates]
            self.reference = {p: float(np.mean([u.values[p] for u in first]))
                              for p in self.params}
        out = []
        for p in self.params:
            lo, hi = self.limits(p)
            if math.isfinite(lo) and not lo <= up.values[p] <= hi:
                out.append(p)
        up.out_of_band = tuple(out)
        for p in out:
            self.alarms.append({'crossing': up.crossing, 't_s': up.t_s, 'parameter': p,
                                'value': up.values[p], 'reference': self.reference[p],
                                'text': alarm_text(p, up.values[p], self.reference[p],
                                                   self.band)})
        return up

    def entry(self, up: Update) -> Dict[str, Any]:
        """``{param: {estimate, std, reference, lo, hi, in_band}}`` of an update."""
        out = {}
        for p in self.params:
            lo, hi = self.limits(p)
            out[p] = {'estimate': up.values[p], 'std': up.std[p],
                      'reference': self.reference.get(p), 'lo': lo, 'hi': hi,
                      'in_band': p not in up.out_of_band}
        return out

    def document(self, up: Update, estimate: Optional[Mapping[str, Any]] = None
                 ) -> Dict[str, Any]:
        """Return the ``/vbi/estimate`` JSON object of an update (with the whole history)."""
        return {
            'crossing': up.crossing, 't_s': up.t_s, 'updates': len(self.history),
            'band': self.band, 'parameters': self.entry(up),
            'out_of_band': list(up.out_of_band), 'wall_s': up.wall_s,
            'estimate': dict(estimate or {}),
            'history': [{'crossing': u.crossing, 't_s': u.t_s, 'values': u.values,
                         'std': u.std, 'out_of_band': list(u.out_of_band)}
                        for u in self.history],
        }

    def report(self, up: Update) -> Tuple[Dict[str, object], str, List[str]]:
        """
        Return the status of an update: key/values, a one-line message, the alarms' texts.

        The values: ``crossing``, ``updates``, and per parameter ``<p>``, ``<p>/std``,
        ``<p>/lo``, ``<p>/hi`` (the band); the message lists the estimates, or the alarms.
        """
        values: Dict[str, object] = {'crossing': up.crossing, 'updates': len(self.history)}
        for p in self.params:
            lo, hi = self.limits(p)
            values.update({p: up.values[p], f'{p}/std': up.std[p], f'{p}/lo': lo,
                           f'{p}/hi': hi})
        texts = [a['text'] for a in self.alarms if a['crossing'] == up.crossing]
        message = '; '.join(texts) if up.out_of_band else (
            ', '.join(f'{p} = {up.values[p]:.4g} +- {up.std[p]:.2g}' for p in self.params))
        return values, message, texts


def alarm_text(param: str, value: float, reference: float, band: float) -> str:
    """One line on a parameter out of its band."""
    change = (value / reference - 1.0) * 100.0 if reference else math.nan
    text = (f'{param} = {value:.4g}, {abs(change):.0f} % {"below" if change < 0 else "above"} '
            f'its reference {reference:.4g} (band +-{100 * band:.0f} %)')
    if param.startswith('soil') and param.endswith(('.winkler', '.modulus')) and change < 0:
        side = param[4:5]
        text += f': the foundation under approach slab {side} has softened (settlement or ' \
                'washout?)'
    return text
