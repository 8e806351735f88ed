"""
Parametric studies of the paper (section 3.3, Figs 6-11) as data: specs, cases, grids.

A study is a grid of one configuration key (``soil.modulus``, ``soil.shear_stiffness``,
``slab.length``, the vehicle speed, or the ISO 8608 seed) times a set of vehicle speeds and,
for some studies, a set of variants (soil-to-foundation mappings, roughness classes,
validation structures).  :func:`vbi_twin.core.parametric.plan.plan_study` turns it into a flat
tuple of :class:`Case` objects, each holding its complete
:class:`~vbi_twin.core.config.VbiConfig`, and :func:`vbi_twin.core.parametric.run.run_case`
turns one case into a flat result row.

Speeds are given in km/h (the paper's unit) and converted to m/s (``/ 3.6``) in the configs.
Displacements are positive upward (deflection under load negative); 1+IM is dimensionless.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError

#: km/h per m/s.
KMH_PER_MS = 3.6
#: The paper's five speeds (km/h).
PAPER_SPEEDS_KMH = (40.0, 60.0, 80.0, 100.0, 120.0)
#: AASHTO (2012) dynamic load allowance for this bridge type (1 + IM).
AASHTO_LIMIT = 1.33
#: Depths H (m) of the soil layer used for the mapping comparison of the soil-modulus study.
DEFAULT_DEPTHS = (0.5, 1.0, 2.0, 5.0)
#: ISO 8608 classes of the roughness study.
DEFAULT_CLASSES = ('A', 'B', 'C', 'D')
#: Seeds per class and speed of the roughness study.
DEFAULT_SEEDS = 20
#: Tyre-patch length (m) of the roughness study (moving average of the surface; the no-jump
#: point contact on an ISO 8608 profile up to 4 cycles/m gives wheel accelerations of tens of
#: m/s^2 and wheel lift-off even on class A).
DEFAULT_ROUGH_PATCH = 0.24
#: Rough approach road (m) before slab 1 in the roughness study, so that the truck arrives
#: with its random response developed instead of from rest.
DEFAULT_RUN_IN = 50.0
#: HL93 nominal axle loads (N) of AASHTO (paper section 3.3).
HL93_NOMINAL_LOADS = (35.6e3, 142.3e3, 142.3e3)
#: The soil modulus (Pa) at which the paper states its maxima; the diagnostics run there.
DIAGNOSTIC_SOIL_MODULUS = 1e5

#: Study names in the order ``all`` runs them.
STUDY_NAMES = ('soil-modulus', 'shear-stiffness', 'slab-length', 'speed', 'roughness',
               'diagnostics', 'settlement')


@dataclass(frozen=True)
class StudySpec:
    """
    Definition of one study.

    Attributes
    ----------
    name : str
        Study name (the ``vbi-twin study NAME``).
    key : str
        Configuration key varied along the x-axis (``'speed'`` for the vehicle speed in km/h).
    label : str
        Axis label with unit.
    lo, hi : float
        Default range of the parameter (in the key's unit; km/h for speed).
    n : int
        Default number of values.
    log : bool
        Log-spaced values and a log x-axis (the paper's Figs 7 and 9).
    history_values : tuple of float
        Parameter values whose time histories are plotted (Figs 6, 8, 10).
    figure, history_figure : str
        The paper's figure numbers.
    title : str
        One-line description.

    """

    name: str
    key: str
    label: str
    lo: float
    hi: float
    n: int
    log: bool
    history_values: Tuple[float, ...] = ()
    figure: str = ''
    history_figure: str = ''
    title: str = ''

    def default_values(self) -> Tuple[float, ...]:
        """Return the default parameter grid."""
        return grid(self.lo, self.hi, self.n, self.log)


SPECS: Dict[str, StudySpec] = {
    'soil-modulus': StudySpec(
        'soil-modulus', 'soil.modulus', 'soil elastic modulus $E_s$ (Pa)', 1e5, 1e8, 13, True,
        (1e6, 1e7, 1e8), 'Fig. 7', 'Fig. 6', '1+IM against the soil modulus E_s'),
    'shear-stiffness': StudySpec(
        'shear-stiffness', 'soil.shear_stiffness', 'shear-layer stiffness $k_s$ (N)', 1e5, 1e8,
        13, True, (1e5, 1e7, 1e8), 'Fig. 9', 'Fig. 8',
        '1+IM against the shear-layer stiffness k_s'),
    'slab-length': StudySpec(
        'slab-length', 'slab.length', 'approach slab length $L_{slab}$ (m)', 3.0, 12.0, 19,
        False, (3.0, 6.0, 12.0), 'Fig. 11', 'Fig. 10', '1+IM against the approach slab length'),
    'speed': StudySpec(
        'speed', 'speed', 'vehicle speed $V$ (km/h)', 20.0, 140.0, 61, False, (), '', '',
        '1+IM against the speed: case study and the Yang et al. (2004) validation beam'),
    'roughness': StudySpec(
        'roughness', 'speed', 'vehicle speed $V$ (km/h)', 40.0, 120.0, 5, False, (), '', '',
        '1+IM over seeded ISO 8608 road profiles, classes A-D (the paper\'s future work)'),
    'diagnostics': StudySpec(
        'diagnostics', 'speed', 'vehicle speed $V$ (km/h)', 40.0, 120.0, 5, False, (), '', '',
        'what moves 1+IM: solver, start, structure and definition variants at E_s = 1e5 Pa'),
    'settlement': StudySpec(
        'settlement', 'soil1.settlement', 'embankment settlement $\\Delta$ (mm)', 0.0, 0.1, 11,
        False, (0.0, 0.05, 0.1), '', '',
        'approach-slab distress: 1+IM against settlement, voids and slab length, tyres on'),
}


@dataclass(frozen=True)
class Variant:
    """
    One family of curves of a study: a base configuration and a label.

    Attributes
    ----------
    name : str
        Label (also the CSV ``variant`` column).
    config : VbiConfig
        Configuration the grid values and speeds are applied to.
    start : str
        ``'equilibrium'`` (vehicles in static equilibrium on rigid ground, the model's
        convention), ``'on-slab'`` (rear axle at the outer slab end at t = 0, structure at
        rest) or ``'dropped'`` (suspension springs unloaded at t = 0).
    note : str
        What the variant changes.

    """

    name: str
    config: VbiConfig
    start: str = 'equilibrium'
    note: str = ''


@dataclass(frozen=True)
class Case:
    """
    One run of a study.

    Attributes
    ----------
    study, variant : str
        Study and variant names.
    index : int
        Position in the study's case list (the output order).
    param : str
        Configuration key of the x-axis (``'speed'`` for the speed).
    value : float
        Parameter value (key unit; km/h for speed).
    speed_kmh : float
        Vehicle speed (km/h).
    config : VbiConfig
        Complete configuration of the run.
    seed : int
        ISO 8608 seed, -1 without roughness.
    history : bool
        True for the extra runs whose time histories are kept (not tabulated).
    start : str
        Start condition (see :class:`Variant`).
    extras : bool
        Compute the alternative 1+IM definitions (diagnostics).
    sides : bool
        Write the slab and soil values of each side (the sides differ in the study).

    """

    study: str
    variant: str
    index: int
    param: str
    value: float
    speed_kmh: float
    config: VbiConfig
    seed: int = -1
    history: bool = False
    start: str = 'equilibrium'
    extras: bool = False
    sides: bool = False


def run_key(case: Case) -> tuple:
    """
    Return the key of the run a case needs: cases with equal keys have the same results.

    The configuration and the start condition fix a run bit for bit (the rows differ only
    in the case's own identification columns).
    """
    return (case.config, case.start)


@dataclass(frozen=True)
class CaseResult:
    """
    Result of one case.

    Attributes
    ----------
    index : int
        The case's index.
    row : dict
        Flat result row (str -> float/int/str/bool).
    history : dict or None
        ``t``, ``deck_mid``, ``deck_mid_static``, ``slab1_mid``, ``slab2_mid`` (s, m) for
        history cases.
    cpu_s : float
        CPU time of the process that ran the case (s): its own run, or its share of a batch
        in proportion to its steps; 0 for a case that took the run of an identical one.  For
        the profile (``run_info.json``), never in the rows.

    """

    index: int
    row: Dict[str, Any]
    history: Optional[Dict[str, np.ndarray]] = None
    cpu_s: float = 0.0


@dataclass(frozen=True)
class StudyPlan:
    """
    A study ready to run.

    Attributes
    ----------
    spec : StudySpec
        Definition.
    values : tuple of float
        Parameter grid.
    speeds_kmh : tuple of float
        Speeds of the curves (km/h).
    variants : tuple of Variant
        Curve families; the first is the primary one (the given configuration).
    cases : tuple of Case
        Every run, grid runs first, then the history runs.
    history_speed_kmh : float
        Speed of the time-history runs (km/h).

    """

    spec: StudySpec
    values: Tuple[float, ...]
    speeds_kmh: Tuple[float, ...]
    variants: Tuple[Variant, ...]
    cases: Tuple[Case, ...]
    history_speed_kmh: float

    @property
    def primary(self) -> str:
        """Name of the primary variant."""
        return self.variants[0].name

    @property
    def grid_cases(self) -> Tuple[Case, ...]:
        """Cases that go into the CSV."""
        return tuple(c for c in self.cases if not c.history)


# --------------------------------------------------------------------------- grids and input

def grid(lo: float, hi: float, n: int, log: bool) -> Tuple[float, ...]:
    """
    Return ``n`` values from ``lo`` to ``hi`` inclusive, log- or linearly spaced.

    Log grids are ``10 ** linspace(log10 lo, log10 hi, n)``; exact decades stay exact.

    Raises
    ------
    ConfigError
        For an empty or inverted range, ``n < 2``, or ``lo <= 0`` on a log grid.

    """
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError('--values', f'{lo}:{hi}', 'finite bounds')
    if hi <= lo:
        raise ConfigError('--values', f'{lo:g}:{hi:g}',
                          'a non-empty range lo:hi with lo < hi (this one is '
                          + ('empty' if hi == lo else 'inverted') + ')')
    if n < 2:
        raise ConfigError('--values', f'{lo:g}:{hi:g}:{n}', 'at least 2 values in a range')
    if log:
        if lo <= 0.0:
            raise ConfigError('--values', f'{lo:g}:{hi:g}', 'positive bounds on a log axis')
        vals = 10.0 ** np.linspace(math.log10(lo), math.log10(hi), n)
        return tuple(float(v) for v in vals)
    return tuple(float(v) for v in np.linspace(lo, hi, n))


def parse_values(text: Optional[str], spec: StudySpec) -> Tuple[float, ...]:
    """
    Parse ``--values``: ``'a,b,c'`` (strictly increasing), ``'lo:hi'`` or ``'lo:hi:n'``.

    ``None`` or ``''`` gives the study's default grid.  Ranges are log-spaced for log studies.

    Raises
    ------
    ConfigError
        For unparsable, empty, inverted or non-increasing input.

    """
    if text is None:
        return spec.default_values()
    text = text.strip()
    if not text:
        raise ConfigError('--values', text, 'a list a,b,c or a range lo:hi[:n]')
    try:
        if ':' in text:
            parts = text.split(':')
            if len(parts) not in (2, 3):
                raise ValueError(text)
            n = int(parts[2]) if len(parts) == 3 else spec.n
            return grid(float(parts[0]), float(parts[1]), n, spec.log)
        vals = tuple(float(p) for p in text.split(',') if p.strip())
    except ValueError:
        raise ConfigError('--values', text, 'numbers: a list a,b,c or a range lo:hi[:n]') from None
    if not vals:
        raise ConfigError('--values', text, 'at least one value')
    if any(not math.isfinite(v) for v in vals):
        raise ConfigError('--values', text, 'finite numbers')
    if any(b <= a for a, b in zip(vals, vals[1:])):
        raise ConfigError('--values', text, 'strictly increasing values')
    if spec.log and vals[0] <= 0.0:
        raise ConfigError('--values', text, 'positive values on a log axis')
    return vals


def parse_speeds(text: Optional[str]) -> Tuple[float, ...]:
    """
    Parse ``--speeds`` in km/h (``'40,60,80'``); ``None`` gives the paper's five speeds.

    Raises
    ------
    ConfigError
        For an empty list, a non-number or a speed <= 0.

    """
    if text is None:
        return PAPER_SPEEDS_KMH
    try:
        vals = tuple(float(p) for p in text.split(',') if p.strip())
    except ValueError:
        raise ConfigError('--speeds', text, 'speeds in km/h, e.g. 40,60,80') from None
    if not vals:
        raise ConfigError('--speeds', text, 'at least one speed in km/h')
    for v in vals:
        if not math.isfinite(v) or v <= 0.0:
            raise ConfigError('--speeds', text, 'speeds > 0 km/h')
    if len(set(vals)) != len(vals):
        raise ConfigError('--speeds', text, 'distinct speeds')
    return vals


def with_speed(cfg: VbiConfig, speed_kmh: float) -> VbiConfig:
    """Return ``cfg`` with every vehicle at ``speed_kmh`` (km/h, stored as m/s)."""
    return with_overrides(cfg, {f'vehicles.{i}.speed': speed_kmh / KMH_PER_MS
                                for i in range(len(cfg.vehicles))})


def history_speed(base: VbiConfig, speed_kmh: Optional[float]) -> float:
    """
    Return the speed (km/h) of the time histories: ``speed_kmh``, or the base's first vehicle's.

    Raises
    ------
    ConfigError
        For a speed <= 0.

    """
    hs = round(base.vehicles[0].speed * KMH_PER_MS, 6) if speed_kmh is None else speed_kmh
    if hs <= 0.0:
        raise ConfigError('--history-speed', hs, 'a speed > 0 km/h')
    return hs
