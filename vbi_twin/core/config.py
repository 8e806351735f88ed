"""
Frozen configuration dataclasses of the twin, validated once at construction.

All quantities are SI (REP 103): m, s, kg, N, Pa.  Vertical displacement is positive upward.
The road coordinate ``x`` runs along the corridor ``[approach slab 1 | deck | approach slab 2]``
with ``x = 0`` at the outer end of slab 1.

Every field has a default taken from the paper's case study (La Son - Tuy Loan bridge, paper
section 3.1) so that ``VbiConfig()`` is the case study with one HL93 truck at 100 km/h.
Variants are made with :func:`dataclasses.replace` or :func:`with_overrides`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any, Optional, Tuple

from vbi_twin.core import newmark
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.parameters import check


@dataclass(frozen=True)
class DeckConfig:
    """
    Simply supported deck modelled with 2D frame elements (paper Table 1).

    Attributes
    ----------
    span : float
        Span length L (m).
    area : float
        Cross-section area A (m^2).
    inertia : float
        Second moment of area I (m^4).
    modulus : float
        Young's modulus E (Pa).
    density : float
        Mass density rho (kg/m^3); the mass per length is ``rho * A``.
    n_elements : int
        Number of frame elements (even, so that a node sits at midspan).

    """

    span: float = 33.0
    area: float = 6.193
    inertia: float = 2.333
    modulus: float = 32.98e9
    density: float = 2450.0
    n_elements: int = 40

    def __post_init__(self) -> None:
        check('deck.span', self.span)
        check('deck.area', self.area)
        check('deck.inertia', self.inertia)
        check('deck.modulus', self.modulus)
        check('deck.density', self.density)
        check('deck.n_elements', self.n_elements)
        if self.n_elements % 2:
            raise ConfigError('deck.n_elements', self.n_elements,
                              'an even integer (a node must sit at midspan)')

    @property
    def mass_per_length(self) -> float:
        """Mass per unit length rho*A (kg/m)."""
        return self.density * self.area


@dataclass(frozen=True)
class SlabConfig:
    """
    Reinforced-concrete approach slab, a beam on a dynamic foundation (paper section 3.1).

    The same slab is placed at both ends of the deck; ``length = 0`` means no slab.

    Attributes
    ----------
    length : float
        Slab length (m), 0 for no slab.
    thickness, width : float
        Slab depth h and width b (m); A = b*h, I = b*h^3/12.
    modulus : float
        Young's modulus (Pa).
    density : float
        Mass density (kg/m^3).
    poisson : float
        Poisson's ratio of the concrete (for the shear modulus of the Timoshenko element).
    n_elements : int
        Elements per slab.
    theory : str
        ``'euler'`` (Euler-Bernoulli) or ``'timoshenko'`` (shear deformation + rotary inertia).
    shear_coefficient : float
        Timoshenko shear coefficient kappa (5/6 for a rectangle).

    """

    length: float = 6.0
    thickness: float = 0.2
    width: float = 12.0
    modulus: float = 32.98e9
    density: float = 2450.0
    poisson: float = 0.2
    n_elements: int = 12
    theory: str = 'euler'
    shear_coefficient: float = 5.0 / 6.0

    def __post_init__(self) -> None:
        check('slab.length', self.length)
        check('slab.thickness', self.thickness)
        check('slab.width', self.width)
        check('slab.modulus', self.modulus)
        check('slab.density', self.density)
        check('slab.poisson', self.poisson)
        check('slab.n_elements', self.n_elements)
        check('slab.theory', self.theory)
        check('slab.shear_coefficient', self.shear_coefficient)

    @property
    def area(self) -> float:
        """Cross-section area b*h (m^2)."""
        return self.width * self.thickness

    @property
    def inertia(self) -> float:
        """Second moment of area b*h^3/12 (m^4)."""
        return self.width * self.thickness ** 3 / 12.0


@dataclass(frozen=True)
class SoilConfig:
    """
    Embankment soil under the approach slabs and its mapping to the foundation model.

    The foundation model has a Winkler layer ``k`` (N/m per m of slab, i.e. Pa), a shear layer
    ``k_s`` (N) and a mass ``m_f`` (kg/m) moving with the slab.  The paper gives the soil
    modulus ``E_s``, ``k_s = 1e7`` and the soil density but not the mapping; see
    :mod:`vbi_twin.core.foundation` for the mappings.

    Attributes
    ----------
    modulus : float
        Soil Young's modulus E_s (Pa).
    poisson : float
        Soil Poisson's ratio.
    density : float
        Soil density rho_s (kg/m^3).
    depth : float
        Depth H (m) of the soil layer that moves with the slab (Vlasov decay depth; also sets the
        participating mass ``m_f = b rho_s H / 3`` for every mapping).
    mapping : str
        ``'vesic'`` (default), ``'vlasov'`` or ``'direct'``.
    shear_stiffness : float or None
        Shear-layer stiffness k_s (N).  ``None`` takes it from the mapping (Vlasov ``b G H / 3``;
        Vesic has none, so 0).  The paper's case study sets 1e7.
    winkler : float or None
        Winkler modulus k (Pa) for ``mapping = 'direct'``.
    mass : float or None
        Foundation mass m_f (kg/m) overriding the depth rule.

    """

    modulus: float = 100e6
    poisson: float = 0.3
    density: float = 2000.0
    depth: float = 1.0
    mapping: str = 'vesic'
    shear_stiffness: Optional[float] = 1e7
    winkler: Optional[float] = None
    mass: Optional[float] = None

    def __post_init__(self) -> None:
        check('soil.modulus', self.modulus)
        check('soil.poisson', self.poisson)
        check('soil.density', self.density)
        check('soil.depth', self.depth)
        check('soil.mapping', self.mapping)
        check('soil.shear_stiffness', self.shear_stiffness)
        if self.mapping == 'direct' and self.winkler is None:
            raise ConfigError('soil.winkler', None, "a number >= 0 when soil.mapping = 'direct'")
        check('soil.winkler', self.winkler)
        check('soil.mass', self.mass)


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

    """

    offset: float = 0.0
    body_mass: float = 1200.0
    wheel_mass: float = 0.0
    stiffness: float = 500e3
    damping: float = 0.0
    interaction: bool = True

    def __post_init__(self) -> None:
        check('axle.offset', self.offset)
        check('axle.body_mass', self.body_mass)
        check('axle.wheel_mass', self.wheel_mass)
        if self.body_mass + self.wheel_mass <= 0.0:
            raise ConfigError('axle.body_mass', self.body_mass,
                              'a positive mass (body + wheel must carry a load)')
        check('axle.stiffness', self.stiffness)
        check('axle.damping', self.damping)
        check('axle.interaction', self.interaction)

    @property
    def mass(self) -> float:
        """Total axle mass M_v + m_w (kg)."""
        return self.body_mass + self.wheel_mass


