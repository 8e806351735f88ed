"""
``model: custom``: rigid bodies, hinges and axles described in the configuration.

The bodies (``body_masses``, ``body_inertias``, ``body_positions``: centre of mass, and
``body_fronts`` / ``body_rears``: their ends, all in m behind the front axle), the hinges
(``hinges``: body ``i`` to body ``i + 1``) and the axles (``axles``: offsets, wheel masses,
suspensions, tyres; ``axle_bodies``: the body of each) make a
:class:`~vbi_twin.core.vehicle_models.bodies.RigidVehicle` as given.  The axles' body masses
are not inputs: each axle's body mass is its static suspension load over g (lever rule and
hinge equilibrium; with more axles than free coordinates, suspensions of equal free length),
so that the kernel's static loads are the bodies' weight plus the wheels'.

Checks (:func:`check_custom`, a :class:`~vbi_twin.core.errors.ConfigError` naming the key):
list lengths, a centre of mass between its body's ends, every axle between the ends of its
body (an axle behind the trailer's end), every hinge within one of the two bodies it joins, and
the checks of :class:`RigidVehicle` (axles that hold every body).  Masses and inertias are
positive by the parameter table.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Sequence, Tuple

from vbi_twin.core.config_vehicles import AxleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.vehicle_models.bodies import Body, RigidVehicle


def check_custom(v: Any) -> None:
    """Refuse a custom vehicle description that is no vehicle (module docstring)."""
    if v.preset != 'custom':
        raise ConfigError('vehicle.preset', v.preset, "'custom' for model custom (the axles "
                          'and bodies are given)')
    nb = len(v.body_masses)
    if nb == 0:
        raise ConfigError('vehicle.body_masses', v.body_masses, 'one mass per body (kg) for '
                          'model custom')
    for key in ('body_inertias', 'body_positions', 'body_fronts', 'body_rears'):
        if len(getattr(v, key)) != nb:
            raise ConfigError(f'vehicle.{key}', getattr(v, key),
                              f'{nb} values (one per body of body_masses)')
    if len(v.hinges) != nb - 1:
        raise ConfigError('vehicle.hinges', v.hinges, f'{nb - 1} hinge(s) for {nb} bodies')
    if len(v.axle_bodies) != len(v.axles):
        raise ConfigError('vehicle.axle_bodies', v.axle_bodies,
                          f'{len(v.axles)} body indices (one per axle)')
    if any(b not in range(nb) for b in v.axle_bodies) \
            or any(b < a for a, b in zip(v.axle_bodies, v.axle_bodies[1:])):
        raise ConfigError('vehicle.axle_bodies', v.axle_bodies,
                          f'body indices 0..{nb - 1}, non-decreasing front to rear')
    for b, (lo, hi) in enumerate(zip(v.body_fronts, v.body_rears)):
        if not lo < hi:
            raise ConfigError('vehicle.body_rears', v.body_rears,
                              f'the rear end of body {b} behind its front end ({lo:g} m)')
        if not lo <= v.body_positions[b] <= hi:
            raise ConfigError('vehicle.body_positions', v.body_positions,
                              f'the centre of mass of body {b} between its ends '
                              f'({lo:g} and {hi:g} m)')
    for a, b in zip(v.axles, v.axle_bodies):
        lo, hi = v.body_fronts[b], v.body_rears[b]
        if not lo <= a.offset <= hi:
            where = 'behind' if a.offset > hi else 'ahead of'
            raise ConfigError('vehicle.axles.offset', a.offset,
                              f'an axle on body {b}, between its ends ({lo:g} and {hi:g} m; '
                              f'this one is {where} it)')
    for i, xh in enumerate(v.hinges):
        if not any(v.body_fronts[b] <= xh <= v.body_rears[b] for b in (i, i + 1)):
            raise ConfigError('vehicle.hinges', v.hinges,
                              f'hinge {i} on body {i} ({v.body_fronts[i]:g} to '
                              f'{v.body_rears[i]:g} m) or body {i + 1} '
                              f'({v.body_fronts[i + 1]:g} to {v.body_rears[i + 1]:g} m)')
    custom_vehicle(v, v.axles)          # the rigid-body checks (axles holding every body)


def custom_vehicle(v: Any, axles: Sequence[AxleConfig]) -> RigidVehicle:
    """Return the rigid-body vehicle of a custom description on ``axles`` (with its beams)."""
    from vbi_twin.core.vehicle_models.beams import beams_of
    bodies = tuple(Body(mass=m, inertia=i, x_cg=x) for m, i, x in
                   zip(v.body_masses, v.body_inertias, v.body_positions))
    return RigidVehicle(bodies=bodies, hinges=tuple(v.hinges), axle_body=tuple(v.axle_bodies),
                        offsets=tuple(a.offset for a in axles),
                        stiffness=tuple(a.stiffness for a in axles),
                        damping=tuple(a.damping for a in axles),
                        wheel_mass=tuple(a.wheel_mass for a in axles),
                        beams=beams_of(v, axles))


def custom_axles(v: Any) -> Tuple[AxleConfig, ...]:
    """Axles of a custom vehicle with their body masses from the statics (module docstring)."""
    loads = custom_vehicle(v, v.axles).static_axle_loads(1.0)
    out = []
    for a, w in zip(v.axles, loads):
        body = w - a.wheel_mass
        if not body > 0.0:
            raise ConfigError('vehicle.axles.wheel_mass', a.wheel_mass,
                              f'less than the static load of the axle at {a.offset:g} m '
                              f'({w:g} kg with these bodies)')
        out.append(replace(a, body_mass=body))
    return tuple(out)
