"""
Traffic records and the rule that turns a weighed vehicle into a sprung-mass vehicle.

A :class:`TrafficRecord` (defined with its physical limits in :mod:`vbi_twin.core.records`) is
one vehicle as a weigh-in-motion (WIM) station reports it, in SI units, whatever the file
format it came from (see :mod:`vbi_twin.io.traffic` for the readers).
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

With ``model='rigid'`` (``--vehicle-model rigid`` of the feeds) the axles go on rigid bodies
by FHWA class (:func:`rigid_model_of`): single units (1-7) as one body on the axles above
(lumped pitch inertia: no rigid single-unit preset is sourced), single-trailer trucks (8-10)
as a tractor and a semitrailer hinged at the centre of the drive group, their axles from the
roles of the class 9 (2S3) preset (:data:`CLASS9_PRESET`: the same three dimensionless numbers
of that preset's steer, drive and mean trailer axle) and their pitch inertias scaled from the
preset's by mass and length squared (:mod:`vbi_twin.core.vehicle_models.scaling`); classes
that no rule builds (multi-trailer 11-13, single-trailer records without a trailer group)
raise the :class:`~vbi_twin.core.errors.ConfigError` that the feeds count and skip.  Each axle
still carries the record's load, so the static axle loads stay the record's.

Entry: ``entry_time = record.time_s - t0``, ``speed = record.speed``, ``direction =
record.direction`` (the readers derive it from the lane, see :mod:`vbi_twin.io.traffic`); the
front axle starts ``start_gap`` before its corridor end, as for every vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import logging
import math
from typing import Callable, Dict, Iterable, Iterator, Mapping, Optional, Tuple

from vbi_twin.core.config import AxleConfig, VehicleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.records import (check_record, FT_M, KMH_MS, LBF_N, LIMITS, MPH_MS,
                                   TrafficRecord)
from vbi_twin.core.vehicles import HL93_AXLES, vehicle_axles

_LOG = logging.getLogger(__name__)

__all__ = ['axle_roles', 'check_record', 'CLASS9_PRESET', 'CLASS_PRESETS', 'ClassPreset', 'FT_M',
           'GROUP_SPACING',
           'HL93_ROLES', 'KMH_MS', 'LBF_N', 'LIMITS', 'MPH_MS', 'record_to_vehicle',
           'rigid_model_of', 'RoleParams', 'TrafficRecord', 'VEHICLE_MODELS',
           'vehicles_from_records']

#: Largest spacing (m) between consecutive axles of one group (96 in).
GROUP_SPACING = 96 * 0.0254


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


def _class9_preset() -> ClassPreset:
    from vbi_twin.core.vehicle_models.scaling import role_axles
    axles = role_axles()
    return ClassPreset('single-trailer trucks scaled from the class 9 (2S3) preset',
                       *(RoleParams.from_axle(axles[r]) for r in ('steer', 'drive', 'trailer')))


#: Roles of the rigid-body rule of classes 8-10: the class 9 (2S3) preset's axles
#: (:mod:`vbi_twin.core.vehicle_models.scaling`).
CLASS9_PRESET = _class9_preset()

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
                      interaction: bool = True, model: str = 'sprung',
                      walking_beams: Optional[Tuple[float, float]] = None) -> VehicleConfig:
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
    model : str
        ``'sprung'``: independent sprung masses; ``'rigid'``: rigid bodies by the class rule
        of :func:`rigid_model_of`, classes 8-10 with the class 9 preset's role suspensions
        and scaled pitch inertias (module docstring; the same static axle loads; with custom
        ``presets`` by the axle roles alone).
    walking_beams : (float, float), optional
        ``(mass kg, pitch inertia kg m^2)`` of a walking beam under every tandem (two-axle
        drive or trailer group) of a single-trailer truck (classes 8-10) built as rigid bodies
        (:func:`vbi_twin.core.vehicle_models.scaling.tandem_beams`; the static axle loads
        stay the record's); None: no beams.

    Raises
    ------
    ConfigError
        For a class without a preset, a value the configuration does not allow, or (``model:
        rigid``) axles that no rigid-body rule can build.

    """
    presets = CLASS_PRESETS if presets is None else presets
    if rec.vehicle_class not in presets:
        raise ConfigError('record.vehicle_class', rec.vehicle_class,
                          'a class with a preset: ' + ', '.join(str(c) for c in sorted(presets)))
    scaled = (model == 'rigid' and interaction and presets is CLASS_PRESETS
              and rec.vehicle_class in SINGLE_TRAILER_CLASSES)
    preset = CLASS9_PRESET if scaled else presets[rec.vehicle_class]
    roles = axle_roles(rec.axle_spacings)
    offsets = [0.0]
    for s in rec.axle_spacings:
        offsets.append(offsets[-1] + s)
    axles = tuple(preset.role(r).axle(w, off, gravity, interaction)
                  for r, w, off in zip(roles, rec.axle_loads, offsets))
    if model not in VEHICLE_MODELS:
        raise ConfigError('vehicle_model', model, ' or '.join(repr(m) for m in VEHICLE_MODELS))
    kind = ('sprung_mass' if model == 'sprung' or not interaction
            else rigid_model_of(roles, rec.vehicle_class if presets is CLASS_PRESETS else None))
    v = VehicleConfig(preset='custom', speed=rec.speed, entry_time=rec.time_s - t0,
                      direction=rec.direction, start_gap=start_gap, axles=axles,
                      name=rec.name, model=kind)
    if kind == 'sprung_mass':
        return v
    from vbi_twin.core.vehicle_models import build, of_vehicle, scaling
    build(kind, axles)          # refuse what no rule can build (a counted, skipped record)
    if not (scaled and kind == 'tractor_semitrailer'):
        return v
    if walking_beams is not None:
        v = replace(v, **scaling.tandem_beams(axles, roles, *walking_beams))
    return replace(v, body_inertias=scaling.scaled_inertias(of_vehicle(v, vehicle_axles(v))))


