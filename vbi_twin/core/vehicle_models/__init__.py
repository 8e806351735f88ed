"""
Vehicle models beyond independent sprung masses: rigid bodies with bounce, pitch and hinges.

:mod:`~vbi_twin.core.vehicle_models.bodies` (the linear system of one vehicle),
:mod:`~vbi_twin.core.vehicle_models.build` (models from an axle list, keeping its static
loads), :mod:`~vbi_twin.core.vehicle_models.kernel` (the fleet's Newmark step on the kernels'
``veh`` rows) and :func:`pack` (the ``veh`` columns of one vehicle).  See ``docs/vehicles.md``.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.vehicle_models.bodies import Body, RigidVehicle
from vbi_twin.core.vehicle_models.build import build, MODELS, of_vehicle
from vbi_twin.core.vehicle_models.readout import body_readout
from vbi_twin.core.vehicle_models.beam_kernel import AP_COL, BEAM
from vbi_twin.core.vehicle_models.beams import WalkingBeam
from vbi_twin.core.vehicle_models.kernel import (A_COL, GROUP, group_step, M_COL, NF_MAX,
                                                 P_COL, WIDE_COLUMNS)

__all__ = ['Body', 'RigidVehicle', 'build', 'MODELS', 'of_vehicle', 'group_step', 'pack', 'GROUP',
           'WIDE_COLUMNS', 'not_batched_reason', 'body_readout', 'WalkingBeam', 'rest_bodies']


def pack(vehicle: RigidVehicle) -> np.ndarray:
    """
    Columns ``GROUP:WIDE_COLUMNS`` of the ``veh`` rows of ``vehicle``'s axles.

    Layout in :mod:`vbi_twin.core.vehicle_models.kernel`.
    """
    a = vehicle.axle_map()
    n, nf = a.shape
    if nf > NF_MAX:
        raise ConfigError('vehicle.bodies', len(vehicle.bodies),
                          f'at most {NF_MAX - 1} bodies (at most {NF_MAX} free coordinates)')
    p = np.linalg.pinv(a)
    m = vehicle.mass_matrix()
    out = np.zeros((n, WIDE_COLUMNS - GROUP))
    for r in range(n):
        out[r, :4] = (1.0, r, n, nf)
        out[r, A_COL - GROUP:A_COL - GROUP + nf] = a[r]
        out[r, P_COL - GROUP:P_COL - GROUP + nf] = p[:, r]
        if r < nf:
            out[r, M_COL - GROUP:M_COL - GROUP + nf] = m[r]
    for bm in vehicle.beams:
        b = BEAM - GROUP
        for r, d in enumerate(bm.levers(vehicle.offsets)):
            out[bm.first + r, b:b + 3] = (1.0, r, d)
        mb = bm.mass_matrix(vehicle.offsets, vehicle.wheel_mass)
        out[bm.first, b + 3:b + 8] = (bm.stiffness, bm.damping, mb[0, 0], mb[0, 1], mb[1, 1])
        ap = vehicle.body_map(bm.pivot, vehicle.axle_body[bm.first])
        out[bm.first, AP_COL - GROUP:AP_COL - GROUP + nf] = ap
    return out


def rest_bodies(veh: np.ndarray, z: np.ndarray, j0: int) -> np.ndarray:
    """
    Bodies above the axles of the rigid-body vehicle at row ``j0`` at rest on its wheels.

    The bodies' displacements ``A q`` (n,) with ``q`` the least-squares rest of the supports'
    springs on the wheel displacements ``z[:, 3]`` (a beam's on its pivot's).
    """
    n, nf = int(veh[j0, GROUP + 2]), int(veh[j0, GROUP + 3])
    rows = slice(j0, j0 + n)
    a = veh[rows, A_COL:A_COL + nf]
    k = veh[rows, 2]
    if veh.shape[1] <= BEAM or not np.any(veh[rows, BEAM] > 0.0):
        q = np.linalg.solve(a.T @ (k[:, None] * a), a.T @ (k * z[rows, 3]))
        return a @ q
    s, ks, w = [], [], []
    for j in range(j0, j0 + n):
        if veh[j, BEAM] == 0.0:
            s.append(veh[j, A_COL:A_COL + nf])
            ks.append(veh[j, 2])
            w.append(z[j, 3])
        elif veh[j, BEAM + 1] == 0.0:
            d1, d2 = veh[j, BEAM + 2], veh[j + 1, BEAM + 2]
            s.append(veh[j, AP_COL:AP_COL + nf])
            ks.append(veh[j, BEAM + 3])
            w.append((z[j, 3] * d2 - z[j + 1, 3] * d1) / (d2 - d1))
    sm, km = np.array(s), np.array(ks)
    q = np.linalg.solve(sm.T @ (km[:, None] * sm), sm.T @ (km * np.array(w)))
    return a @ q


def not_batched_reason(models: object) -> Optional[str]:
    """
    Why a fleet's ``veh`` array cannot go to the batched kernel, or None.

    ``models`` is a model's fleet ``veh`` array (or a model with ``.fleet.veh``): rigid-body
    vehicles widen it past the sprung-mass columns.
    """
    if has_rigid_bodies(getattr(getattr(models, 'fleet', None), 'veh', models)):
        return 'vehicle models other than sprung_mass (rigid-body vehicles)'
    return None


def has_rigid_bodies(veh: np.ndarray) -> bool:
    """Whether a fleet's ``veh`` array holds rigid-body vehicles (columns past the sprung)."""
    veh = np.asarray(veh)
    return bool(veh.ndim == 2 and veh.shape[1] > GROUP and np.any(veh[:, GROUP] > 0.0))
