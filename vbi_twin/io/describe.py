"""
Units and allowed ranges of every parameter, for ``vbi-twin config`` and the README.

The checks themselves live in :mod:`vbi_twin.core.config`; this table documents them.
"""

from __future__ import annotations

from typing import Dict, List, Tuple

from vbi_twin.core.config import VbiConfig
from vbi_twin.io.config import to_params

#: key suffix -> (unit, allowed)
PARAM_INFO: Dict[str, Tuple[str, str]] = {
    'deck.span': ('m', '[1, 1000]'),
    'deck.area': ('m^2', '> 0'),
    'deck.inertia': ('m^4', '> 0'),
    'deck.modulus': ('Pa', '> 0'),
    'deck.density': ('kg/m^3', '> 0'),
    'deck.n_elements': ('-', 'even integer in [2, 2000]'),
    'slab.length': ('m', '[0, 100]; 0 = no approach slab'),
    'slab.thickness': ('m', '> 0'),
    'slab.width': ('m', '> 0'),
    'slab.modulus': ('Pa', '> 0'),
    'slab.density': ('kg/m^3', '> 0'),
    'slab.poisson': ('-', '(-1, 0.5)'),
    'slab.n_elements': ('-', 'integer in [1, 2000]'),
    'slab.theory': ('-', 'euler | timoshenko'),
    'slab.shear_coefficient': ('-', '(0, 2]'),
    'soil.modulus': ('Pa', '> 0 (E_s)'),
    'soil.poisson': ('-', '[0, 0.5)'),
    'soil.density': ('kg/m^3', '[0, 1e5]'),
    'soil.depth': ('m', '> 0 (Vlasov depth H; m_f = b rho_s H / 3)'),
    'soil.mapping': ('-', 'vesic | vlasov | direct'),
    'soil.shear_stiffness': ('N', '[0, 1e15] or unset (from the mapping)'),
    'soil.winkler': ('Pa', '[0, 1e15]; required for mapping = direct'),
    'soil.mass': ('kg/m', '[0, 1e9] or unset (b rho_s H / 3)'),
    'profile.kind': ('-', 'flat | step | ramp | bump | iso8608'),
    'profile.position': ('m', '[-1e4, 1e4] road coordinate'),
    'profile.height': ('m', '[-1, 1]'),
    'profile.length': ('m', '(0, 1000]'),
    'profile.iso_class': ('-', 'A .. H'),
    'profile.seed': ('-', 'integer >= 0'),
    'profile.n_harmonics': ('-', 'integer in [1, 100000]'),
    'solver.dt': ('s', '(0, 0.001], <= 1/20 of deck modes 1-2 and vehicle periods'),
    'solver.free_vibration': ('s', '[0, 600]'),
    'solver.coupling': ('-', 'staggered | iterated | block'),
    'solver.block_steps': ('-', 'integer in [1, 1000] (steps per exchange, block coupling)'),
    'solver.tolerance': ('-', '(0, 0.01]'),
    'solver.max_iterations': ('-', 'integer in [1, 10000]'),
    'solver.damping_ratios': ('-', 'two values in [0, 0.5]'),
    'solver.damping_modes': ('-', 'two different bending mode numbers'),
    'solver.patch_length': ('m', '[0, 2], <= shortest element'),
    'solver.gravity': ('m/s^2', '[0, 100]'),
    'solver.duration': ('s', '(0, 1e6] or unset (until off the deck + free_vibration)'),
    'solver.max_steps': ('-', 'integer >= 1 (guard against runaway runs)'),
    'preset': ('-', 'hl93 | sprung_mass | moving_force | custom'),
    'speed': ('m/s', '(0, 100]'),
    'entry_time': ('s', '[0, 1e7]'),
    'direction': ('-', '+1 | -1'),
    'start_gap': ('m', '[0, 1e4] rigid road before the corridor'),
    'name': ('-', 'label'),
    'axles.offset': ('m', '[0, 100] behind the front axle'),
    'axles.body_mass': ('kg', '[0, 1e6]'),
    'axles.wheel_mass': ('kg', '[0, 1e6]'),
    'axles.stiffness': ('N/m', '(0, 1e12]'),
    'axles.damping': ('N s/m', '[0, 1e9]'),
    'axles.interaction': ('-', 'true | false'),
}


def describe(cfg: VbiConfig) -> List[Tuple[str, object, object, str, str]]:
    """Rows ``(key, value, default, unit, allowed)`` of every parameter of ``cfg``."""
    defaults = to_params(VbiConfig())
    rows = []
    for key, value in to_params(cfg).items():
        info = PARAM_INFO.get(key)
        if info is None and key.startswith('vehicles.'):
            parts = key.split('.')
            info = PARAM_INFO.get('.'.join(parts[2:]))
        unit, allowed = info or ('-', '')
        rows.append((key, value, defaults.get(key, ''), unit, allowed))
    return rows