#: Vehicle models of a feed's records (``--vehicle-model``, the truck node's
#: ``traffic_vehicle_model``): independent sprung masses or rigid bodies by class.
VEHICLE_MODELS = ('sprung', 'rigid')
#: The default of :data:`VEHICLE_MODELS`.
DEFAULT_VEHICLE_MODEL = 'sprung'
#: FHWA classes built as one rigid body (single units, buses, light vehicles).
SINGLE_UNIT_CLASSES = frozenset(range(1, 8))
#: FHWA classes built as a tractor and a semitrailer (single-trailer trucks).
SINGLE_TRAILER_CLASSES = frozenset((8, 9, 10))


def rigid_model_of(roles: Tuple[str, ...], vehicle_class: Optional[int] = None) -> str:
    """
    Return the rigid-body model of a vehicle by its FHWA class and axle roles.

    Parameters
    ----------
    roles : tuple of str
        The axle roles (:func:`axle_roles`).
    vehicle_class : int, optional
        FHWA class.  Single units (1-7): ``'rigid_truck'``; single-trailer trucks (8-10):
        ``'tractor_semitrailer'`` (a steer axle, a drive group and a trailer group are
        needed; hinge at the centre of the drive group); multi-trailer trucks (11-13) are
        refused (more than one articulation).  None, or a class of a custom preset table:
        by the roles alone (steer, drive and trailer axles: ``'tractor_semitrailer'``).
        A single axle stays ``'sprung_mass'``.

    Raises
    ------
    ConfigError
        For a record that no class rule can build (``record.vehicle_class``).

    """
    if len(roles) < 2:
        return 'sprung_mass'
    articulated = 'trailer' in roles and 'drive' in roles
    if vehicle_class in SINGLE_UNIT_CLASSES:
        return 'rigid_truck'
    if vehicle_class in SINGLE_TRAILER_CLASSES:
        if not articulated:
            raise ConfigError('record.vehicle_class', vehicle_class,
                              'axle groups of a single-trailer truck for the rigid-body rule '
                              f'(a steer axle, a drive group and a trailer group; the spacings '
                              f'give the groups {"-".join(r[0] for r in roles)})')
        return 'tractor_semitrailer'
    if vehicle_class is not None and 11 <= vehicle_class <= 13:
        raise ConfigError('record.vehicle_class', vehicle_class,
                          'a class the rigid-body rule builds (1-7 single units, 8-10 '
                          'tractor-semitrailers; multi-trailer trucks have several '
                          'articulations: use --vehicle-model sprung)')
    return 'tractor_semitrailer' if articulated else 'rigid_truck'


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
