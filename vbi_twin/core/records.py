"""
Traffic records in SI units and their physical limits.

A :class:`TrafficRecord` is one vehicle as a weigh-in-motion station reports it, whatever the
feed format (readers in :mod:`vbi_twin.io.traffic`); :func:`check_record` rejects the values
no vehicle on the road can have (:data:`LIMITS`).  Both are re-exported by
:mod:`vbi_twin.core.traffic`, which turns records into vehicles.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Tuple

#: Newtons per pound-force (exact by the definition of the pound and g_n = 9.80665 m/s^2).
LBF_N = 4.4482216152605
#: Metres per foot (exact).
FT_M = 0.3048
#: Metres per second per mile per hour (exact).
MPH_MS = 0.44704
#: Metres per second per kilometre per hour.
KMH_MS = 1.0 / 3.6

#: Physical limits of a record: a value outside ``[low, high]`` (or not finite) cannot come
#: from a vehicle on the road (a sensor or transmission fault), and the record is rejected
#: (reason ``range``).  They are wide on purpose: every vehicle of FHWA classes 1-13 in
#: service, legal or on an overweight permit, passes.  The reason of each bound:
#:
#: ``speed`` 1-200 km/h (m/s): below 1 km/h the vehicle stands on the sensor and no weight is
#: measured; 200 km/h is above the top speed of any vehicle weighed in service (trucks are
#: governed to about 90-130 km/h) and the top of WIM speed ranges.
#: ``axle_load`` 0.5-300 kN per axle: 0.5 kN (112 lb, 51 kg) is below the axle of the lightest
#: motorcycle with its rider (class 1, about 0.8 kN per axle), so a 1-3 lb axle is a fault;
#: 300 kN (67 kips, 30.6 t) is above the heaviest axle lines of heavy-haul modular trailers
#: (about 30 t) and over three times the US legal single axle (20 kips, 89 kN).
#: ``gross`` 1-2000 kN: 1 kN (225 lb, 102 kg) is the lightest motorcycle with rider;
#: 2000 kN (450 kips, 204 t) is 5.6 times the US federal legal gross weight (80 kips); heavier
#: loads move as escorted superloads on more axle lines than a record holds.
#: ``axle_spacing`` 0.5-30 m between consecutive axles: two axles closer than the diameter of
#: the smallest road wheels (about 0.5 m) cannot exist; 30 m is twice the longest spacing of a
#: regular combination (tractor drive axles to the bogie of a 16.2 m, 53 ft, semitrailer).
#: ``wheelbase`` 0-60 m front to rear axle: a one-axle record has 0; the longest vehicles on
#: public roads, triple road trains, are 53.5 m long overall.
#: ``n_axles`` 1-20: the TMG record holds up to 13; 20 leaves room for long permit trucks.
#: ``time`` 0-1e7 s (116 days) from the start of the feed.
#: ``vehicle_class`` 1-13: the FHWA 13-category scheme.
LIMITS = {
    'speed': (1.0 * KMH_MS, 200.0 * KMH_MS),   # m/s
    'axle_load': (0.5e3, 300e3),               # N per axle
    'gross': (1.0e3, 2000e3),                  # N, sum of the axle loads
    'axle_spacing': (0.5, 30.0),               # m between consecutive axles
    'wheelbase': (0.0, 60.0),                  # m front to rear axle
    'n_axles': (1, 20),
    'time': (0.0, 1e7),                        # s from the start of the feed
    'vehicle_class': (1, 13),                  # FHWA classes
}


@dataclass(frozen=True)
class TrafficRecord:
    """
    One vehicle reported by a weigh-in-motion station, in SI units.

    Attributes
    ----------
    time_s : float
        Time (s) from the start of the feed at which the vehicle starts its approach.
    lane : int
        Lane number (1 = first lane).
    speed : float
        Speed (m/s), constant over the corridor.
    direction : int
        +1 drives toward +x (enters over slab 1), -1 toward -x.
    axle_spacings : tuple of float
        Distances (m) between consecutive axles, front to rear (``n_axles - 1`` values).
    axle_loads : tuple of float
        Static axle loads (N), front to rear.
    vehicle_class : int
        FHWA vehicle class 1-13.
    line : int
        Line number of the record in its source (1-based; 0 if not from a file).
    name : str
        Label of the vehicle in outputs (the readers make it unique per feed).

    """

    time_s: float
    lane: int
    speed: float
    direction: int
    axle_spacings: Tuple[float, ...]
    axle_loads: Tuple[float, ...]
    vehicle_class: int
    line: int = 0
    name: str = ''

    def __post_init__(self) -> None:
        object.__setattr__(self, 'axle_spacings', tuple(float(s) for s in self.axle_spacings))
        object.__setattr__(self, 'axle_loads', tuple(float(w) for w in self.axle_loads))
        if not self.name:
            object.__setattr__(self, 'name', f'c{self.vehicle_class}_L{self.line}')

    @property
    def n_axles(self) -> int:
        """Number of axles."""
        return len(self.axle_loads)

    @property
    def gross(self) -> float:
        """Gross vehicle weight (N)."""
        return float(sum(self.axle_loads))

    @property
    def wheelbase(self) -> float:
        """Front-to-rear axle distance (m)."""
        return float(sum(self.axle_spacings))


def check_record(rec: TrafficRecord) -> Optional[Tuple[str, str]]:
    """
    Check a record for impossible values.

    Parameters
    ----------
    rec : TrafficRecord
        The record.

    Returns
    -------
    (reason, detail) or None
        ``reason`` is ``'axles'`` (axle counts inconsistent) or ``'range'`` (a value outside
        :data:`LIMITS`); None when the record is plausible.  Time order is checked by the
        readers, not here.

    """
    def bad(name: str, value: float) -> bool:
        lo, hi = LIMITS[name]
        return not (math.isfinite(value) and lo <= value <= hi)

    n = rec.n_axles
    lo, hi = LIMITS['n_axles']
    if not lo <= n <= hi:
        return 'range', f'{n} axles (allowed {lo}..{hi})'
    if len(rec.axle_spacings) != n - 1:
        return 'axles', f'{n} axle loads but {len(rec.axle_spacings)} spacings'
    if bad('time', rec.time_s):
        return 'range', f'time {rec.time_s!r} s'
    if bad('speed', rec.speed):
        lo, hi = LIMITS['speed']
        return 'range', (f'speed {rec.speed:.6g} m/s ({rec.speed / KMH_MS:.4g} km/h; allowed '
                         f'{lo / KMH_MS:g} to {hi / KMH_MS:g} km/h)')
    if rec.direction not in (1, -1):
        return 'range', f'direction {rec.direction!r}'
    if isinstance(rec.lane, bool) or not isinstance(rec.lane, int) or rec.lane < 1:
        return 'range', f'lane {rec.lane!r}'
    if bad('vehicle_class', rec.vehicle_class) or rec.vehicle_class != int(rec.vehicle_class):
        return 'range', f'vehicle class {rec.vehicle_class!r}'
    for i, w in enumerate(rec.axle_loads):
        if bad('axle_load', w):
            lo, hi = LIMITS['axle_load']
            return 'range', (f'axle {i + 1} load {w:.6g} N (allowed {lo / 1e3:g} to '
                             f'{hi / 1e3:g} kN per axle)')
    if bad('gross', rec.gross):
        lo, hi = LIMITS['gross']
        return 'range', f'gross weight {rec.gross:.6g} N (allowed {lo / 1e3:g} to {hi / 1e3:g} kN)'
    for i, s in enumerate(rec.axle_spacings):
        if bad('axle_spacing', s):
            lo, hi = LIMITS['axle_spacing']
            return 'range', f'spacing {i + 1}-{i + 2} = {s:.6g} m (allowed {lo:g} to {hi:g} m)'
    if bad('wheelbase', rec.wheelbase):
        lo, hi = LIMITS['wheelbase']
        return 'range', f'wheelbase {rec.wheelbase:.6g} m (allowed {lo:g} to {hi:g} m)'
    return None