@dataclass(frozen=True)
class VehicleConfig:
    """
    A vehicle crossing the corridor at constant speed.

    Attributes
    ----------
    preset : str
        ``'hl93'`` (paper Table 3), ``'sprung_mass'`` (one axle from ``axles``),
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
        Axles for ``sprung_mass``, ``moving_force`` and ``custom``; ignored for ``hl93``.
    name : str
        Label used in outputs and topics.

    """

    preset: str = 'hl93'
    speed: float = 100.0 / 3.6
    entry_time: float = 0.0
    direction: int = 1
    start_gap: float = 5.0
    axles: Tuple[AxleConfig, ...] = ()
    name: str = 'truck'

    def __post_init__(self) -> None:
        check('vehicle.preset', self.preset)
        check('vehicle.speed', self.speed)
        check('vehicle.entry_time', self.entry_time)
        if isinstance(self.direction, bool) or self.direction not in (1, -1):
            raise ConfigError('vehicle.direction', self.direction, '+1 or -1')
        check('vehicle.start_gap', self.start_gap)
        if not isinstance(self.axles, (tuple, list)) \
                or not all(isinstance(a, AxleConfig) for a in self.axles):
            raise ConfigError('vehicle.axles', self.axles, 'a list of axles')
        if self.preset != 'hl93' and not self.axles:
            raise ConfigError('vehicle.axles', self.axles,
                              f'at least one axle for preset {self.preset!r}')
        object.__setattr__(self, 'axles', tuple(self.axles))


