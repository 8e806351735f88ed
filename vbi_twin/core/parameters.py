"""
One table of the twin's parameters: unit, kind, bounds, choices and description of each key.

The table feeds the checks of the configuration dataclasses (:mod:`vbi_twin.core.config`), the
``vbi-twin config`` listing (:mod:`vbi_twin.io.describe`) and the ROS parameter descriptors of
the nodes (:mod:`vbi_twin.nodes.params`).  Keys are the dotted configuration keys; the fields of
a vehicle are under ``vehicle.`` and those of an axle under ``axle.``.

The bounds are physical limits with a wide margin: a value outside them is not a bridge, a soil
or a truck (or it would overflow the derived quantities such as ``E I``, ``rho A`` and the
foundation constants).  All quantities are SI: m, s, kg, N, Pa.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, Optional, Sequence, Tuple

from vbi_twin.core.errors import ConfigError


@dataclass(frozen=True)
class Param:
    """
    One parameter: what it is and which values it takes.

    Attributes
    ----------
    key : str
        Dotted key (``deck.span``, ``vehicle.speed``, ``axle.body_mass``).
    unit : str
        SI unit, ``-`` for none.
    kind : str
        ``'float'``, ``'int'``, ``'choice'`` (one of ``choices``), ``'bool'``, ``'text'``,
        ``'floats'`` or ``'ints'`` (``count`` numbers, each within the bounds), ``'pairs'``
        (a list of number pairs, each number within the bounds).
    lo, hi : float, optional
        Bounds (None: unbounded on that side).
    lo_open, hi_open : bool
        Whether the bound itself is excluded.
    choices : tuple
        The allowed values of a ``'choice'``.
    optional : bool
        Whether ``None`` (unset) is allowed.
    count : int
        Number of entries of a ``'floats'`` / ``'ints'`` parameter.
    note : str
        What the bounds do not say (appended to the allowed values).
    description : str
        What the parameter is.

    """

    key: str
    unit: str
    kind: str
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    hi_open: bool = False
    choices: Tuple[Any, ...] = ()
    optional: bool = False
    count: int = 0
    note: str = ''
    description: str = ''

    @property
    def numeric(self) -> bool:
        """Whether the values are numbers (or lists of numbers)."""
        return self.kind in ('float', 'int', 'floats', 'ints', 'pairs')

    def interval(self) -> str:
        """Return the bounds as an interval, e.g. ``(0, 1e12]``."""
        left = '(' if self.lo_open or self.lo is None else '['
        right = ')' if self.hi_open or self.hi is None else ']'
        lo = '-inf' if self.lo is None else f'{self.lo:g}'
        hi = 'inf' if self.hi is None else f'{self.hi:g}'
        return f'{left}{lo}, {hi}{right}'

    def allowed(self) -> str:
        """Return the allowed values as text (the ``allowed`` column of ``vbi-twin config``)."""
        if self.kind == 'choice':
            text = ' | '.join(f'{c:+d}' if isinstance(c, int) else str(c) for c in self.choices)
        elif self.kind == 'bool':
            text = 'true | false'
        elif self.kind == 'text':
            text = 'text'
        elif self.kind == 'int':
            text = f'integer in {self.interval()}'
        elif self.kind == 'floats':
            text = f'{self.count or "a list of"} numbers in {self.interval()}'
        elif self.kind == 'ints':
            text = f'{self.count or "a list of"} integers in {self.interval()}'
        elif self.kind == 'pairs':
            text = f'pairs of numbers in {self.interval()}'
        else:
            text = self.interval()
        if self.optional and self.note.startswith('unset'):
            return f'{text} or {self.note}'
        if self.optional:
            text += ' or unset'
        return f'{text}; {self.note}' if self.note else text

    def check(self, value: Any, key: Optional[str] = None) -> None:
        """
        Raise :class:`ConfigError` (naming ``key``, default ``self.key``) unless value fits.

        Lists (``'floats'``, ``'ints'``) must have ``count`` entries (any number with
        ``count`` 0), each within the bounds.
        """
        key = key or self.key
        if value is None and self.optional:
            return
        if self.kind == 'choice':
            if isinstance(value, bool) or value not in self.choices:
                raise ConfigError(key, value, 'one of ' + ', '.join(repr(c)
                                                                    for c in self.choices))
        elif self.kind == 'bool':
            if not isinstance(value, bool):
                raise ConfigError(key, value, 'true or false')
        elif self.kind == 'text':
            if not isinstance(value, str):
                raise ConfigError(key, value, 'a text')
        elif self.kind in ('floats', 'ints'):
            if not isinstance(value, (tuple, list)) or (self.count and len(value) != self.count):
                n = f'{self.count} ' if self.count else ''
                raise ConfigError(key, value, f'a list of {n}'
                                  + ('numbers' if self.kind == 'floats' else 'integers'))
            for item in value:
                self._check_number(key, item, self.kind == 'ints')
        elif self.kind == 'pairs':
            if not isinstance(value, (tuple, list)) or not all(
                    isinstance(p, (tuple, list)) and len(p) == 2 for p in value):
                raise ConfigError(key, value, 'a list of pairs [[a, b], ...]')
            for pair in value:
                for item in pair:
                    self._check_number(key, item, False)
        else:
            self._check_number(key, value, self.kind == 'int')

    def _check_number(self, key: str, value: Any, integer: bool) -> None:
        what = 'an integer' if integer else 'a number'
        if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
            raise ConfigError(key, value, what)
        if not math.isfinite(value):
            raise ConfigError(key, value, 'a finite number')
        bad = False
        if self.lo is not None:
            bad |= value <= self.lo if self.lo_open else value < self.lo
        if self.hi is not None:
            bad |= value >= self.hi if self.hi_open else value > self.hi
        if bad:
            raise ConfigError(key, value, f'{what} in {self.interval()}')


def _p(key: str, unit: str, kind: str = 'float', lo: Optional[float] = None,
       hi: Optional[float] = None, **kw: Any) -> Param:
    return Param(key, unit, kind, lo, hi, **kw)


#: Every parameter of the configuration, in the order of the dataclasses.
PARAMETERS: Tuple[Param, ...] = (
    # deck: concrete, steel, timber or composite girders, from a lab strip to a long span
    _p('deck.span', 'm', lo=1.0, hi=1000.0, description='span length L'),
    _p('deck.area', 'm^2', lo=1e-4, hi=1e3, description='cross-section area A'),
    _p('deck.inertia', 'm^4', lo=1e-12, hi=1e5, description='second moment of area I'),
    _p('deck.modulus', 'Pa', lo=1e6, hi=1e13, description="Young's modulus E"),
    _p('deck.density', 'kg/m^3', lo=10.0, hi=1e5, description='mass density rho (rho A per m)'),
    _p('deck.n_elements', '-', 'int', 2, 2000, note='even (a node at midspan)',
       description='frame elements of the deck'),
    _p('deck.section_depth', 'm', lo=0.0, hi=100.0, lo_open=True, optional=True,
       note='unset: no deck strain sensors', description='depth of the deck section (strain)'),
    _p('deck.neutral_axis', 'm', lo=0.0, hi=100.0, optional=True,
       note='unset: section_depth / 2; <= section_depth',
       description='neutral axis above the bottom fibre (strain)'),
    # approach slabs
    _p('slab.length', 'm', lo=0.0, hi=100.0, note='0 = no approach slab',
       description='slab length'),
    _p('slab.thickness', 'm', lo=1e-3, hi=10.0, description='slab depth h'),
    _p('slab.width', 'm', lo=0.01, hi=100.0, description='slab width b'),
    _p('slab.modulus', 'Pa', lo=1e6, hi=1e13, description="Young's modulus of the slab"),
    _p('slab.density', 'kg/m^3', lo=10.0, hi=1e5, description='mass density of the slab'),
    _p('slab.poisson', '-', lo=-1.0, hi=0.5, lo_open=True, hi_open=True,
       description="Poisson's ratio (Timoshenko shear modulus)"),
    _p('slab.n_elements', '-', 'int', 1, 2000, description='elements per slab'),
    _p('slab.theory', '-', 'choice', choices=('euler', 'timoshenko'),
       description='beam theory of the slab'),
    _p('slab.shear_coefficient', '-', lo=0.0, hi=2.0, lo_open=True,
       description='Timoshenko shear coefficient kappa'),
    _p('slab.faulting', 'm', lo=-1.0, hi=1.0, note='slab lower +; needs solver.patch_length > 0',
       description='step between slab and deck at the abutment joint'),
    _p('slab.neutral_axis', 'm', lo=0.0, hi=10.0, optional=True,
       note='unset: thickness / 2; <= thickness',
       description='neutral axis above the bottom fibre (strain)'),
    # soil: from peat (~0.1 MPa) to rock (~10 GPa)
    _p('soil.modulus', 'Pa', lo=1e4, hi=1e11, description="soil Young's modulus E_s"),
    _p('soil.poisson', '-', lo=0.0, hi=0.5, hi_open=True, description="soil Poisson's ratio"),
    _p('soil.density', 'kg/m^3', lo=0.0, hi=1e4, description='soil density rho_s'),
    _p('soil.depth', 'm', lo=1e-3, hi=1e3, note='Vlasov depth H; m_f = b rho_s H / 3',
       description='depth of the soil layer moving with the slab'),
    _p('soil.mapping', '-', 'choice', choices=('vesic', 'vlasov', 'direct'),
       description='soil-to-foundation mapping'),
    _p('soil.shear_stiffness', 'N', lo=0.0, hi=1e12, optional=True,
       note='unset: from the mapping', description='shear-layer stiffness k_s'),
    _p('soil.winkler', 'Pa', lo=0.0, hi=1e13, optional=True,
       note='required for mapping = direct', description='Winkler modulus k'),
    _p('soil.mass', 'kg/m', lo=0.0, hi=1e6, optional=True, note='unset: b rho_s H / 3',
       description='foundation mass m_f'),
    _p('soil.settlement', 'm', lo=0.0, hi=1.0, note='down +; road, outer support, soil there',
       description='embankment settlement at the outer slab end'),
    _p('soil.settlement_profile', '-, m', 'pairs', 0.0, 1.0,
       note='(fraction from the outer end, settlement m), fractions increasing; [] = linear',
       description='settlement of the soil surface under the slab'),
    _p('soil.void_length', 'm', lo=0.0, hi=100.0, note='from the abutment end; <= slab.length',
       description='length of a void under the slab (no foundation)'),
    _p('soil.tensionless', '-', 'bool', description='foundation in compression only'),
    # one sensor of the sensors section (sensors.NAME.key)
    _p('sensor.structure', '-', 'choice', choices=('deck', 'slab1', 'slab2'),
       description='structure the sensor is on'),
    _p('sensor.position', 'm', lo=0.0, hi=1000.0, note="<= the structure's length",
       description="distance from the structure's start along the road coordinate"),
    _p('sensor.quantity', '-', 'choice',
       choices=('displacement', 'velocity', 'acceleration', 'rotation', 'strain'),
       description='up + (m, m/s, m/s^2); rotation dw/dx (rad); bottom-fibre strain (tension +)'),
    _p('sensor.noise', 'SI', lo=0.0, hi=1e6, optional=True,
       note='unset: vbi-twin synthesize --noise', description='noise std (unit of the quantity)'),
    _p('sensor.rate', 'Hz', lo=0.0, hi=1e6, lo_open=True, optional=True,
       note='unset: every step', description='sampling rate (synthesize, live publisher)'),
    # one axle of a vehicle
    _p('axle.offset', 'm', lo=0.0, hi=100.0, note='behind the front axle',
       description='distance behind the front axle'),
    _p('axle.body_mass', 'kg', lo=0.0, hi=1e6, description='sprung mass M_v'),
    _p('axle.wheel_mass', 'kg', lo=0.0, hi=1e6, description='unsprung mass m_w'),
    _p('axle.stiffness', 'N/m', lo=0.0, hi=1e12, lo_open=True,
       description='suspension stiffness k_v'),
    _p('axle.damping', 'N s/m', lo=0.0, hi=1e9, description='suspension damping c_v'),
    _p('axle.interaction', '-', 'bool', description='false: a moving constant force'),
    _p('axle.tyre_stiffness', 'N/m', lo=0.0, hi=1e12, note='0 = no tyre (no-jump contact)',
       description='tyre stiffness k_t'),
    _p('axle.tyre_damping', 'N s/m', lo=0.0, hi=1e9, note='only with a tyre',
       description='tyre damping c_t'),
    # a vehicle
    _p('vehicle.preset', '-', 'choice',
       choices=('hl93', 'class9', 'sprung_mass', 'moving_force', 'custom'),
       description='vehicle model'),
    _p('vehicle.speed', 'm/s', lo=0.0, hi=100.0, lo_open=True, description='constant speed'),
    _p('vehicle.entry_time', 's', lo=0.0, hi=1e7, description='start time of the vehicle'),
    _p('vehicle.direction', '-', 'choice', choices=(1, -1),
       description='+1 toward +x (over slab 1 first), -1 toward -x'),
    _p('vehicle.start_gap', 'm', lo=0.0, hi=1e4, note='rigid road before the corridor',
       description='run-in before the corridor'),
    _p('vehicle.name', '-', 'text', description='label in outputs and topics'),
    _p('vehicle.tyres', '-', 'bool', description='every axle on a tyre (typical values)'),
    _p('vehicle.model', '-', 'choice',
       choices=('sprung_mass', 'quarter_car', 'rigid_truck', 'tractor_semitrailer', 'custom'),
       description='dynamic model of the vehicle (docs/vehicles.md)'),
    _p('vehicle.hinge', 'm', lo=0.0, hi=100.0, optional=True,
       note='unset: centre of the drive group', description='fifth wheel behind the front axle'),
    _p('vehicle.kingpin_share', '-', lo=0.0, hi=1.0, lo_open=True, hi_open=True,
       description='share of the drive group body load on the kingpin'),
    _p('vehicle.pitch_radius', '-', lo=0.0, hi=1.0, lo_open=True, optional=True,
       note='unset: body loads lumped at the axles',
       description='pitch radius of gyration over body length'),
    # bodies of a custom rigid-body vehicle (model: custom), front to rear
    _p('vehicle.body_masses', 'kg', 'floats', 0.0, 1e6, lo_open=True,
       note='model custom', description='mass of each body'),
    _p('vehicle.body_inertias', 'kg m^2', 'floats', 0.0, 1e8, lo_open=True,
       note='model custom, rigid_truck or tractor_semitrailer',
       description='pitch inertia of each body about its centre of mass'),
    _p('vehicle.body_positions', 'm', 'floats', -100.0, 100.0,
       note='model custom; behind the front axle', description='centre of mass of each body'),
    _p('vehicle.body_fronts', 'm', 'floats', -100.0, 100.0,
       note='model custom; behind the front axle', description='front end of each body'),
    _p('vehicle.body_rears', 'm', 'floats', -100.0, 100.0,
       note='model custom; behind the front axle', description='rear end of each body'),
    _p('vehicle.hinges', 'm', 'floats', -100.0, 100.0,
       note='model custom; one per pair of bodies',
       description='hinge joining body i to body i+1, behind the front axle'),
    _p('vehicle.axle_bodies', '-', 'ints', 0, 5, note='model custom; one per axle',
       description='body carrying each axle'),
    # walking beams of a rigid-body vehicle, one entry per beam (beam_axles: a pair per beam)
    _p('vehicle.beam_axles', '-', 'ints', 0, 99,
       note='pairs of consecutive axle indices, front first',
       description='axles of each walking beam'),
    _p('vehicle.beam_pivots', 'm', 'floats', 0.0, 100.0,
       note='behind the front axle; between the beam axles; empty: midway',
       description='pivot of each walking beam'),
    _p('vehicle.beam_masses', 'kg', 'floats', 0.0, 1e5, lo_open=True,
       description='mass of each walking beam (at its pivot)'),
    _p('vehicle.beam_inertias', 'kg m^2', 'floats', 0.0, 1e6, lo_open=True,
       description='pitch inertia of each walking beam about its pivot'),
    _p('vehicle.beam_stiffness', 'N/m', 'floats', 0.0, 1e12, lo_open=True,
       note="empty: the sum of the beam axles' stiffness",
       description='suspension stiffness of each walking-beam group'),
    _p('vehicle.beam_damping', 'N s/m', 'floats', 0.0, 1e9,
       note="empty: the sum of the beam axles' damping",
       description='suspension damping of each walking-beam group'),
    # road profile
    _p('profile.kind', '-', 'choice', choices=('flat', 'step', 'ramp', 'bump', 'iso8608'),
       description='surface profile'),
    _p('profile.position', 'm', lo=-1e4, hi=1e4, note='road coordinate',
       description='start of the step, ramp or bump'),
    _p('profile.height', 'm', lo=-1.0, hi=1.0, description='height of the step, ramp, bump'),
    _p('profile.length', 'm', lo=0.0, hi=1e3, lo_open=True, description='ramp length or bump'
       ' base'),
    _p('profile.iso_class', '-', 'choice', choices=tuple('ABCDEFGH'),
       description='ISO 8608 roughness class'),
    _p('profile.seed', '-', 'int', 0, None, description='seed of the random profile'),
    _p('profile.n_harmonics', '-', 'int', 1, 100000, description='harmonics of the profile'),
    # solver
    _p('solver.dt', 's', lo=0.0, hi=1e-3, lo_open=True,
       note='<= 1/20 of deck modes 1-2 and vehicle periods', description='time step'),
    _p('solver.free_vibration', 's', lo=0.0, hi=600.0,
       description='time simulated after the last axle leaves the deck'),
    _p('solver.coupling', '-', 'choice', choices=('staggered', 'iterated', 'block'),
       description='coupling scheme'),
    _p('solver.block_steps', '-', 'int', 1, 1000, note='steps per exchange, block coupling',
       description='steps per exchange of the block coupling'),
    _p('solver.tolerance', '-', lo=0.0, hi=1e-2, lo_open=True,
       description='relative tolerance of the iterated coupling'),
    _p('solver.max_iterations', '-', 'int', 1, 10000,
       description='iteration cap of the iterated coupling'),
    _p('solver.damping_ratios', '-', 'floats', 0.0, 0.5, count=2,
       description='Rayleigh damping ratios at damping_modes'),
    _p('solver.damping_modes', '-', 'ints', 1, 50, count=2, note='two different modes',
       description='bending modes that set the Rayleigh coefficients'),
    _p('solver.patch_length', 'm', lo=0.0, hi=2.0, note='<= shortest element',
       description='tyre contact length of the surface filter'),
    _p('solver.newmark_gamma', '-', lo=0.5, hi=0.6,
       note='beta = (gamma + 1/2)^2 / 4; 0.5: average acceleration',
       description='Newmark gamma of the time integration'),
    # Earth 9.78-9.83; the margin covers any planet with a rigid surface
    _p('solver.gravity', 'm/s^2', lo=1.0, hi=30.0, description='gravitational acceleration'),
    _p('solver.duration', 's', lo=0.0, hi=1e6, lo_open=True, optional=True,
       note='unset: until off the deck + free_vibration', description='simulated time'),
    _p('solver.max_steps', '-', 'int', 1, None, note='guard against runaway runs',
       description='largest number of steps of a run'),
    _p('solver.tyres', '-', 'bool', description='every interacting axle of every vehicle on a '
       'tyre (typical values)'),
)

#: The table by key.
PARAMS: Dict[str, Param] = {p.key: p for p in PARAMETERS}


def check(key: str, value: Any) -> None:
    """Check ``value`` against the table entry of ``key`` (raises :class:`ConfigError`)."""
    PARAMS[key].check(value)


def check_fields(section: str, obj: Any, names: Sequence[str]) -> None:
    """Check the fields ``names`` of ``obj``, in order, against the entries ``section.name``."""
    for name in names:
        check(f'{section}.{name}', getattr(obj, name))


def param_for(flat_key: str) -> Optional[Param]:
    """
    Table entry of a flat configuration key (``to_params`` form), or None.

    ``vehicles.NAME.speed`` maps to ``vehicle.speed``, ``vehicles.NAME.axles.offset`` to
    ``axle.offset``, ``sensors.NAME.position`` to ``sensor.position``, the per-side keys
    ``slab1.length`` / ``soil2.modulus`` to those of their base section (``slab.length``,
    ``soil.modulus``); ``vehicles.names`` and ``sensors.names`` have no entry.
    """
    if flat_key in PARAMS:
        return PARAMS[flat_key]
    parts = flat_key.split('.')
    if parts[0] in ('slab1', 'slab2', 'soil1', 'soil2') and len(parts) == 2:
        return PARAMS.get(f'{parts[0][:-1]}.{parts[1]}')
    if parts[0] == 'vehicles' and len(parts) == 3:
        return PARAMS.get(f'vehicle.{parts[2]}')
    if parts[0] == 'sensors' and len(parts) == 3:
        return PARAMS.get(f'sensor.{parts[2]}')
    if parts[0] == 'vehicles' and len(parts) == 4 and parts[2] == 'axles':
        return PARAMS.get(f'axle.{parts[3]}')
    return None
