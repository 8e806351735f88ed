"""
Traffic records and the rule that turns a weighed vehicle into a sprung-mass vehicle.

A :class:`TrafficRecord` is one vehicle as a weigh-in-motion (WIM) station reports it, in SI
units, whatever the file format it came from (see :mod:`vbi_twin.io.traffic` for the readers).
:func:`record_to_vehicle` makes a :class:`~vbi_twin.core.config.VehicleConfig` with
``preset='custom'`` from it by the rule below, so that every weighed vehicle crosses the twin
with its own axles, loads and speed.

The record-to-vehicle rule
--------------------------
Every axle ``i`` with static load ``W_i`` (N) becomes one sprung mass (body ``M_v`` on spring
``k_v`` and damper ``c_v`` over wheel ``m_w``) whose total mass carries the load,
``M_v + m_w = W_i / g``.  The suspension is taken from the HL93 axle of the same *role* (paper
Table 3, :data:`vbi_twin.core.vehicles.HL93_AXLES`), scaled with the load so that three
dimensionless numbers of that HL93 axle are kept:

- wheel-mass fraction ``mu = m_w / (M_v + m_w)``: ``m_w = mu W_i / g``,
  ``M_v = (1 - mu) W_i / g``;
- body bounce frequency ``f = sqrt(k_v / M_v) / 2 pi``: ``k_v = M_v (2 pi f)^2``;
- damping ratio ``zeta = c_v / (2 sqrt(k_v M_v))``: ``c_v = 2 zeta sqrt(k_v M_v)``.

The three HL93 roles give (computed from Table 3, :data:`HL93_ROLES`):

======== ============ ========= ======= ========
role     HL93 axle    f (Hz)    zeta    mu
======== ============ ========= ======= ========
steer    front (1)    1.534     0.0435  0.1580
drive    middle (2)   1.853     0.0241  0.0544
trailer  rear (3)     1.885     0.0216  0.0444
======== ============ ========= ======= ========

Roles come from the axle groups: an axle no more than :data:`GROUP_SPACING` = 2.4384 m (96 in,
the upper bound of a tandem axle in 23 CFR 658.5) behind the previous one belongs to that
axle's group.  Group 0 (the front axle and any axle grouped with it) is *steer*, group 1 is
*drive*, every later group is *trailer*.  An HL93 record (3 axles, 4.3 m apart, loads equal to
Table 3's masses times g) therefore gets back exactly the HL93 preset.

Per FHWA vehicle class (:data:`CLASS_PRESETS`, classes 1-13): buses and trucks (4-13) use the
roles above; motorcycles, passenger cars and light four-tyre single units (1-3) use the steer
role for every axle (light single-tyre axles, whose closest HL93 analogue is the front axle).

Entry: ``entry_time = record.time_s - t0``, ``speed = record.speed``, ``direction =
record.direction`` (the readers derive it from the lane, see :mod:`vbi_twin.io.traffic`); the
front axle starts ``start_gap`` before its corridor end, as for every vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass
import logging
import math
from typing import Callable, Dict, Iterable, Iterator, Mapping, Optional, Tuple

from vbi_twin.core.config import AxleConfig, VehicleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.vehicles import HL93_AXLES

_LOG = logging.getLogger(__name__)

#: Newtons per pound-force (exact by the definition of the pound and g_n = 9.80665 m/s^2).
LBF_N = 4.4482216152605
#: Metres per foot (exact).
FT_M = 0.3048
#: Metres per second per mile per hour (exact).
MPH_MS = 0.44704
#: Metres per second per kilometre per hour.
KMH_MS = 1.0 / 3.6

#: Largest spacing (m) between consecutive axles of one group (96 in).
GROUP_SPACING = 96 * 0.0254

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


@dataclass(frozen=True)
class RoleParams:
    """
    Dimensionless suspension of one axle role.

    Attributes
    ----------
    frequency : float
        Body bounce frequency ``sqrt(k_v / M_v) / 2 pi`` (Hz).
    damping_ratio : float
        ``c_v / (2 sqrt(k_v M_v))``.
    wheel_fraction : float
        ``m_w / (M_v + m_w)``, in [0, 1).

    """

    frequency: float
    damping_ratio: float
    wheel_fraction: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.frequency) and 0.0 < self.frequency <= 50.0):
            raise ConfigError('role.frequency', self.frequency, 'a number in (0, 50] Hz')
        if not (math.isfinite(self.damping_ratio) and 0.0 <= self.damping_ratio <= 2.0):
            raise ConfigError('role.damping_ratio', self.damping_ratio, 'a number in [0, 2]')
        if not (math.isfinite(self.wheel_fraction) and 0.0 <= self.wheel_fraction < 1.0):
            raise ConfigError('role.wheel_fraction', self.wheel_fraction, 'a number in [0, 1)')

    @classmethod
    def from_axle(cls, a: AxleConfig) -> 'RoleParams':
        """Dimensionless numbers of a sprung-mass axle."""
        return cls(math.sqrt(a.stiffness / a.body_mass) / (2.0 * math.pi),
                   a.damping / (2.0 * math.sqrt(a.stiffness * a.body_mass)),
                   a.wheel_mass / a.mass)

    def axle(self, load: float, offset: float, gravity: float,
             interaction: bool = True) -> AxleConfig:
        """Sprung-mass axle carrying the static ``load`` (N) at ``offset`` (m)."""
        mass = load / gravity
        wheel = self.wheel_fraction * mass
        body = mass - wheel
        k = body * (2.0 * math.pi * self.frequency) ** 2
        c = 2.0 * self.damping_ratio * math.sqrt(k * body)
        return AxleConfig(offset=offset, body_mass=body, wheel_mass=wheel, stiffness=k,
                          damping=c, interaction=interaction)


#: The three HL93 axles of paper Table 3 as roles.
HL93_ROLES: Dict[str, RoleParams] = {
    'steer': RoleParams.from_axle(HL93_AXLES[0]),
    'drive': RoleParams.from_axle(HL93_AXLES[1]),
    'trailer': RoleParams.from_axle(HL93_AXLES[2]),
}


@dataclass(frozen=True)
class ClassPreset:
    """
    Suspension preset of one FHWA vehicle class: the parameters of each axle role.

    Attributes
    ----------
    name : str
        Short description of the class.
    steer, drive, trailer : RoleParams
        Parameters of the axles of group 0, group 1 and the later groups.

    """

    name: str
    steer: RoleParams
    drive: RoleParams
    trailer: RoleParams

    def role(self, role: str) -> RoleParams:
        """Parameters of ``role`` ('steer', 'drive' or 'trailer')."""
        return getattr(self, role)


def _heavy(name: str) -> ClassPreset:
    return ClassPreset(name, HL93_ROLES['steer'], HL93_ROLES['drive'], HL93_ROLES['trailer'])


def _light(name: str) -> ClassPreset:
    s = HL93_ROLES['steer']
    return ClassPreset(name, s, s, s)


#: Presets of FHWA vehicle classes 1-13 (FHWA 13-category scheme).
CLASS_PRESETS: Dict[int, ClassPreset] = {
    1: _light('motorcycles'),
    2: _light('passenger cars'),
    3: _light('other two-axle, four-tire single-unit vehicles'),
    4: _heavy('buses'),
    5: _heavy('two-axle, six-tire single-unit trucks'),
    6: _heavy('three-axle single-unit trucks'),
    7: _heavy('four or more axle single-unit trucks'),
    8: _heavy('four or fewer axle single-trailer trucks'),
    9: _heavy('five-axle single-trailer trucks'),
    10: _heavy('six or more axle single-trailer trucks'),
    11: _heavy('five or fewer axle multi-trailer trucks'),
    12: _heavy('six-axle multi-trailer trucks'),
    13: _heavy('seven or more axle multi-trailer trucks'),
}


def axle_roles(spacings: Tuple[float, ...], group_spacing: float = GROUP_SPACING
               ) -> Tuple[str, ...]:
    """
    Role of every axle from the axle spacings (m), front to rear.

    Parameters
    ----------
    spacings : tuple of float
        Distances between consecutive axles (m).
    group_spacing : float
        Largest spacing (m) inside one axle group.

    Returns
    -------
    tuple of str
        'steer' for group 0, 'drive' for group 1, 'trailer' for later groups.

    """
    group = 0
    roles = ['steer']
    for s in spacings:
        if s > group_spacing:
            group += 1
        roles.append(('steer', 'drive', 'trailer')[min(group, 2)])
    return tuple(roles)


def record_to_vehicle(rec: TrafficRecord, *, t0: float = 0.0, start_gap: float = 5.0,
                      gravity: float = 9.81,
                      presets: Optional[Mapping[int, ClassPreset]] = None,
                      interaction: bool = True) -> VehicleConfig:
    """
    Turn a traffic record into a sprung-mass vehicle (the rule of the module docstring).

    Parameters
    ----------
    rec : TrafficRecord
        The record (SI units).
    t0 : float
        Feed time (s) that becomes t = 0 of the simulation.
    start_gap : float
        Rigid road (m) between the front axle at entry and the corridor end.
    gravity : float
        g (m/s^2) that turns the loads into masses (use the solver's, so that the static
        loads of the fleet equal the record's loads).
    presets : mapping of int to ClassPreset, optional
        Class presets; default :data:`CLASS_PRESETS`.
    interaction : bool
        False makes every axle a moving constant force.

    Raises
    ------
    ConfigError
        For a class without a preset or a value the configuration does not allow.

    """
    presets = CLASS_PRESETS if presets is None else presets
    if rec.vehicle_class not in presets:
        raise ConfigError('record.vehicle_class', rec.vehicle_class,
                          'a class with a preset: ' + ', '.join(str(c) for c in sorted(presets)))
    preset = presets[rec.vehicle_class]
    roles = axle_roles(rec.axle_spacings)
    offsets = [0.0]
    for s in rec.axle_spacings:
        offsets.append(offsets[-1] + s)
    axles = tuple(preset.role(r).axle(w, off, gravity, interaction)
                  for r, w, off in zip(roles, rec.axle_loads, offsets))
    return VehicleConfig(preset='custom', speed=rec.speed, entry_time=rec.time_s - t0,
                         direction=rec.direction, start_gap=start_gap, axles=axles,
                         name=rec.name)


def vehicles_from_records(records: Iterable[TrafficRecord], *,
                          on_error: Optional[Callable[[TrafficRecord, ConfigError], None]] = None,
                          **options: object) -> Iterator[VehicleConfig]:
    """
    Turn a stream of records into a stream of vehicles with :func:`record_to_vehicle`.

    Parameters
    ----------
    records : iterable of TrafficRecord
        The records (e.g. a reader of :mod:`vbi_twin.io.traffic`).
    on_error : callable, optional
        Called with the record and the error when a record cannot become a vehicle (it is
        skipped and logged either way).
    **options
        Keyword arguments of :func:`record_to_vehicle`.

    """
    for rec in records:
        try:
            yield record_to_vehicle(rec, **options)
        except ConfigError as exc:
            _LOG.warning('record of line %d skipped: %s', rec.line, exc)
            if on_error is not None:
                on_error(rec, exc)