@dataclass(frozen=True)
class ProfileConfig:
    """
    Road / slab surface profile r(x) under the wheels, continuous across slab, deck, slab.

    Attributes
    ----------
    kind : str
        ``'flat'``, ``'step'`` (height jump at ``position``; needs the tyre-patch filter),
        ``'ramp'`` (linear change of height ``height`` over ``length`` starting at
        ``position``), ``'bump'`` (ramp up and back down: settlement/faulting at a joint,
        total base ``length``) or ``'iso8608'`` (random profile of class ``iso_class``).
    position : float
        Road coordinate (m) of the step / start of the ramp or bump.
    height : float
        Height (m) of the step, ramp or bump; negative for a settlement.
    length : float
        Ramp length or bump base (m).
    iso_class : str
        ISO 8608 class 'A'..'H' (geometric-mean PSD, n0 = 0.1 cycles/m).
    seed : int
        Random seed of the ISO profile (reproducible).
    n_harmonics : int
        Number of harmonics of the ISO profile between 0.01 and 4 cycles/m.

    """

    kind: str = 'flat'
    position: float = 0.0
    height: float = 0.0
    length: float = 1.0
    iso_class: str = 'A'
    seed: int = 0
    n_harmonics: int = 400

    def __post_init__(self) -> None:
        check('profile.kind', self.kind)
        check('profile.position', self.position)
        check('profile.height', self.height)
        check('profile.length', self.length)
        check('profile.iso_class', self.iso_class)
        check('profile.seed', self.seed)
        check('profile.n_harmonics', self.n_harmonics)


@dataclass(frozen=True)
class SolverConfig:
    """
    Time integration and coupling.

    Attributes
    ----------
    dt : float
        Time step (s); at most 1 ms, checked against the modes at build time.
    free_vibration : float
        Time (s) simulated after the last axle leaves the deck.
    coupling : str
        ``'staggered'``: one exchange per step (the block coupling with one step per block);
        ``'iterated'``: exchanges repeated to convergence (fully coupled);
        ``'block'``: one exchange per ``block_steps`` steps (the structure predicts the block
        with the contact forces held, the vehicles step it, the structure retakes it with
        their forces; :func:`vbi_twin.core.kernels.run_block_steps`).  ``block_steps = 1`` is
        the staggered scheme.
    block_steps : int
        Steps per exchange of the ``'block'`` coupling.
    tolerance : float
        Relative convergence tolerance on the contact forces for ``'iterated'``.
    max_iterations : int
        Iteration cap for ``'iterated'``.
    damping_ratios : tuple of float
        Rayleigh damping ratios at the two modes ``damping_modes`` of each structure.
    damping_modes : tuple of int
        1-based bending-mode numbers that set the Rayleigh coefficients.
    patch_length : float
        Tyre contact length (m) of the moving-average surface filter; 0 is point contact.
    gravity : float
        Gravitational acceleration (m/s^2).
    newmark_gamma : float
        Newmark ``gamma`` (``beta = (gamma + 1/2)^2 / 4``).  The default 0.505 damps the modes
        far above what the time step resolves (they would otherwise keep, over thousands of
        crossings, the little energy the moving wheels give them at each one) and adds about
        ``(gamma - 1/2) omega dt / 2`` of algorithmic damping to a resolved mode; 0.5 is the
        average-acceleration rule, which keeps the energy of every mode.

    """

    dt: float = 1e-3
    free_vibration: float = 1.0
    coupling: str = 'staggered'
    block_steps: int = 20
    tolerance: float = 1e-10
    max_iterations: int = 50
    damping_ratios: Tuple[float, float] = (0.0, 0.0)
    damping_modes: Tuple[int, int] = (1, 2)
    patch_length: float = 0.0
    gravity: float = 9.81
    newmark_gamma: float = newmark.GAMMA
    duration: Optional[float] = None
    max_steps: int = 20_000_000

    def __post_init__(self) -> None:
        check('solver.dt', self.dt)
        check('solver.free_vibration', self.free_vibration)
        check('solver.coupling', self.coupling)
        check('solver.block_steps', self.block_steps)
        check('solver.tolerance', self.tolerance)
        check('solver.max_iterations', self.max_iterations)
        check('solver.damping_ratios', self.damping_ratios)
        check('solver.damping_modes', self.damping_modes)
        if self.damping_modes[0] == self.damping_modes[1]:
            raise ConfigError('solver.damping_modes', self.damping_modes,
                              'two different mode numbers')
        object.__setattr__(self, 'damping_ratios', tuple(self.damping_ratios))
        object.__setattr__(self, 'damping_modes', tuple(self.damping_modes))
        check('solver.patch_length', self.patch_length)
        check('solver.gravity', self.gravity)
        check('solver.newmark_gamma', self.newmark_gamma)
        check('solver.duration', self.duration)
        check('solver.max_steps', self.max_steps)


