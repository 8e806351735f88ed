"""
Walking-beam axle groups: two consecutive axles on a rigid beam pivoted under a body.

A walking beam carries the axles ``i`` and ``i + 1`` (offsets ``x_1 < x_2``, m behind the
front axle) rigidly at its ends and pivots at ``x_p`` (``x_1 < x_p < x_2``), where it hangs
from its body on one suspension (``k_g`` N/m, ``c_g`` N s/m) for the group; the axles have no
suspension of their own.  The beam's coordinates are the bounce ``z_B`` (m, up +) of the
pivot and its pitch ``phi`` (rad, rear up +, as the bodies'); axle ``i`` moves with the beam
point ``u_i = z_B + phi d_i``, ``d_i = x_i - x_p`` (``d_1 < 0 < d_2``).  The beam has its own
mass ``m_B`` and pitch inertia ``J_B``, both taken at the pivot, and carries the axles'
(unsprung) masses ``m_w,i`` at their offsets::

    M_B = [[m_B + m_1 + m_2,        m_1 d_1 + m_2 d_2],
           [m_1 d_1 + m_2 d_2,  J_B + m_1 d_1^2 + m_2 d_2^2]]

Statics: the pivot carries the group suspension's load ``F_p`` plus the beam's weight, split
over the axles by the lever rule, ``lambda_1 = d_2 / (d_2 - d_1)``, ``lambda_2 = -d_1 / (d_2 -
d_1)``: ``W_i = lambda_i (F_p + m_B g) + m_w,i g``.  A beam pivoted midway shares its load
equally.  In the kernel the beam is condensed onto the body point above its pivot
(:mod:`vbi_twin.core.vehicle_models.beam_kernel`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence, Tuple

import numpy as np

from vbi_twin.core.errors import ConfigError


@dataclass(frozen=True)
class WalkingBeam:
    """
    One walking beam (module docstring).

    Attributes
    ----------
    first : int
        Index of its front axle in the vehicle's axle list; the rear one is ``first + 1``.
    pivot : float
        Pivot offset behind the vehicle's front axle (m), strictly between its axles.
    mass : float
        Beam mass ``m_B`` (kg), > 0, at the pivot.
    inertia : float
        Beam pitch inertia ``J_B`` about the pivot (kg m^2), > 0.
    stiffness, damping : float
        The group's suspension between the body point above the pivot and the pivot
        (N/m, > 0; N s/m, >= 0).

    """

    first: int
    pivot: float
    mass: float
    inertia: float
    stiffness: float
    damping: float

    def __post_init__(self) -> None:
        if not self.mass > 0.0:
            raise ConfigError('vehicle.beam_masses', self.mass, 'a positive beam mass (kg)')
        if not self.inertia > 0.0:
            raise ConfigError('vehicle.beam_inertias', self.inertia,
                              'a positive beam pitch inertia (kg m^2)')
        if not self.stiffness > 0.0:
            raise ConfigError('vehicle.beam_stiffness', self.stiffness,
                              'a positive group suspension stiffness (N/m)')
        if not self.damping >= 0.0:
            raise ConfigError('vehicle.beam_damping', self.damping,
                              'a group suspension damping >= 0 (N s/m)')

    @property
    def axles(self) -> Tuple[int, int]:
        """Indices of the beam's two axles."""
        return self.first, self.first + 1

    def levers(self, offsets: Sequence[float]) -> Tuple[float, float]:
        """Return ``(d_1, d_2)``: the axles' offsets from the pivot (m)."""
        return offsets[self.first] - self.pivot, offsets[self.first + 1] - self.pivot

    def shares(self, offsets: Sequence[float]) -> Tuple[float, float]:
        """Return the lever-rule shares ``(lambda_1, lambda_2)`` of a load at the pivot."""
        d1, d2 = self.levers(offsets)
        return d2 / (d2 - d1), -d1 / (d2 - d1)

    def mass_matrix(self, offsets: Sequence[float], wheel_mass: Sequence[float]) -> np.ndarray:
        """Return ``M_B`` (2, 2) over ``(z_B, phi)``, with the axles' masses (kg, kg m, kg m^2)."""
        d = np.array(self.levers(offsets))
        m = np.array([wheel_mass[self.first], wheel_mass[self.first + 1]])
        return np.array([[self.mass + m.sum(), m @ d], [m @ d, self.inertia + m @ d ** 2]])


def check_pairs(pairs: Sequence[int], n_axles: int) -> Tuple[int, ...]:
    """
    Return the front axle of each beam from ``beam_axles`` (pairs of consecutive indices).

    Raises
    ------
    ConfigError
        ``vehicle.beam_axles``: an odd count, an index outside the axles, a pair that is not
        two consecutive axles (front first) or an axle on two beams.

    """
    pairs = tuple(pairs)
    if len(pairs) % 2 or not pairs:
        raise ConfigError('vehicle.beam_axles', list(pairs), 'pairs of axle indices, two per '
                          'walking beam (front axle, rear axle)')
    firsts = pairs[::2]
    for a, b in zip(firsts, pairs[1::2]):
        if not (0 <= a < n_axles and 0 <= b < n_axles):
            raise ConfigError('vehicle.beam_axles', list(pairs),
                              f'axle indices 0..{n_axles - 1} of this vehicle')
        if b != a + 1:
            raise ConfigError('vehicle.beam_axles', list(pairs),
                              f'two consecutive axles per beam, front first ({a} and {b} are '
                              'not)')
    used = [i for a in firsts for i in (a, a + 1)]
    if len(set(used)) != len(used):
        raise ConfigError('vehicle.beam_axles', list(pairs), 'each axle on one beam at most')
    return tuple(firsts)


def beams_of(v: Any, axles: Sequence[Any]) -> Tuple[WalkingBeam, ...]:
    """
    Return the walking beams described by a vehicle's ``beam_*`` keys on its ``axles``.

    Unset pivots are midway between the beam's axles; an unset group suspension is the sum
    of its axles' (``stiffness``, ``damping`` of the axle list).
    """
    if not v.beam_axles:
        return ()
    firsts = check_pairs(v.beam_axles, len(axles))
    nb = len(firsts)
    for key, required in (('beam_masses', True), ('beam_inertias', True),
                          ('beam_pivots', False), ('beam_stiffness', False),
                          ('beam_damping', False)):
        got = len(getattr(v, key))
        if got != nb and (required or got):
            raise ConfigError(f'vehicle.{key}', getattr(v, key),
                              f'{nb} value(s), one per walking beam of beam_axles'
                              + ('' if required else ' (or none for the default)'))
    out = []
    for b, i in enumerate(firsts):
        x1, x2 = axles[i].offset, axles[i + 1].offset
        pivot = v.beam_pivots[b] if v.beam_pivots else 0.5 * (x1 + x2)
        if not x1 < pivot < x2:
            raise ConfigError('vehicle.beam_pivots', pivot,
                              f'a pivot between the axles of beam {b} ({x1:g} and {x2:g} m, '
                              'open)')
        k = v.beam_stiffness[b] if v.beam_stiffness else axles[i].stiffness \
            + axles[i + 1].stiffness
        c = v.beam_damping[b] if v.beam_damping else axles[i].damping + axles[i + 1].damping
        out.append(WalkingBeam(first=i, pivot=float(pivot), mass=float(v.beam_masses[b]),
                               inertia=float(v.beam_inertias[b]), stiffness=float(k),
                               damping=float(c)))
    return tuple(out)
