"""
Validation cases against independent references (closed forms, published tables, CSV).

Each case returns a :class:`Check`: the reference, our value, the relative error and the
tolerance.  ``vbi-twin validate`` prints them; the tests assert on the same quantities.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from pathlib import Path
from typing import Callable, List, Optional

import numpy as np
import scipy.linalg

from vbi_twin.core import kernels
from vbi_twin.core.config import (AxleConfig, DeckConfig, SlabConfig, SolverConfig, VbiConfig,
                                  VehicleConfig)
from vbi_twin.core.foundation import Foundation
from vbi_twin.core.modal import structure_modes
from vbi_twin.core.simulate import simulate
from vbi_twin.core.structures import assemble, BeamSpec

#: Paper Table 2: K1 values and Matsunaga's (1999) CBT and TBT lowest Omega, K2 = 1, L/h = 10.
TABLE2_K1 = (0.0, 1e1, 1e2, 1e3, 1e4, 1e5)
TABLE2_CBT = (13.9577, 14.3115, 17.1703, 34.5661, 100.9694, 316.5356)
TABLE2_TBT = (13.8162, 14.1709, 17.0326, 34.3963, 100.5564, 314.9778)

#: Yang et al. (2004) validation beam (paper section 3.2).
YANG_DECK = DeckConfig(span=25.0, area=2.0, inertia=0.12, modulus=27.5e9, density=2400.0,
                       n_elements=10)
YANG_AXLE = AxleConfig(body_mass=1200.0, wheel_mass=0.0, stiffness=500e3, damping=0.0)
YANG_MOVING_FORCE_PEAK = 1.277637e-3   # m, downward (Fryba's series, 100 modes)
YANG_MOVING_FORCE_T_PEAK = 1.310
YANG_SPRUNG_MIN = -1.2738e-3           # m (Yang et al. 2004 case: coupled FE, 10 elements)
REFERENCE_CSV = 'analytic_moving_force_yang2004.csv'


@dataclass(frozen=True)
class Check:
    """One validation result."""

    name: str
    reference: float
    value: float
    tolerance: float
    source: str

    @property
    def rel_error(self) -> float:
        """``|value - reference| / |reference|``."""
        return abs(self.value - self.reference) / abs(self.reference)

    @property
    def ok(self) -> bool:
        """Whether the relative error is within tolerance."""
        return self.rel_error <= self.tolerance

    def as_dict(self) -> dict:
        """Plain mapping for JSON output."""
        return {'name': self.name, 'reference': self.reference, 'value': self.value,
                'rel_error': self.rel_error, 'tolerance': self.tolerance, 'ok': self.ok,
                'source': self.source}


def pasternak_omega_closed_form(k1: float, k2: float) -> float:
    """Lowest ``Omega = omega L^2 sqrt(rho A / EI)`` of a simply supported EB beam on Pasternak."""
    return math.sqrt(math.pi ** 4 * (1.0 + k2) + k1)


def foundation_beam_omega(k1: float, k2: float, theory: str = 'euler', slenderness: float = 10.0,
                          n_elements: int = 40, poisson: float = 0.3,
                          kappa: float = 5.0 / 6.0) -> float:
    """
    Lowest dimensionless frequency of a beam on a Pasternak foundation by our elements.

    A rectangular unit-width beam with ``L / h = slenderness``; ``K1 = k L^4 / EI``,
    ``K2 = k_s L^2 / (pi^2 EI)``.  Without a foundation mass (as Matsunaga).
    """
    length, e_mod, rho, b = 1.0, 1.0, 1.0, 1.0
    h = length / slenderness
    area, inertia = b * h, b * h ** 3 / 12.0
    ei = e_mod * inertia
    fd = Foundation(k1 * ei / length ** 4, k2 * math.pi ** 2 * ei / length ** 2, 0.0)
    kga = rho_i = 0.0
    if theory == 'timoshenko':
        kga = kappa * e_mod / (2.0 * (1.0 + poisson)) * area
        rho_i = rho * inertia
    spec = BeamSpec('beam', 0.0, length, n_elements, e_mod * area, ei, rho * area, kga, rho_i, fd)
    asm = assemble((spec,))
    modes = structure_modes(asm, 0, 6)
    w_dofs = asm.edofs[0, 1:, 0]  # transverse DOFs of the interior nodes
    for omega, shape in zip(modes.omega_dimensionless, modes.shapes.T):
        w = shape[w_dofs]
        w = w[np.abs(w) > 1e-6 * np.max(np.abs(w))]
        if np.all(np.sign(w) == np.sign(w[0])):  # one half-wave: the mode Table 2 lists
            return float(omega)
    raise RuntimeError('no single half-wave mode among the lowest six')


def _static_solve(spec: BeamSpec, x: float, load: float, window: float = 0.0) -> tuple:
    asm = assemble((spec,))
    dofs = np.zeros(kernels.MAXW * 64, dtype=np.int64)
    wts = np.zeros(kernels.MAXW * 64)
    n = kernels.operator(asm.geo, asm.edofs, x, window, 1, 0, dofs, wts, np.zeros(4), np.zeros(4))
    f = np.zeros(asm.n_free)
    np.add.at(f, dofs[:n], -load * wts[:n])
    u = scipy.linalg.solveh_banded(asm.k_band, f, lower=False)
    buf = (np.zeros(kernels.MAXW, dtype=np.int64), np.zeros(kernels.MAXW), np.zeros(4),
           np.zeros(4))
    w = kernels.sample(asm.geo, asm.edofs, u, x, 0.0, 1, 0, *buf)
    m = 0.5 * spec.ei * (kernels.sample(asm.geo, asm.edofs, u, x, 0.0, -1, 2, *buf)
                         + kernels.sample(asm.geo, asm.edofs, u, x, 0.0, 1, 2, *buf))
    return w, m


def static_checks() -> List[Check]:
    """Point load and uniform load on the deck, point load on a beam on elastic foundation."""
    d = YANG_DECK
    ei = d.modulus * d.inertia
    p = 1.0e5
    spec = BeamSpec('deck', 0.0, d.span, d.n_elements, d.modulus * d.area, ei,
                    d.mass_per_length)
    w, _ = _static_solve(spec, d.span / 2, p)
    out = [Check('static midspan, point load P L^3/48EI', -p * d.span ** 3 / (48 * ei), w, 1e-9,
                 'closed form')]
    q = 2.0e4
    w, _ = _static_solve(spec, d.span / 2, q * d.span, window=d.span)
    out.append(Check('static midspan, uniform load 5wL^4/384EI', -5 * q * d.span ** 4 / (384 * ei),
                     w, 1e-9, 'closed form'))
    k, ei_s, length = 1.5e8, 2.64e8, 40.0
    lam = (k / (4 * ei_s)) ** 0.25
    fspec = BeamSpec('slab', 0.0, length, 640, 1e10, ei_s, 5880.0, 0.0, 0.0,
                     Foundation(k, 0.0, 0.0))
    w, m = _static_solve(fspec, length / 2, p)
    out.append(Check('beam on elastic foundation, deflection P lambda/2k (Hetenyi)',
                     -p * lam / (2 * k), w, 1e-4, 'Hetenyi (1946), infinite beam'))
    out.append(Check('beam on elastic foundation, moment P/(4 lambda) (Hetenyi)',
                     p / (4 * lam), m, 2e-3, 'Hetenyi (1946), infinite beam'))
    return out


def frequency_checks() -> List[Check]:
    """Table 2 (CBT and TBT rows) and the deck/foundation-mass closed forms."""
    out = []
    for k1, cbt, tbt in zip(TABLE2_K1, TABLE2_CBT, TABLE2_TBT):
        ref = pasternak_omega_closed_form(k1, 1.0)
        out.append(Check(f'Table 2 CBT, K1={k1:g}, K2=1', ref, foundation_beam_omega(k1, 1.0),
                         1e-5, f'closed form (paper: {cbt})'))
        out.append(Check(f'Table 2 TBT, K1={k1:g}, K2=1', tbt,
                         foundation_beam_omega(k1, 1.0, 'timoshenko'), 1e-4,
                         'Matsunaga (1999) via paper Table 2'))
    d = YANG_DECK
    ei = d.modulus * d.inertia
    f1 = math.pi / (2 * d.span ** 2) * math.sqrt(ei / d.mass_per_length)
    spec = BeamSpec('deck', 0.0, d.span, 20, d.modulus * d.area, ei, d.mass_per_length)
    out.append(Check('deck f1 (pi/2L^2) sqrt(EI/m)', f1,
                     float(structure_modes(assemble((spec,)), 0, 1).frequencies[0]), 1e-5,
                     'closed form'))
    k, ks, mf, rho_a, length = 1.5e8, 1e7, 8000.0, 5880.0, 6.0
    ei_s = 32.98e9 * 12 * 0.2 ** 3 / 12
    k1 = k * length ** 4 / ei_s
    k2 = ks * length ** 2 / (math.pi ** 2 * ei_s)
    w1 = (math.pi / length) ** 2 * math.sqrt(ei_s / (rho_a + mf)) * math.sqrt(
        1 + k2 + k1 / math.pi ** 4)
    fspec = BeamSpec('slab', 0.0, length, 24, 32.98e9 * 2.4, ei_s, rho_a, 0.0, 0.0,
                     Foundation(k, ks, mf))
    out.append(Check('slab on foundation with mass, omega1', w1 / (2 * math.pi),
                     float(structure_modes(assemble((fspec,)), 0, 1).frequencies[0]), 1e-5,
                     'closed form'))
    return out


def yang_config(preset: str = 'sprung_mass', n_elements: int = 10, dt: float = 1e-3,
                free_vibration: float = 1.0, coupling: str = 'staggered') -> VbiConfig:
    """Return the Yang et al. (2004) validation beam crossed by a sprung mass or a moving force."""
    veh = VehicleConfig(preset=preset, speed=10.0, start_gap=0.0, axles=(YANG_AXLE,),
                        name=preset)
    return VbiConfig(deck=replace(YANG_DECK, n_elements=n_elements),
                     slab=SlabConfig(length=0.0), vehicles=(veh,),
                     solver=SolverConfig(dt=dt, free_vibration=free_vibration,
                                         coupling=coupling))


def load_reference_csv(path: Optional[Path] = None) -> np.ndarray:
    """Columns ``t_s, x_load_m, w_mid_m, w_mid_static_m`` (downward positive) of the CSV."""
    if path is None:
        path = Path(__file__).resolve().parent.parent / 'data' / REFERENCE_CSV
    return np.loadtxt(path, delimiter=',', skiprows=1)


def moving_force_checks(reference: Optional[np.ndarray] = None) -> List[Check]:
    """Check the moving constant force on the validation beam against the analytic series."""
    ref = load_reference_csv() if reference is None else reference
    res = simulate(yang_config('moving_force', free_vibration=1.0))
    w = -res.deck_mid
    n = min(len(ref), len(w))
    err = float(np.max(np.abs(w[:n] - ref[:n, 2])))
    peak = float(np.max(ref[:, 2]))
    return [
        Check('moving force: peak midspan deflection', YANG_MOVING_FORCE_PEAK, float(np.max(w)),
              1e-3, 'Fryba series, 100 modes'),
        Check('moving force: time of the peak', YANG_MOVING_FORCE_T_PEAK,
              float(res.t[int(np.argmax(w))]), 2e-3, 'Fryba series, 100 modes'),
        Check('moving force: history, max |error| / peak (reference 0)', 1.0, 1.0 + err / peak,
              1e-2, f'{REFERENCE_CSV}, {n} samples'),
        Check('moving force: DAF', YANG_MOVING_FORCE_PEAK / 1.161222e-3, res.impact_factor, 1e-3,
              'Fryba series / PL^3/48EI'),
    ]


def sprung_mass_checks() -> List[Check]:
    """Check the sprung mass on the validation beam against the coupled FE reference."""
    res = simulate(yang_config('sprung_mass', free_vibration=0.0))
    return [Check('sprung mass: midspan minimum (10 el, dt 1 ms)', YANG_SPRUNG_MIN,
                  float(np.min(res.deck_mid)), 5e-3,
                  'Yang et al. 2004 case: coupled FE, 10 elements')]


SUITE: List[Callable[[], List[Check]]] = [frequency_checks, static_checks, moving_force_checks,
                                          sprung_mass_checks]


def run_suite() -> List[Check]:
    """Run every validation case."""
    out: List[Check] = []
    for fn in SUITE:
        out.extend(fn())
    return out