def _default_vehicles() -> Tuple[VehicleConfig, ...]:
    return (VehicleConfig(),)


@dataclass(frozen=True)
class VbiConfig:
    """The whole twin: deck, approach slabs, soil, vehicles, profile and solver."""

    deck: DeckConfig = field(default_factory=DeckConfig)
    slab: SlabConfig = field(default_factory=SlabConfig)
    soil: SoilConfig = field(default_factory=SoilConfig)
    vehicles: Tuple[VehicleConfig, ...] = field(default_factory=_default_vehicles)
    profile: ProfileConfig = field(default_factory=ProfileConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'vehicles', tuple(self.vehicles))
        if not self.vehicles:
            raise ConfigError('vehicles', (), 'at least one vehicle')
        if self.profile.kind == 'step' and self.solver.patch_length <= 0.0:
            raise ConfigError('profile.kind', 'step',
                              'a step only with the tyre-patch filter (solver.patch_length > 0);'
                              ' use a ramp for point contact')
        if self.solver.patch_length > 0.0:
            lengths = [self.deck.span / self.deck.n_elements]
            if self.slab.length > 0.0:
                lengths.append(self.slab.length / self.slab.n_elements)
            if self.solver.patch_length > min(lengths):
                raise ConfigError('solver.patch_length', self.solver.patch_length,
                                  f'at most the shortest element length {min(lengths):g} m')

    @property
    def corridor_length(self) -> float:
        """Length (m) of slab 1 + deck + slab 2."""
        return self.deck.span + 2.0 * self.slab.length


def with_overrides(cfg: Any, overrides: dict) -> Any:
    """
    Return a copy of a config dataclass with dotted-key overrides applied.

    Parameters
    ----------
    cfg : dataclass instance
        The configuration to start from.
    overrides : dict
        ``{'deck.span': 30.0, 'vehicles.0.speed': 20.0, ...}``; vehicle entries are indexed.

    Raises
    ------
    ConfigError
        For an unknown key.

    """
    for key, value in overrides.items():
        cfg = _set_path(cfg, key.split('.'), value, key)
    return cfg


def _set_path(obj: Any, parts: list, value: Any, full: str) -> Any:
    if not parts:
        return value
    head, rest = parts[0], parts[1:]
    if isinstance(obj, tuple):
        if not head.isdigit() or int(head) >= len(obj):
            raise ConfigError(full, value, f'an index below {len(obj)} at {head!r}')
        items = list(obj)
        items[int(head)] = _set_path(items[int(head)], rest, value, full)
        return tuple(items)
    names = {f.name for f in fields(obj)}
    if head not in names:
        raise ConfigError(full, value, 'a known key; ' + type(obj).__name__ + ' has '
                          + ', '.join(sorted(names)))
    return replace(obj, **{head: _set_path(getattr(obj, head), rest, value, full)})
