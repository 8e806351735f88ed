"""


Planning the studies: the variants of each study, its cases and the work chunks.

:func:`plan_study` builds the cases of one study; :func:`plan_chunks` groups the cases that
share the structural matrices (``build_model`` caches them per process) so that a worker
factors them once.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.parametric.distress import (DEFAULT_SLAB_LENGTHS, DEFAULT_VOIDS,
                                               settlement_plan)
from vbi_twin.core.parametric.spec import (Case, DEFAULT_CLASSES, DEFAULT_DEPTHS,
                                           DEFAULT_ROUGH_PATCH, DEFAULT_RUN_IN,
                                           DEFAULT_SEEDS, DIAGNOSTIC_SOIL_MODULUS,
                                           history_speed, PAPER_SPEEDS_KMH, parse_speeds,
                                           run_key, SPECS, STUDY_NAMES, StudyPlan, StudySpec,
                                           Variant, with_speed)
from vbi_twin.core.validation import yang_config
from vbi_twin.core.vehicles import vehicle_axles


def soil_label(cfg: VbiConfig) -> str:
    """Short description of the soil-to-foundation mapping of a configuration."""
    s = cfg.soil
    ks = 'k_s=b G H/3' if s.shear_stiffness is None else f'k_s={s.shear_stiffness:.3g} N'
    if s.mapping == 'direct':
        return f'direct k={s.winkler:.3g} Pa, H={s.depth:g} m, {ks}'
    return f'{s.mapping} H={s.depth:g} m, {ks}'


def mapping_variants(base: VbiConfig, depths: Sequence[float] = DEFAULT_DEPTHS
                     ) -> Tuple[Variant, ...]:
    """
    Variants of the soil-modulus study: the given configuration first, then each mapping.

    Vesic at each depth H (there H only sets the foundation mass ``b rho_s H / 3``), Vlasov at
    each depth with the given ``k_s``, and Vlasov at the given depth with ``k_s`` from the
    mapping (``b G H / 3``).  Configurations equal to an earlier one are dropped.
    """
    cands: List[Tuple[VbiConfig, str]] = [(base, 'the given configuration')]
    for h in depths:
        cands.append((with_overrides(base, {'soil.mapping': 'vesic', 'soil.depth': float(h)}),
                      'Vesic k; H sets the foundation mass b rho_s H/3 only'))
    for h in depths:
        cands.append((with_overrides(base, {'soil.mapping': 'vlasov', 'soil.depth': float(h)}),
                      'Vlasov k = b E_s (1-nu)/((1+nu)(1-2nu)H), k_s as given'))
    cands.append((with_overrides(base, {'soil.mapping': 'vlasov', 'soil.shear_stiffness': None}),
                  'Vlasov k and k_s = b G H/3 (both from E_s)'))
    out: List[Variant] = []
    seen: List[VbiConfig] = []
    for cfg, note in cands:
        if cfg.soil in [s.soil for s in seen]:
            continue
        seen.append(cfg)
        out.append(Variant(soil_label(cfg), cfg, note=note))
    return tuple(out)


def diagnostic_variants(base: VbiConfig) -> Tuple[Variant, ...]:
    """
    Variants of the diagnostics study, all at E_s = 1e5 Pa (the paper's maxima).

    Each changes one thing against the reference: time step, coupling, tyre patch, slab,
    vehicle interaction, damping, start gap or start condition.
    """
    ref = with_overrides(base, {'soil.modulus': DIAGNOSTIC_SOIL_MODULUS})
    mf = {}
    for i in range(len(ref.vehicles)):
        mf[f'vehicles.{i}.axles'] = vehicle_axles(ref.vehicles[i])
        mf[f'vehicles.{i}.preset'] = 'moving_force'
    patch = min(0.24, ref.deck.span / ref.deck.n_elements,
                *(s.length / s.n_elements if s.length > 0 else math.inf
                  for s in (ref.slab_of(1), ref.slab_of(2))))
    rows = [
        ('reference', {}, 'equilibrium', 'the model of the studies (E_s = 1e5 Pa)'),
        ('dt 0.5 ms', {'solver.dt': ref.solver.dt / 2}, 'equilibrium', 'time step halved'),
        ('iterated coupling', {'solver.coupling': 'iterated'}, 'equilibrium',
         'exchanges repeated to convergence in each step'),
        (f'tyre patch {patch:g} m', {'solver.patch_length': patch}, 'equilibrium',
         'moving-average contact instead of point contact'),
        ('Rayleigh 2 %', {'solver.damping_ratios': (0.02, 0.02)}, 'equilibrium',
         '2 % damping at modes 1 and 2 of deck and slabs'),
        ('no approach slab', {'slab.length': 0.0}, 'equilibrium', 'deck alone, rigid approach'),
        (f'deck m = {ref.deck.density:g} kg/m', {'deck.density': ref.deck.density / ref.deck.area},
         'equilibrium', f"Eq. 5's rho read as the mass per length (deck {ref.deck.area:.1f} x "
         'lighter)'),
        ('moving forces', mf, 'equilibrium', 'constant axle loads, no vehicle-bridge interaction'),
        ('start gap 0', {f'vehicles.{i}.start_gap': 0.0 for i in range(len(ref.vehicles))},
         'equilibrium', 'front axle starts at the slab end'),
        ('starts on slab', {}, 'on-slab',
         'rear axle at the outer slab end at t = 0 (axles already on slab and deck)'),
        ('springs unloaded', {}, 'dropped',
         'suspension springs unloaded at t = 0 (body released above its equilibrium)'),
    ]
    return tuple(Variant(name, with_overrides(ref, ov), start, note)
                 for name, ov, start, note in rows)


def speed_variants(base: VbiConfig) -> Tuple[Variant, ...]:
    """Return the case study (the given configuration) and the Yang et al. (2004) beam."""
    sv = base.solver
    out = [Variant('case study', base, note='the given configuration')]
    for preset, label in (('sprung_mass', 'Yang beam, sprung mass'),
                          ('moving_force', 'Yang beam, moving force')):
        cfg = yang_config(preset, dt=sv.dt, free_vibration=sv.free_vibration,
                          coupling=sv.coupling)
        out.append(Variant(label, cfg,
                           note='L = 25 m, 10 elements, m_v = 1200 kg, k_v = 500 kN/m'))
    return tuple(out)


def plan_study(name: str, base: VbiConfig, speeds_kmh: Sequence[float] = PAPER_SPEEDS_KMH,
               values: Optional[Sequence[float]] = None,
               depths: Sequence[float] = DEFAULT_DEPTHS, seeds: int = DEFAULT_SEEDS,
               classes: Sequence[str] = DEFAULT_CLASSES,
               history_speed_kmh: Optional[float] = None,
               mappings: bool = True, rough_patch: float = DEFAULT_ROUGH_PATCH,
               run_in: float = DEFAULT_RUN_IN, voids: Sequence[float] = DEFAULT_VOIDS,
               slab_lengths: Sequence[float] = DEFAULT_SLAB_LENGTHS) -> StudyPlan:
    """
    Build the cases of one study.

    Parameters
    ----------
    name : str
        One of :data:`STUDY_NAMES`.
    base : VbiConfig
        Configuration the study starts from (``VbiConfig()`` is the paper's case study).
    speeds_kmh : sequence of float
        Speeds of the curves (km/h); for ``speed`` the grid is the speed itself.
    values : sequence of float, optional
        Parameter grid (key unit; km/h for speed), default the study's.
    depths : sequence of float
        Soil depths H (m) of the Vlasov variants (soil-modulus study).
    seeds : int
        Seeds per class and speed (roughness study).
    classes : sequence of str
        ISO 8608 classes (roughness study).
    history_speed_kmh : float, optional
        Speed of the time-history runs, default the first vehicle's speed of ``base``.
    mappings : bool
        Run the mapping variants of the soil-modulus study (else the given one only).
    rough_patch, run_in : float
        Roughness study: tyre-patch length and approach-road length (m), see
        :func:`roughness_base`.
    voids, slab_lengths : sequence of float
        Settlement study: void lengths and slab 1 lengths (m), see
        :func:`vbi_twin.core.parametric.distress.settlement_plan`.

    Raises
    ------
    ConfigError
        For an unknown study, bad values or speeds, or a configuration out of range.

    """
    if name not in SPECS:
        raise ConfigError('study', name, 'one of ' + ', '.join(STUDY_NAMES) + ', all')
    spec = SPECS[name]
    speeds = tuple(float(v) for v in speeds_kmh)
    parse_speeds(','.join(repr(v) for v in speeds))
    if name == 'settlement':
        return settlement_plan(base, speeds, values, voids, slab_lengths, history_speed_kmh)
    vals = tuple(float(v) for v in (values if values is not None else spec.default_values()))
    if not vals:
        raise ConfigError('--values', vals, 'at least one value')
    hs = history_speed(base, history_speed_kmh)
    if name == 'soil-modulus':
        variants = mapping_variants(base, depths) if mappings else (
            Variant(soil_label(base), base, note='the given configuration'),)
    elif name == 'speed':
        variants = speed_variants(base)
    elif name == 'roughness':
        if seeds < 1:
            raise ConfigError('--seeds', seeds, 'at least 1 seed')
        for c in classes:
            if c not in 'ABCDEFGH' or len(c) != 1:
                raise ConfigError('--classes', c, 'ISO 8608 classes A..H')
        rbase = roughness_base(base, rough_patch, run_in)
        note = (f'tyre patch {rbase.solver.patch_length:g} m, '
                f'{rbase.vehicles[0].start_gap:g} m of approach road')
        rough = tuple(
            Variant(f'class {c}',
                    with_overrides(rbase, {'profile.kind': 'iso8608', 'profile.iso_class': c}),
                    note=f'ISO 8608 class {c}, {note}') for c in classes)
        variants = (Variant('smooth', rbase, note=f'the given profile, {note}'),) + rough
    elif name == 'diagnostics':
        variants = diagnostic_variants(base)
    else:
        variants = (Variant(soil_label(base), base, note='the given configuration'),)
    cases: List[Case] = []
    sides = sides_differ(base)

    def add(variant: Variant, cfg: VbiConfig, value: float, speed: float, seed: int = -1,
            history: bool = False, extras: bool = False) -> None:
        cases.append(Case(name, variant.name, len(cases), spec.key, float(value), float(speed),
                          cfg, seed, history, variant.start, extras, sides))

    if name in ('roughness', 'diagnostics') and values is not None:
        raise ConfigError('--values', tuple(values),
                          f'nothing: the {name} study runs at the speeds of --speeds')
    if name in ('speed', 'roughness', 'diagnostics'):
        grid_speeds = vals if name == 'speed' else speeds
        for var in variants:
            n_seeds = seeds if name == 'roughness' and var.name != 'smooth' else 1
            for v in grid_speeds:
                cfg_v = with_speed(var.config, v)
                for s in range(n_seeds):
                    cfg = cfg_v
                    seed = -1
                    if var.config.profile.kind == 'iso8608':
                        cfg = with_overrides(cfg_v, {'profile.seed': s})
                        seed = s
                    add(var, cfg, v, v, seed, extras=name == 'diagnostics')
        return StudyPlan(spec, tuple(grid_speeds), tuple(grid_speeds), variants, tuple(cases),
                         hs)
    for var in variants:
        for x in vals:
            cfg_x = with_overrides(var.config, {spec.key: x})
            for v in speeds:
                add(var, with_speed(cfg_x, v), x, v)
    for x in history_values(spec, vals):
        cfg_x = with_overrides(variants[0].config, {spec.key: x})
        add(variants[0], with_speed(cfg_x, hs), x, hs, history=True)
    return StudyPlan(spec, vals, speeds, variants, tuple(cases), hs)


def sides_differ(cfg: VbiConfig) -> bool:
    """Whether the two approaches differ in their slab or soil (the per-side keys)."""
    return cfg.slab_of(1) != cfg.slab_of(2) or cfg.soil_of(1) != cfg.soil_of(2)


def roughness_base(base: VbiConfig, patch: float = DEFAULT_ROUGH_PATCH,
                   run_in: float = DEFAULT_RUN_IN) -> VbiConfig:
    """
    Return the configuration of the roughness study.

    The tyre patch becomes ``max(solver.patch_length, patch)`` capped at the shortest
    element, and each vehicle's start gap ``max(start_gap, run_in)`` (m of rough road before
    the corridor).  Both are choices of this study, not of the paper, and stated in the report.
    """
    if not (patch >= 0.0 and run_in >= 0.0):
        raise ConfigError('--rough-patch/--run-in', (patch, run_in), 'lengths >= 0 m')
    lengths = [base.deck.span / base.deck.n_elements]
    lengths += [s.length / s.n_elements for s in (base.slab_of(1), base.slab_of(2))
                if s.length > 0.0]
    ov: Dict[str, Any] = {'solver.patch_length': min(max(base.solver.patch_length, patch),
                                                     min(lengths))}
    for i, v in enumerate(base.vehicles):
        ov[f'vehicles.{i}.start_gap'] = max(v.start_gap, run_in)
    return with_overrides(base, ov)


def history_values(spec: StudySpec, values: Sequence[float]) -> Tuple[float, ...]:
    """Return the study's history values, or the nearest grid values if the grid lacks them."""
    if not spec.history_values:
        return ()
    out: List[float] = []
    for h in spec.history_values:
        if spec.log:
            x = min(values, key=lambda v: abs(math.log10(v) - math.log10(h)))
        else:
            x = min(values, key=lambda v: abs(v - h))
        if x not in out:
            out.append(x)
    return tuple(out)


def structure_key(cfg: VbiConfig) -> tuple:
    """Key of the structural model a configuration uses (the cache key of ``build_model``)."""
    return (cfg.deck, cfg.slab_of(1), cfg.soil_of(1), cfg.solver, cfg.slab_of(2),
            cfg.soil_of(2))


def estimated_cost(case: Case) -> float:
    """Relative cost of a case: its number of time steps (a model-free estimate)."""
    cfg = case.config
    v = min(x.speed for x in cfg.vehicles)
    length = cfg.corridor_length + max(x.start_gap for x in cfg.vehicles) + 10.0
    return (length / v + cfg.solver.free_vibration) / cfg.solver.dt


#: Largest chunk handed to a worker (keeps the progress bar moving and the load balanced; a
#: structure split over chunks is rebuilt at most once per chunk, a few ms); the cases of a
#: chunk that share a model run as one batch (:data:`~.run.BATCH`).
MAX_CHUNK = 64


def plan_chunks(cases: Sequence[Case], jobs: int) -> List[List[int]]:
    """
    Group case indices into work chunks that share the structural model.

    Cases with the same :func:`structure_key` go to the same chunk (the worker builds and
    factors the matrices once); groups larger than about ``n / (4 jobs)`` or
    :data:`MAX_CHUNK` cases are split so that the workers stay busy, never between cases
    that need the same run (:func:`~.spec.run_key`, run once).  Chunks are returned most
    expensive first (longest-processing-time order, a run counted once); results are put back
    in case order by the caller, so the chunking never changes the output.
    """
    jobs = max(1, int(jobs))
    groups: Dict[tuple, Dict[tuple, List[int]]] = {}
    for i, c in enumerate(cases):
        groups.setdefault(structure_key(c.config), {}).setdefault(run_key(c), []).append(i)
    target = max(1, min(MAX_CHUNK, math.ceil(len(cases) / (4 * jobs)))) if jobs > 1 \
        else max(1, len(cases))
    chunks: List[List[int]] = []
    cost: List[float] = []
    for units in groups.values():
        chunk: List[int] = []
        for idx in units.values():
            if chunk and len(chunk) + len(idx) > target:
                chunks.append(chunk)
                chunk = []
            chunk.extend(idx)
        chunks.append(chunk)
    for ch in chunks:
        seen = {run_key(cases[i]): i for i in ch}
        cost.append(sum(estimated_cost(cases[i]) for i in seen.values()))
    order = sorted(range(len(chunks)), key=lambda k: (-cost[k], min(chunks[k])))
    return [sorted(chunks[k]) for k in order]
