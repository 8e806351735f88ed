"""
Rigid-body vehicles built from a list of sprung-mass axles, keeping their static loads.

An axle list (offsets, body masses ``M_v,i``, wheel masses, suspensions) describes a truck
as independent sprung masses.  The builders put the body masses on rigid bodies so that the
static suspension load of every axle stays ``M_v,i g`` (so the static axle loads stay
``(M_v,i + m_w,i) g``):

- ``rigid_truck``: one body of mass ``sum M_v,i`` with its centre of mass where the axle
  loads put it (lever rule: ``x_cg = sum M_v,i x_i / sum M_v,i``).
- ``tractor_semitrailer``: a tractor (the steer and drive groups) and a semitrailer joined by
  the fifth-wheel hinge at ``x_h``.  The kingpin load ``H`` is the share ``kingpin_share`` of
  the drive group's body load; the trailer then has the mass ``sum_trailer M_v,i + H / g``
  with the centre of mass of those loads (moment equilibrium about the hinge), the tractor the
  rest.

Pitch inertias: ``m (rho L)^2`` with ``L`` the body's length over its axles and hinge and
``rho = pitch_radius`` (radius of gyration over length); ``pitch_radius = None`` lumps each
body's loads at its supports (``I = sum m_p (x_p - x_cg)^2``; the semitrailer's points are
its axles and the kingpin, the tractor's the steer axle and the drive axles less the kingpin
share).  For a two-axle rigid truck this gives ``I = m a b``: two independent sprung masses.
For the HL93 tractor-semitrailer with the hinge over the drive axle it gives the paper's three
sprung masses back.

Walking beams (:mod:`vbi_twin.core.vehicle_models.beams`): a beam's two axles are one support
of the body at the pivot carrying their body loads less the beam's mass (the beam's weight
then comes out of the axle loads, so the vehicle's mass and total load stay the axle list's).
The rules above then hold with the supports in place of the axles, and the beam splits its
axles' body loads by the lever rule about its pivot (:func:`with_beams`): pivoted at the
centre of those loads, every axle keeps its load; pivoted midway, the two share it equally.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Optional, Sequence, Tuple

from vbi_twin.core.config_vehicles import AxleConfig, VehicleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.vehicle_models.beams import beams_of, WalkingBeam
from vbi_twin.core.vehicle_models.bodies import Body, RigidVehicle

MODELS = ('sprung_mass', 'quarter_car', 'rigid_truck', 'tractor_semitrailer', 'custom')


def _body(points: Sequence[Tuple[float, float]], pitch_radius: Optional[float],
          extent: Sequence[float] = ()) -> Body:
    """Body carrying the point masses ``(x, m)`` (kg) at its supports (length over ``extent``)."""
    m = sum(p for _, p in points)
    if m <= 0.0:
        raise ConfigError('vehicle.kingpin_share', m, 'a split leaving each body a positive '
                          'mass')
    xc = sum(x * p for x, p in points) / m
    if pitch_radius is None:
        inertia = sum(p * (x - xc) ** 2 for x, p in points)
    else:
        xs = [x for x, _ in points] + list(extent)
        length = max(xs) - min(xs)
        inertia = m * (pitch_radius * length) ** 2
    return Body(mass=m, inertia=inertia, x_cg=xc)


def _supports(axles: Sequence[AxleConfig], beams: Sequence[WalkingBeam],
              idx: Sequence[int]) -> list:
    """Point loads ``(x, m)`` of the supports among the axles ``idx`` (module docstring)."""
    first = {b.first: b for b in beams}
    second = {b.first + 1 for b in beams}
    out = []
    for i in idx:
        if i in first:
            bm = first[i]
            m = axles[i].body_mass + axles[i + 1].body_mass - bm.mass
            if not m > 0.0:
                raise ConfigError('vehicle.beam_masses', bm.mass,
                                  f'less than the body load of the axles {i} and {i + 1} it '
                                  f'carries ({m + bm.mass:g} kg)')
            out.append((bm.pivot, m))
        elif i not in second:
            out.append((axles[i].offset, axles[i].body_mass))
    return out


def rigid_truck(axles: Sequence[AxleConfig], pitch_radius: Optional[float] = None,
                beams: Sequence[WalkingBeam] = ()) -> RigidVehicle:
    """One body over all the axles (module docstring)."""
    if len(axles) < 2:
        raise ConfigError('vehicle.axles', len(axles), 'at least 2 axles for a rigid truck')
    points = _supports(axles, beams, range(len(axles)))
    if len(points) < 2:
        raise ConfigError('vehicle.beam_axles', [i for b in beams for i in b.axles],
                          'at least 2 supports (axles on no beam and walking beams) for a '
                          'rigid truck: a body on one beam alone pitches freely')
    body = _body(points, pitch_radius, [a.offset for a in axles])
    return RigidVehicle(bodies=(body,), hinges=(), axle_body=(0,) * len(axles),
                        offsets=tuple(a.offset for a in axles),
                        stiffness=tuple(a.stiffness for a in axles),
                        damping=tuple(a.damping for a in axles),
                        wheel_mass=tuple(a.wheel_mass for a in axles), beams=tuple(beams))


def tractor_axles(axles: Sequence[AxleConfig]) -> int:
    """Return the number of tractor axles: the steer and drive groups (by axle roles)."""
    from vbi_twin.core.traffic import axle_roles
    roles = axle_roles(tuple(b.offset - a.offset for a, b in zip(axles, axles[1:])))
    return sum(r != 'trailer' for r in roles)


def tractor_semitrailer(axles: Sequence[AxleConfig], hinge: Optional[float] = None,
                        kingpin_share: float = 0.5, pitch_radius: Optional[float] = None,
                        beams: Sequence[WalkingBeam] = ()) -> RigidVehicle:
    """
    Tractor and semitrailer joined at the fifth wheel (module docstring).

    ``hinge`` (m behind the front axle) defaults to the centre of the drive group.  With
    walking beams the drive group's load is that of its supports (the beams' pivots).
    """
    nt = tractor_axles(axles)
    if nt < 2 or nt >= len(axles):
        raise ConfigError('vehicle.axles', [a.offset for a in axles],
                          'a steer axle, a drive group and at least one trailer axle')
    drive = axles[1:nt]
    if hinge is None:
        hinge = sum(a.offset for a in drive) / len(drive)
    if not axles[0].offset < hinge < axles[nt].offset:
        raise ConfigError('vehicle.hinge', hinge, f'between the steer axle '
                          f'({axles[0].offset:g} m) and the first trailer axle '
                          f'({axles[nt].offset:g} m)')
    if not 0.0 < kingpin_share < 1.0:
        raise ConfigError('vehicle.kingpin_share', kingpin_share, 'between 0 and 1 (open)')
    steer = _supports(axles, beams, range(1))
    drive_pts = _supports(axles, beams, range(1, nt))
    if not steer or not drive_pts:
        raise ConfigError('vehicle.beam_axles', [i for b in beams for i in b.axles],
                          'beams that leave the steer axle and the drive group apart')
    h = kingpin_share * sum(m for _, m in drive_pts)
    tractor = _body(steer + drive_pts + [(hinge, -h)], None)
    trailer = _body([(hinge, h)] + _supports(axles, beams, range(nt, len(axles))),
                    pitch_radius, [a.offset for a in axles[nt:]])
    if pitch_radius is None:
        # lumped at the supports: the steer axle's load and the drive supports' loads less
        # the kingpin share
        pts = steer + [(x, (1.0 - kingpin_share) * m) for x, m in drive_pts]
        tractor = Body(tractor.mass, sum(p * (x - tractor.x_cg) ** 2 for x, p in pts),
                       tractor.x_cg)
    else:
        span = max(hinge, axles[nt - 1].offset) - axles[0].offset
        tractor = Body(tractor.mass, tractor.mass * (pitch_radius * span) ** 2, tractor.x_cg)
    return RigidVehicle(bodies=(tractor, trailer), hinges=(hinge,),
                        axle_body=(0,) * nt + (1,) * (len(axles) - nt),
                        offsets=tuple(a.offset for a in axles),
                        stiffness=tuple(a.stiffness for a in axles),
                        damping=tuple(a.damping for a in axles),
                        wheel_mass=tuple(a.wheel_mass for a in axles), beams=tuple(beams))


def built_from_axles(vehicle: VehicleConfig) -> bool:
    """Whether the rigid-body model of ``vehicle`` is built from its axle list (:func:`build`)."""
    from vbi_twin.core.vehicle_models.presets import RIGID_PRESETS
    return vehicle.model in ('rigid_truck', 'tractor_semitrailer') and not (
        vehicle.preset in RIGID_PRESETS and vehicle.model == 'tractor_semitrailer')


def with_beams(vehicle: Any, axles: Sequence[AxleConfig]) -> Tuple[AxleConfig, ...]:
    """
    Return the axle list of a vehicle with walking beams, each beam's axles with their shares.

    A beam's axles get the lever-rule shares (:meth:`WalkingBeam.shares`) of the group's
    suspension as their ``stiffness`` and ``damping`` (which the kernel does not use: they
    keep the per-axle time-step check meaningful) and, for a model built from axles, of
    their body loads as their ``body_mass`` (module docstring).  Custom and preset models
    have their body masses from their statics already.  Both axles of a beam ride on tyres
    or both follow the road.
    """
    beams = beams_of(vehicle, axles)
    offsets = [a.offset for a in axles]
    built = built_from_axles(vehicle)
    out = list(axles)
    for bm in beams:
        i, j = bm.axles
        if axles[i].tyred != axles[j].tyred:
            raise ConfigError('vehicle.axles.tyre_stiffness',
                              [axles[i].tyre_stiffness, axles[j].tyre_stiffness],
                              f'both axles of the walking beam on axles {i}, {j} on tyres, or '
                              'neither')
        mv = axles[i].body_mass + axles[j].body_mass
        for k, lam in zip(bm.axles, bm.shares(offsets)):
            kw = {'stiffness': lam * bm.stiffness, 'damping': lam * bm.damping}
            if built:
                kw['body_mass'] = lam * mv
            out[k] = replace(out[k], **kw)
    return tuple(out)


def of_vehicle(vehicle: VehicleConfig, axles: Sequence[AxleConfig]) -> Optional[RigidVehicle]:
    """
    Return the rigid-body model of a configured vehicle on its ``axles`` (None: per-axle).

    ``model: custom`` is the configured bodies and hinges
    (:mod:`vbi_twin.core.vehicle_models.custom`); a rigid-body preset (``preset: class9``)
    with ``model: tractor_semitrailer`` is the published vehicle
    (:mod:`vbi_twin.core.vehicle_models.presets`); every other vehicle is built from its
    axles (:func:`build`).
    """
    from vbi_twin.core.vehicle_models.presets import RIGID_PRESETS
    if vehicle.model == 'custom':
        from vbi_twin.core.vehicle_models.custom import custom_vehicle
        return custom_vehicle(vehicle, axles)
    beams = beams_of(vehicle, axles)
    preset = RIGID_PRESETS.get(vehicle.preset)
    if preset is not None and vehicle.model == 'tractor_semitrailer':
        return replace(preset.vehicle(), beams=beams) if beams else preset.vehicle()
    return build(vehicle.model, axles, vehicle.hinge, vehicle.kingpin_share,
                 vehicle.pitch_radius, beams, vehicle.body_inertias)


def build(model: str, axles: Sequence[AxleConfig], hinge: Optional[float] = None,
          kingpin_share: float = 0.5, pitch_radius: Optional[float] = None,
          beams: Sequence[WalkingBeam] = (),
          inertias: Sequence[float] = ()) -> Optional[RigidVehicle]:
    """
    Return the rigid-body vehicle of ``model`` on ``axles`` (None for the per-axle models).

    ``inertias`` (kg m^2, one per body, front to rear) replace the bodies' pitch inertias of
    the rule (``pitch_radius`` or lumped); the masses and centres of mass stay the rule's.
    """
    out = _build(model, axles, hinge, kingpin_share, pitch_radius, beams)
    if not inertias:
        return out
    if out is None or len(inertias) != len(out.bodies) or pitch_radius is not None:
        raise ConfigError('vehicle.body_inertias', list(inertias),
                          'unset' if out is None or pitch_radius is not None else
                          f'{len(out.bodies)} inertias (one per body of {model})')
    bodies = tuple(Body(b.mass, float(i), b.x_cg) for b, i in zip(out.bodies, inertias))
    return replace(out, bodies=bodies)


def _build(model: str, axles: Sequence[AxleConfig], hinge: Optional[float],
           kingpin_share: float, pitch_radius: Optional[float],
           beams: Sequence[WalkingBeam]) -> Optional[RigidVehicle]:
    """Return the rigid-body vehicle of the rule of ``model`` (:func:`build`)."""
    if model in ('sprung_mass', 'quarter_car'):
        if beams:
            raise ConfigError('vehicle.beam_axles', [i for b in beams for i in b.axles],
                              'unset unless the model is a rigid-body one (rigid_truck, '
                              'tractor_semitrailer, custom)')
        return None
    if any(not a.interaction for a in axles):
        raise ConfigError('vehicle.model', model, 'sprung_mass for moving-force axles')
    if any(b.offset < a.offset for a, b in zip(axles, axles[1:])):
        raise ConfigError('vehicle.axles.offset', [a.offset for a in axles],
                          'non-decreasing offsets for a rigid-body model')
    if model == 'rigid_truck':
        return rigid_truck(axles, pitch_radius, beams)
    if model == 'tractor_semitrailer':
        return tractor_semitrailer(axles, hinge, kingpin_share, pitch_radius, beams)
    if model == 'custom':
        raise ConfigError('vehicle.model', model, 'a model built from axles alone (custom '
                          'needs its bodies: vehicle_models.of_vehicle)')
    raise ConfigError('vehicle.model', model, f'one of {", ".join(MODELS)}')
