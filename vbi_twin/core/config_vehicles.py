"""
Configuration of the vehicles: their axles (sprung masses) and how they cross.

All quantities are SI (REP 103): m, s, kg, N, Pa.  Vertical displacement is positive upward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.parameters import check, check_fields


@dataclass(frozen=True)
class AxleConfig:
    """
    One sprung-mass axle: body ``M_v`` on spring ``k_v`` and damper ``c_v`` over wheel ``m_w``.

    Attributes
    ----------
    offset : float
        Distance (m) behind the front axle, >= 0.
    body_mass : float
        Sprung (body) mass M_v (kg).
    wheel_mass : float
        Unsprung (wheel/axle) mass m_w (kg), 0 allowed.
    stiffness : float
        Suspension stiffness k_v (N/m).
    damping : float
        Suspension damping c_v (N s/m).
    interaction : bool
        False makes the axle a moving constant force (M_v + m_w) g with no interaction.
    tyre_stiffness : float
        Tyre stiffness k_t (N/m); 0 (default): no tyre, the wheel follows the surface
        (no-jump contact).  With a tyre the wheel is a degree of freedom on the tyre spring
        with unilateral contact (:mod:`vbi_twin.core.kernels.tyre`).
    tyre_damping : float
        Tyre damping c_t (N s/m), only with a tyre.

    """

    offset: float = 0.0
    body_mass: float = 1200.0
    wheel_mass: float = 0.0
    stiffness: float = 500e3
    damping: float = 0.0
    interaction: bool = True
    tyre_stiffness: float = 0.0
    tyre_damping: float = 0.0

    def __post_init__(self) -> None:
        check_fields('axle', self, ('offset', 'body_mass', 'wheel_mass'))
        if self.body_mass + self.wheel_mass <= 0.0:
            raise ConfigError('axle.body_mass', self.body_mass,
                              'a positive mass (body + wheel must carry a load)')
        check_fields('axle', self, ('stiffness', 'damping', 'interaction', 'tyre_stiffness',
                                    'tyre_damping'))
        if self.tyre_damping > 0.0 and self.tyre_stiffness == 0.0:
            raise ConfigError('axle.tyre_damping', self.tyre_damping,
                              '0 on an axle without a tyre (set tyre_stiffness first)')
        if self.tyre_stiffness > 0.0 and not self.interaction:
            raise ConfigError('axle.tyre_stiffness', self.tyre_stiffness,
                              '0 on a moving-force axle (interaction: false has no wheel '
                              'to put on a tyre)')

    @property
    def tyred(self) -> bool:
        """Whether the wheel rides on a tyre (unilateral contact) instead of the surface."""
        return self.tyre_stiffness > 0.0

    @property
    def mass(self) -> float:
        """Total axle mass M_v + m_w (kg)."""
        return self.body_mass + self.wheel_mass


#: Keys of a custom rigid-body vehicle's bodies and hinges (``model: custom``).
CUSTOM_KEYS = ('body_masses', 'body_inertias', 'body_positions', 'body_fronts', 'body_rears',
               'hinges', 'axle_bodies')
#: Keys of the walking beams of a rigid-body vehicle (:mod:`vbi_twin.core.vehicle_models.beams`).
BEAM_KEYS = ('beam_axles', 'beam_pivots', 'beam_masses', 'beam_inertias', 'beam_stiffness',
             'beam_damping')
#: Models that take walking beams.
BEAM_MODELS = ('rigid_truck', 'tractor_semitrailer', 'custom')


@dataclass(frozen=True)
class VehicleConfig:
    """
    A vehicle crossing the corridor at constant speed.

    Attributes
    ----------
    preset : str
        ``'hl93'`` (paper Table 3), ``'class9'`` (an FHWA class 9 2S3 tractor-semitrailer,
        ``docs/vehicles.md``), ``'sprung_mass'`` (one axle from ``axles``),
        ``'moving_force'`` (axles without interaction) or ``'custom'`` (``axles`` as given).
    speed : float
        Speed (m/s), > 0.  (100 km/h = 27.78 m/s.)
    entry_time : float
        Time (s) at which the vehicle starts moving from its start position.
    direction : int
        +1 drives toward +x (enters over slab 1), -1 toward -x (enters over slab 2).
    start_gap : float
        Distance (m) of rigid road between the front axle at entry and the corridor end.
    axles : tuple of AxleConfig
        Axles for ``sprung_mass``, ``moving_force`` and ``custom``; ignored for ``hl93`` and
        ``class9``.
    name : str
        Label used in outputs and topics.
    tyres : bool
        Put every axle on a tyre: axles without ``tyre_stiffness`` get the typical tyre of
        their role (:func:`vbi_twin.core.vehicles.vehicle_axles`).
    model : str
        ``'sprung_mass'`` (independent axles, default), ``'quarter_car'`` (every axle a body
        on its suspension over a wheel on a tyre), ``'rigid_truck'`` (one body, bounce and
        pitch) or ``'tractor_semitrailer'`` (two bodies joined at the fifth wheel); the
        rigid-body models keep the axles' static loads (``docs/vehicles.md``).
    hinge : float or None
        Fifth-wheel offset behind the front axle (m); None: the centre of the drive group.
    kingpin_share : float
        Share of the drive group's body load carried by the kingpin (0, 1).
    pitch_radius : float or None
        Pitch radius of gyration over body length; None: body loads lumped at the axles.
    body_masses, body_inertias, body_positions, body_fronts, body_rears : tuple of float
        ``model: custom`` (:mod:`vbi_twin.core.vehicle_models.custom`): per body, front to
        rear, its mass (kg), pitch inertia about its centre of mass (kg m^2), centre of mass,
        front end and rear end (m behind the front axle).  ``body_inertias`` also sets the
        pitch inertias of ``rigid_truck`` (1) and ``tractor_semitrailer`` (2) bodies built
        from the axles (instead of ``pitch_radius`` or the lumped ones).
    hinges : tuple of float
        ``model: custom``: the hinge joining body ``i`` to body ``i + 1`` (m behind the front
        axle), one per pair of bodies.
    axle_bodies : tuple of int
        ``model: custom``: the body carrying each axle.
    beam_axles : tuple of int
        Walking beams (models ``rigid_truck``, ``tractor_semitrailer``, ``custom``;
        :mod:`vbi_twin.core.vehicle_models.beams`): the two consecutive axle indices (from 0,
        front first) of each beam, flat (``[1, 2, 3, 4]``: two beams).
    beam_pivots : tuple of float
        Pivot of each beam (m behind the front axle), strictly between its axles; empty:
        midway.
    beam_masses, beam_inertias : tuple of float
        Mass (kg) and pitch inertia about the pivot (kg m^2) of each beam, > 0.
    beam_stiffness, beam_damping : tuple of float
        The suspension of each beam's group (N/m, N s/m) between the body and the pivot;
        empty: the sum of its axles' ``stiffness`` / ``damping``.

    """

    preset: str = 'hl93'
    speed: float = 100.0 / 3.6
    entry_time: float = 0.0
    direction: int = 1
    start_gap: float = 5.0
    axles: Tuple[AxleConfig, ...] = ()
    name: str = 'truck'
    tyres: bool = False
    model: str = 'sprung_mass'
    hinge: Optional[float] = None
    kingpin_share: float = 0.5
    pitch_radius: Optional[float] = None
    body_masses: Tuple[float, ...] = ()
    body_inertias: Tuple[float, ...] = ()
    body_positions: Tuple[float, ...] = ()
    body_fronts: Tuple[float, ...] = ()
    body_rears: Tuple[float, ...] = ()
    hinges: Tuple[float, ...] = ()
    axle_bodies: Tuple[int, ...] = ()
    beam_axles: Tuple[int, ...] = ()
    beam_pivots: Tuple[float, ...] = ()
    beam_masses: Tuple[float, ...] = ()
    beam_inertias: Tuple[float, ...] = ()
    beam_stiffness: Tuple[float, ...] = ()
    beam_damping: Tuple[float, ...] = ()

    def __post_init__(self) -> None:
        check_fields('vehicle', self, ('preset', 'speed', 'entry_time', 'tyres', 'model',
                                       'hinge', 'kingpin_share', 'pitch_radius'))
        if isinstance(self.direction, bool) or self.direction not in (1, -1):
            raise ConfigError('vehicle.direction', self.direction, '+1 or -1')
        check('vehicle.start_gap', self.start_gap)
        if not isinstance(self.axles, (tuple, list)) \
                or not all(isinstance(a, AxleConfig) for a in self.axles):
            raise ConfigError('vehicle.axles', self.axles, 'a list of axles')
        if self.preset not in ('hl93', 'class9') and not self.axles:
            raise ConfigError('vehicle.axles', self.axles,
                              f'at least one axle for preset {self.preset!r}')
        object.__setattr__(self, 'axles', tuple(self.axles))
        if self.preset == 'moving_force' and (self.tyres or any(a.tyred for a in self.axles)):
            raise ConfigError('vehicle.tyres' if self.tyres else 'vehicle.axles.tyre_stiffness',
                              True if self.tyres else [a.tyre_stiffness for a in self.axles],
                              'no tyre for preset moving_force (its axles are moving forces '
                              'without a wheel)')
        if self.preset == 'class9' and self.model == 'tractor_semitrailer':
            for key, unset in (('hinge', None), ('kingpin_share', 0.5), ('pitch_radius', None),
                               ('body_inertias', ())):
                if getattr(self, key) != unset:
                    raise ConfigError(f'vehicle.{key}', getattr(self, key),
                                      f'{unset} for preset class9 with model '
                                      'tractor_semitrailer (its bodies and hinge are the '
                                      "preset's)")
        if self.model != 'sprung_mass' and self.preset == 'moving_force':
            raise ConfigError('vehicle.model', self.model,
                              'sprung_mass for preset moving_force (no suspension)')
        for key in CUSTOM_KEYS:
            value = getattr(self, key)
            if isinstance(value, list):
                object.__setattr__(self, key, tuple(value))
            if getattr(self, key):
                check(f'vehicle.{key}', getattr(self, key))
        if self.model == 'custom':
            from vbi_twin.core.vehicle_models.custom import check_custom
            check_custom(self)
        else:
            self._check_built_inertias()
        self._check_beams()

    def _check_built_inertias(self) -> None:
        """Refuse custom keys on other models (``body_inertias``: rigid_truck, semitrailer)."""
        built = self.model in ('rigid_truck', 'tractor_semitrailer')
        key = next((k for k in CUSTOM_KEYS if getattr(self, k)
                    and not (k == 'body_inertias' and built)), None)
        if key is not None:
            raise ConfigError(f'vehicle.{key}', getattr(self, key),
                              'unset unless model is custom'
                              + (' (body_inertias: custom, rigid_truck or tractor_semitrailer)'
                                 if key == 'body_inertias' else ''))
        if self.body_inertias:
            if self.pitch_radius is not None:
                raise ConfigError('vehicle.body_inertias', self.body_inertias,
                                  'unset with pitch_radius (both give the pitch inertias)')
            nb = 1 if self.model == 'rigid_truck' else 2
            if len(self.body_inertias) != nb:
                raise ConfigError('vehicle.body_inertias', self.body_inertias,
                                  f'{nb} inertia(s), one per body of model {self.model}')

    def _check_beams(self) -> None:
        """Refuse walking beams that no model of this vehicle holds (their keys named)."""
        for key in BEAM_KEYS:
            value = getattr(self, key)
            if isinstance(value, list):
                object.__setattr__(self, key, tuple(value))
            if getattr(self, key):
                check(f'vehicle.{key}', getattr(self, key))
        if not self.beam_axles:
            key = next((k for k in BEAM_KEYS if getattr(self, k)), None)
            if key is not None:
                raise ConfigError(f'vehicle.{key}', getattr(self, key),
                                  'unset without walking beams (beam_axles)')
            return
        if self.model not in BEAM_MODELS:
            raise ConfigError('vehicle.beam_axles', self.beam_axles,
                              f'unset for model {self.model} (walking beams need a rigid-body '
                              f'model: {", ".join(BEAM_MODELS)})')
        from vbi_twin.core.vehicle_models import of_vehicle
        from vbi_twin.core.vehicles import vehicle_axles
        of_vehicle(self, vehicle_axles(self))     # the model's checks (statics, bodies)
