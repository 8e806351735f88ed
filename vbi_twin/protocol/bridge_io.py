"""
What goes in and out of the bridge's protocol machine (:mod:`vbi_twin.protocol.bridge_side`).

:class:`Limits` (the wall-clock limits and pacing) goes in; the actions the machine returns
for the node to carry out come out: send a surface block, publish the outputs of the steps
taken, report a drop, a change of the run's state, a rejected message, a wait, a registration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from vbi_twin.core.errors import ConfigError


@dataclass(frozen=True)
class Limits:
    """Wall-clock limits (s) and pacing of the exchange (``rate`` 0: lockstep)."""

    truck_timeout: float = 2.0
    truck_wait_limit: float = 60.0
    start_timeout: float = 60.0
    rate: float = 0.0

    def __post_init__(self) -> None:
        """Check that the limits are positive and the rate not negative."""
        for name in ('truck_timeout', 'truck_wait_limit', 'start_timeout'):
            if not getattr(self, name) > 0.0:
                raise ConfigError(name, getattr(self, name), 'a number of seconds > 0')
        if not self.rate >= 0.0:
            raise ConfigError('rate', self.rate, 'a number >= 0 (0: lockstep)')


@dataclass(frozen=True)
class SendSurface:
    """Send the surfaces ``surf`` (K, n, 4) of steps ``k0 ..`` under fleet axles ``axles``."""

    k0: int
    axles: np.ndarray
    surf: np.ndarray


@dataclass(frozen=True)
class Outputs:
    """
    Steps ``k0 ..`` reached: ``us``, ``vs`` (R, n_free); ``xs``, ``fs`` (R, n_axles).

    ``contact`` (R, n_slabs): contact length (m) of each tensionless slab at each step
    (None without tensionless slabs).
    """

    k0: int
    us: np.ndarray
    vs: np.ndarray
    xs: np.ndarray
    fs: np.ndarray
    contact: Optional[np.ndarray] = None


@dataclass(frozen=True)
class Dropped:
    """A truck left the model: ``last_step`` is the last step whose forces were applied."""

    vehicle: str
    last_step: int
    step: int
    reason: str
    text: str


@dataclass(frozen=True)
class StateChanged:
    """The run is now ``state`` (one of :data:`RUN_STATES`) at ``step``; why it failed."""

    state: str
    step: int
    reason: str = ''


@dataclass(frozen=True)
class Rejection:
    """A message was rejected; ``total``: rejections so far."""

    reason: str
    detail: str
    total: int


@dataclass(frozen=True)
class Waiting:
    """A truck is silent but reported alive: it is waited for (once per block)."""

    vehicle: str
    what: str
    step: int
    silent_s: float


@dataclass(frozen=True)
class Registered:
    """Trucks registered with these static axle loads (N); the configuration has ``expected``."""

    vehicles: Tuple[str, ...]
    loads: np.ndarray
    expected: np.ndarray


def quantiles(values: np.ndarray) -> dict:
    """Median, 99th percentile, maximum and count of ``values`` (NaN when there are none)."""
    if not len(values):
        return {'median': float('nan'), 'p99': float('nan'), 'max': float('nan'), 'n': 0}
    return {'median': float(np.median(values)), 'p99': float(np.percentile(values, 99)),
            'max': float(np.max(values)), 'n': int(len(values))}


class RunReport:
    """The figures of a run, from the machine's counters (a base of its class)."""

    def status(self) -> Dict[str, object]:
        """Values of the run's status: ``state``, ``step``, ``steps_total``, drops, rejections."""
        values: Dict[str, object] = {'state': self.state, 'step': self.b,
                                     'steps_total': self.n_steps, 'run': self.run}
        if self.stale:
            values['stale_run'] = self.stale
        for v, last in self.dropped.items():
            values[f'dropped/{self.names[v]}'] = last
        for reason, count in self.rejected.items():
            values[f'rejected/{reason}'] = count
        return values

    def status_line(self) -> Tuple[str, str]:
        """Return the level (``'ok'``, ``'warn'``, ``'error'``) and the text of the status."""
        if self.failure:
            return 'error', self.failure
        rej, dropped = sum(self.rejected.values()), len(self.dropped)
        text = (f'{self.state}: step {self.b}/{self.n_steps}, {self.n_active} trucks'
                + (f', {dropped} dropped' if dropped else '')
                + (f', {rej} messages rejected' if rej else ''))
        return ('warn' if (rej or dropped) else 'ok'), text

    def wall_s(self, now: float) -> float:
        """Wall s from the start to the end of the run (or to ``now``)."""
        if self.t0 is None:
            return 0.0
        return (self.t_end if self.t_end is not None else now) - self.t0

    def round_trips_ms(self) -> np.ndarray:
        """Round trips (ms) of the exchanges made: surface out to the last state in."""
        rt = self.round_trip[1:self.b + 1]
        return rt[np.isfinite(rt)] * 1e3

    def lags_ms(self, exchange_ends: bool = False) -> np.ndarray:
        """Realtime: lag (ms) behind the wall clock of every step (or of each block's last)."""
        if exchange_ends:
            ends = np.unique(np.minimum(np.arange(self.K, self.b + self.K, self.K), self.b))
            lag = self.lag[ends] if self.b else np.zeros(0)
        else:
            lag = self.lag[:self.b + 1]
        return lag[np.isfinite(lag)] * 1e3

    def summary(self, now: float) -> dict:
        """Return the run's figures (the bridge's result file, with the node's own keys)."""
        wall = self.wall_s(now)
        sim = self.b * self.dt
        rate = self.limits.rate
        lag = self.lags_ms()
        return {
            'state': self.state, 'failure': self.failure, 'run': self.run,
            'stale_run': self.stale,
            'steps': int(self.b), 'steps_planned': int(self.n_steps),
            'sim_time_s': sim, 'wall_s': wall,
            'realtime_factor': sim / wall if wall > 0 else float('nan'),
            'round_trip_ms': quantiles(self.round_trips_ms()),
            'steps_exchanged': int(self.steps_exchanged),
            'silent_truck_waits': int(self.waits),
            'lag_ms': quantiles(lag) if rate else None,
            # the lag of each exchange's last step: how far the twin falls behind the wall clock
            'exchange_lag_ms': quantiles(self.lags_ms(exchange_ends=True)) if rate else None,
            # a step of a block is taken when the block's last step is due: K - 1 periods after
            # its own due time by construction
            'late_steps': int(np.sum(lag > self.K * 1e3 * self.dt / rate)) if rate else None,
            'steps_per_exchange': int(self.K),
            'dropped': self.drops(), 'rejected': dict(self.rejected), 'events': list(self.events),
        }

    def drops(self) -> List[dict]:
        """Return the dropped trucks: name, last step whose forces were applied, reason."""
        return [{'truck': self.names[v], 'last_step': last, 'reason': self.drop_reason[v]}
                for v, last in self.dropped.items()]
