"""
Vehicle presets and the flat per-axle arrays that the kernels advance.

Each axle is an independent sprung mass: body ``M_v`` on a spring ``k_v`` and damper ``c_v``
over a wheel ``m_w`` that follows the surface (no-jump contact), or, on a tyre, a wheel that
is a degree of freedom on the tyre spring ``k_t`` and damper ``c_t`` with unilateral contact.
A vehicle is a list of axles at fixed offsets behind its front axle, moving at constant speed.

Typical tyres
-------------
The HL93 preset's tyres are the lower (tyre) springs and dampers of the HS20-44 truck model of
Wang, Shahawy and Huang (1993), the model whose upper springs, dampers and masses are the
paper's Table 3, as tabulated by Deng and Cai (2010) (:data:`HL93_TYRES`).  Any other axle put
on a tyre (``tyres: true``, ``solver.tyres``) takes the tyre of the HL93 axle of its role
(steer, drive, trailer, :func:`vbi_twin.core.traffic.axle_roles`) scaled as the traffic rule
scales the suspension: the tyre stiffness per unit axle mass ``k_t / (M_v + m_w)`` (the static
tyre deflection) and the tyre damping ratio ``c_t / (2 sqrt(k_t m_w))`` of that HL93 axle are
kept.  An axle on a tyre needs a wheel mass: where ``wheel_mass`` is 0, the wheel-mass
fraction ``m_w / (M_v + m_w)`` of its HL93 role moves from the body to the wheel (the axle's
mass and static load stay).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Sequence, Tuple

import numpy as np

from vbi_twin.core import kernels, vehicle_models
from vbi_twin.core.config import AxleConfig, VehicleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.profiles import ProfileArrays

#: HL93 design truck as three sprung masses (paper Table 3; axles 4.3 m apart).
HL93_AXLES: Tuple[AxleConfig, ...] = (
    AxleConfig(offset=0.0, body_mass=2612.0, wheel_mass=490.0, stiffness=242604.0,
               damping=2190.0),
    AxleConfig(offset=4.3, body_mass=28077.0 / 2, wheel_mass=808.0, stiffness=1903172.0,
               damping=7882.0),
    AxleConfig(offset=8.6, body_mass=28077.0 / 2, wheel_mass=653.0, stiffness=1969034.0,
               damping=7182.0),
)


#: Tyre ``(k_t N/m, c_t N s/m)`` of each HL93 axle: the HS20-44 lower springs and dampers
#: (Wang, Shahawy and Huang 1993; Deng and Cai 2010, Table 1).
HL93_TYRES: Tuple[Tuple[float, float], ...] = (
    (875082.0, 2000.0), (3503307.0, 2000.0), (3507429.0, 2000.0))

#: Columns of the kernels' ``veh`` array: ``(M_v, m_w, k_v, c_v, interaction, W, k_t, c_t)``.
VEH_COLUMNS = 8

#: Columns of the vehicle state ``z``: body ``(z_v, z_v', z_v'')``, wheel ``(z_w, z_w', z_w'')``.
STATE_COLUMNS = 6

_ROLE_AXLE = {'steer': 0, 'drive': 1, 'trailer': 2}


def _role_tyre(axle: AxleConfig, role: str, fill: bool) -> AxleConfig:
    """``axle`` on the tyre of its HL93 role (module docstring), or as it is without one."""
    if not axle.interaction or not (fill or axle.tyred):
        return axle
    i = _ROLE_AXLE[role]
    ref, (kt_ref, ct_ref) = HL93_AXLES[i], HL93_TYRES[i]
    if axle.wheel_mass == 0.0:
        wheel = ref.wheel_mass / ref.mass * axle.mass
        axle = replace(axle, body_mass=axle.mass - wheel, wheel_mass=wheel)
    if axle.tyred:
        return axle
    kt = kt_ref / ref.mass * axle.mass
    zeta = ct_ref / (2.0 * math.sqrt(kt_ref * ref.wheel_mass))
    return replace(axle, tyre_stiffness=kt,
                   tyre_damping=2.0 * zeta * math.sqrt(kt * axle.wheel_mass))


def vehicle_axles(v: VehicleConfig, tyres: bool = False) -> Tuple[AxleConfig, ...]:
    """
    Axles of a vehicle after applying its preset, its tyres and its walking beams.

    ``tyres`` (the solver-wide switch) or ``v.tyres`` put every interacting axle on a tyre;
    an axle with its own ``tyre_stiffness`` keeps it (module docstring: typical tyres).  The
    axles of a walking beam carry their shares of the beam's group
    (:func:`vbi_twin.core.vehicle_models.build.with_beams`).
    """
    axles = _preset_axles(v, tyres)
    if not v.beam_axles:
        return axles
    from vbi_twin.core.vehicle_models.build import with_beams
    return with_beams(v, axles)


def _preset_axles(v: VehicleConfig, tyres: bool) -> Tuple[AxleConfig, ...]:
    """Axles of a vehicle after applying its preset and its tyres (:func:`vehicle_axles`)."""
    fill = (tyres or v.tyres or v.model == 'quarter_car') and v.preset != 'moving_force'
    if v.preset == 'hl93':
        if not fill:
            return HL93_AXLES
        return tuple(replace(a, tyre_stiffness=k, tyre_damping=c)
                     for a, (k, c) in zip(HL93_AXLES, HL93_TYRES))
    if v.preset == 'class9':
        from vbi_twin.core.vehicle_models.presets import CLASS9
        axles = CLASS9.axles(tyres=fill)
        if v.beam_axles and v.model == 'tractor_semitrailer':
            from vbi_twin.core.vehicle_models.beams import beams_of
            axles = CLASS9.axles(tyres=fill, beams=beams_of(v, axles))
        return axles
    if v.preset == 'moving_force':
        return tuple(AxleConfig(**{**a.__dict__, 'interaction': False}) for a in v.axles)
    axles = v.axles
    if v.model == 'custom':
        from vbi_twin.core.vehicle_models.custom import custom_axles
        axles = custom_axles(v)
        if fill and any(a.wheel_mass == 0.0 for a in axles):
            raise ConfigError('vehicle.axles.wheel_mass', [a.wheel_mass for a in axles],
                              'a wheel mass > 0 on every axle of a custom model on tyres')
    if not fill and not any(a.tyred for a in axles):
        return axles
    from vbi_twin.core.traffic import axle_roles  # traffic imports this module
    roles = axle_roles(tuple(b.offset - a.offset for a, b in zip(axles, axles[1:])))
    return tuple(_role_tyre(a, r, fill) for a, r in zip(axles, roles))


@dataclass(frozen=True)
class Fleet:
    """
    All axles of all vehicles as arrays (the kernels' ``veh`` and ``kin``).

    Attributes
    ----------
    veh : ndarray, shape (n_axles, 8)
        ``(M_v, m_w, k_v, c_v, interaction, W, k_t, c_t)``; ``W = (M_v + m_w) g`` is the
        static load (N); ``k_t > 0`` puts the wheel on a tyre.
    kin : ndarray, shape (n_axles, 4)
        ``(x_entry, direction, speed, entry_time)``.
    vehicle : ndarray of int
        Index of the vehicle of each axle.
    names : tuple of str
        Vehicle names.

    """

    veh: np.ndarray
    kin: np.ndarray
    vehicle: np.ndarray
    names: Tuple[str, ...]

    @property
    def n_axles(self) -> int:
        """Number of axles."""
        return self.veh.shape[0]

    @property
    def static_loads(self) -> np.ndarray:
        """Static axle loads (N)."""
        return self.veh[:, 5]

    @property
    def tyred(self) -> np.ndarray:
        """Whether each axle's wheel rides on a tyre (bool array)."""
        return tyred_axles(self.veh)


def tyred_axles(veh: np.ndarray) -> np.ndarray:
    """Axles of a kernels' ``veh`` array whose wheel rides on a tyre (bool array)."""
    if veh.shape[1] <= 6:
        return np.zeros(veh.shape[0], dtype=bool)
    return (veh[:, 6] > 0.0) & (veh[:, 4] > 0.0)


def wheel_row(surf: np.ndarray, z: np.ndarray, tyred: np.ndarray) -> np.ndarray:
    """
    Wheel displacements (m, up +) of one step: the surface ``surf[:, 0]`` under each wheel.

    A wheel on a tyre (``tyred``, from :func:`tyred_axles`) is its own degree of freedom: its
    displacement is the vehicle state's column 3.
    """
    row = surf[:, 0].copy()
    if tyred.any():
        row[tyred] = z[tyred, 3]
    return row


def rest_state(fleet: Fleet, profile: ProfileArrays) -> np.ndarray:
    """
    Vehicle states (n_axles, :data:`STATE_COLUMNS`) at rest on the profile at the start.

    Body and wheel stand at the profile height under the axle's start position (static
    equilibrium), at rest.
    """
    z = np.zeros((fleet.n_axles, STATE_COLUMNS))
    for j in range(fleet.n_axles):
        r = kernels.profile(profile.prof, profile.amp, profile.wn, profile.ph,
                            float(fleet.kin[j, 0]))[0]
        z[j, 0] = z[j, 3] = r
    veh = fleet.veh
    if veh.shape[1] > vehicle_models.GROUP:
        for j0 in np.flatnonzero((veh[:, vehicle_models.GROUP] > 0.0)
                                 & (veh[:, vehicle_models.GROUP + 1] == 0.0)):
            z[j0:j0 + int(veh[j0, vehicle_models.GROUP + 2]), 0] = \
                vehicle_models.rest_bodies(veh, z, j0)
    return z


def build_fleet(vehicles: Sequence[VehicleConfig], corridor_length: float,
                gravity: float, tyres: bool = False) -> Fleet:
    """
    Flatten vehicles into axle arrays; each starts ``start_gap`` before its corridor end.

    ``tyres`` (``solver.tyres``) puts every interacting axle on a tyre (:func:`vehicle_axles`).
    """
    veh, kin, owner, names, groups = [], [], [], [], []
    for vi, v in enumerate(vehicles):
        front = -v.start_gap if v.direction > 0 else corridor_length + v.start_gap
        axles = vehicle_axles(v, tyres)
        body = vehicle_models.of_vehicle(v, axles)
        groups.append((len(veh), body))
        for a in axles:
            veh.append((a.body_mass, a.wheel_mass, a.stiffness, a.damping,
                        1.0 if a.interaction else 0.0, a.mass * gravity, a.tyre_stiffness,
                        a.tyre_damping))
            kin.append((front - v.direction * a.offset, float(v.direction), v.speed,
                        v.entry_time))
            owner.append(vi)
        names.append(v.name if v.name != 'truck' or len(vehicles) == 1 else f'truck{vi}')
    arr = np.array(veh, dtype=float).reshape(-1, VEH_COLUMNS)
    if any(body is not None for _, body in groups):
        wide = np.zeros((arr.shape[0], vehicle_models.WIDE_COLUMNS))
        wide[:, :VEH_COLUMNS] = arr
        for j0, body in groups:
            if body is not None:
                wide[j0:j0 + body.n_axles, vehicle_models.GROUP:] = vehicle_models.pack(body)
        arr = wide
    return Fleet(arr, np.array(kin, dtype=float).reshape(-1, 4),
                 np.array(owner, dtype=np.int64), tuple(names))


def time_off_deck(fleet: Fleet, deck_start: float, deck_end: float) -> float:
    """Time (s) at which the last axle leaves the deck."""
    x0, d, v, te = fleet.kin.T
    target = np.where(d > 0, deck_end, deck_start)
    return float(np.max(te + np.maximum(d * (target - x0), 0.0) / v))
