"""
Tractor-semitrailers of any size scaled from the class 9 (2S3) preset.

A weighed single-trailer truck (FHWA classes 8-10) gets the suspensions and pitch inertias of
the class 9 preset (:data:`~vbi_twin.core.vehicle_models.presets.CLASS9`) scaled to its own
loads and lengths, so that its body frequencies stay the preset's:

- suspension of each axle by role (steer, drive, trailer): the preset axle of that role gives
  the body frequency ``sqrt(k / M_v) / 2 pi``, the damping ratio ``c / (2 sqrt(k M_v))`` and
  the wheel fraction ``m_w / (M_v + m_w)`` (``M_v``: its static suspension load over g), which
  the record's axle keeps (:func:`role_axles`; ``k`` and ``c`` then scale with the axle's
  load); the trailer role is the mean of the preset's three trailer axles;
- pitch inertia of each body ``I = I_9 (m / m_9) (L / L_9)^2`` (:func:`scaled_inertias`),
  ``m`` the body's mass from the record's loads and ``L`` its length: the tractor's from the
  steer axle to the centre of its drive group, the semitrailer's from the hinge to the centre
  of its axle group (the preset's: 3.0 m and 9.05 m).

Walking beams under the tandems (:func:`tandem_beams`, on request): every group of exactly two
axles of the drive or trailer role goes on a beam of the given mass and inertia, pivoted at
the centre of its two axles' body loads (so the beam's lever rule gives each axle its own
load back), on the group suspension of the two axles' suspensions together.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence, Tuple

from vbi_twin.core.config_vehicles import AxleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.vehicle_models.bodies import RigidVehicle


def role_axles() -> Dict[str, AxleConfig]:
    """Return the preset's axle of each role (``M_v``: its static suspension load over g)."""
    from vbi_twin.core.vehicle_models.presets import CLASS9
    axles = CLASS9.axles()
    trailer = axles[2:]
    n = len(trailer)
    mean = AxleConfig(offset=0.0, body_mass=sum(a.body_mass for a in trailer) / n,
                      wheel_mass=sum(a.wheel_mass for a in trailer) / n,
                      stiffness=sum(a.stiffness for a in trailer) / n,
                      damping=sum(a.damping for a in trailer) / n)
    return {'steer': axles[0], 'drive': axles[1], 'trailer': mean}


def lengths(model: RigidVehicle) -> Tuple[float, float]:
    """
    Return the tractor's and the semitrailer's length (m) in the scaling rule.

    The tractor's: from its first (steer) axle to the centre of its other axles (the drive
    group); the semitrailer's: from the hinge to the centre of its axles.
    """
    if len(model.bodies) != 2:
        raise ConfigError('vehicle.model', len(model.bodies), 'a tractor and a semitrailer')
    tractor = [x for x, b in zip(model.offsets, model.axle_body) if b == 0]
    trailer = [x for x, b in zip(model.offsets, model.axle_body) if b == 1]
    drive = tractor[1:]
    return (sum(drive) / len(drive) - tractor[0],
            sum(trailer) / len(trailer) - model.hinges[0])


def scaled_inertias(model: RigidVehicle,
                    reference: Optional[RigidVehicle] = None) -> Tuple[float, float]:
    """
    Return the pitch inertias (kg m^2) of ``model``'s bodies scaled from ``reference``.

    ``I = I_ref (m / m_ref) (L / L_ref)^2`` per body (module docstring); ``reference``
    defaults to the class 9 preset.
    """
    if reference is None:
        from vbi_twin.core.vehicle_models.presets import CLASS9
        reference = CLASS9.vehicle()
    lm, lr = lengths(model), lengths(reference)
    return tuple(br.inertia * (b.mass / br.mass) * (lb / lref) ** 2
                 for b, br, lb, lref in zip(model.bodies, reference.bodies, lm, lr))


def tandem_beams(axles: Sequence[AxleConfig], roles: Sequence[str], mass: float,
                 inertia: float) -> Dict[str, Any]:
    """
    Return the ``beam_*`` keys of walking beams under the tandems of ``axles`` (module docstring).

    ``roles`` are the axle roles (:func:`vbi_twin.core.traffic.axle_roles`); ``mass`` (kg) and
    ``inertia`` (kg m^2, about the pivot) are those of every beam.  No tandem: no keys.
    """
    from vbi_twin.core.traffic import GROUP_SPACING
    groups = [[0]]
    for i in range(1, len(axles)):
        if axles[i].offset - axles[i - 1].offset > GROUP_SPACING:   # the traffic rule's groups
            groups.append([i])
        else:
            groups[-1].append(i)
    pairs, pivots = [], []
    for g in groups:
        if len(g) != 2 or roles[g[0]] == 'steer':
            continue
        a, b = axles[g[0]], axles[g[1]]
        pairs += g
        pivots.append((a.body_mass * a.offset + b.body_mass * b.offset)
                      / (a.body_mass + b.body_mass))
    if not pairs:
        return {}
    n = len(pivots)
    return {'beam_axles': tuple(pairs), 'beam_pivots': tuple(pivots),
            'beam_masses': (float(mass),) * n, 'beam_inertias': (float(inertia),) * n}
