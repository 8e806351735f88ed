"""Bounce and pitch of each body and walking beam of a rigid-body vehicle from its states."""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from vbi_twin.core.config_vehicles import VehicleConfig
from vbi_twin.core.vehicle_models.build import of_vehicle


def body_readout(vehicle: VehicleConfig, tyres: bool = False
                 ) -> Optional[Tuple[Tuple[str, ...], np.ndarray]]:
    """
    Names and map of the body coordinates of ``vehicle``, or None for per-axle models.

    Returns
    -------
    names : tuple of str
        ``('body0/bounce', 'body0/pitch', 'body1/bounce', ...)``: bounce (m, up +) of each
        body's centre of mass and pitch (rad, rear up +).
    readout : ndarray (2 n_bodies, n_axles)
        ``p = readout @ y`` with ``y`` the body displacements above the axles (the vehicle
        state's column 0; columns 1 and 2 give the rates and accelerations the same way).

    """
    from vbi_twin.core.vehicles import vehicle_axles   # vehicles imports this package
    model = of_vehicle(vehicle, vehicle_axles(vehicle, tyres))
    if model is None:
        return None
    names = tuple(f'body{b}/{c}' for b in range(len(model.bodies)) for c in ('bounce', 'pitch'))
    return names, model.constraint() @ np.linalg.pinv(model.axle_map())


def beam_readout(vehicle: VehicleConfig, tyres: bool = False
                 ) -> Optional[Tuple[Tuple[str, ...], np.ndarray]]:
    """
    Names and map of the walking-beam coordinates of ``vehicle``, or None without beams.

    Returns
    -------
    names : tuple of str
        ``('beam0/bounce', 'beam0/pitch', ...)``: bounce (m, up +) of each beam's pivot and its
        pitch (rad, rear up +), beams front to rear.
    readout : ndarray (2 n_beams, n_axles)
        ``b = readout @ u`` with ``u`` the beam points at the axles (the wheel columns of the
        vehicle state, column 3; columns 4 and 5 give the rates and accelerations):
        ``z_B = (u_1 d_2 - u_2 d_1) / (d_2 - d_1)``, ``phi = (u_2 - u_1) / (d_2 - d_1)``,
        ``d_i`` the axles' offsets from the pivot
        (:mod:`vbi_twin.core.vehicle_models.beams`).

    """
    from vbi_twin.core.vehicles import vehicle_axles   # vehicles imports this package
    model = of_vehicle(vehicle, vehicle_axles(vehicle, tyres))
    if model is None or not model.beams:
        return None
    out = np.zeros((2 * len(model.beams), model.n_axles))
    for j, bm in enumerate(model.beams):
        d1, d2 = bm.levers(model.offsets)
        i1, i2 = bm.axles
        out[2 * j, [i1, i2]] = d2 / (d2 - d1), -d1 / (d2 - d1)
        out[2 * j + 1, [i1, i2]] = -1.0 / (d2 - d1), 1.0 / (d2 - d1)
    names = tuple(f'beam{j}/{c}' for j in range(len(model.beams)) for c in ('bounce', 'pitch'))
    return names, out
