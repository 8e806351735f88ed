"""
Rigid-body presets: vehicles whose bodies, inertias and suspensions come from a published model.

``class9``: an FHWA class 9 five-axle tractor-semitrailer in the 2S3 arrangement (a two-axle
tractor, a three-axle semitrailer), the articulated five-axle truck of VBI-2D (Cantero's 2D
vehicle-bridge interaction tool, input example ``Vehicle_2A3``; the tool's documentation
names Harris, OBrien and Gonzalez (2007) as the source of its vehicle properties).  Every
number of :data:`CLASS9` is that example's; the sources and the checks are in
``docs/vehicles.md``.

Geometry (m behind the steer axle): the tractor's centre of mass 0.5 behind the steer axle,
the drive axle 2.5 behind it and the fifth wheel 2.15 behind it; the trailer's centre of mass
6.15 behind the fifth wheel and its axles 1.8, 2.9 and 4.0 behind its centre of mass.  The
trailer rests on three axles and the hinge: the static split of its weight over the axles is
that of suspensions of equal free length (:meth:`RigidVehicle.static_axle_loads`), which the
preset's axle list (:func:`class9_axles`) carries as the axles' body masses so that the kernel's
static loads are the model's.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence, Tuple

from vbi_twin.core.config_vehicles import AxleConfig
from vbi_twin.core.vehicle_models.beams import WalkingBeam
from vbi_twin.core.vehicle_models.bodies import Body, RigidVehicle


@dataclass(frozen=True)
class RigidPreset:
    """
    A published rigid-body vehicle: its bodies on their suspensions and its tyres.

    Attributes
    ----------
    model : RigidVehicle
        Bodies, hinges and per-axle suspensions and unsprung masses (no walking beams).
    tyre_stiffness, tyre_damping : tuple of float
        Tyre ``k_t`` (N/m) and ``c_t`` (N s/m) per axle (used with tyres).

    """

    model: RigidVehicle
    tyre_stiffness: Tuple[float, ...]
    tyre_damping: Tuple[float, ...]

    def vehicle(self) -> RigidVehicle:
        """Return the rigid-body model: the bodies on their suspensions."""
        return self.model

    def axles(self, tyres: bool = False,
              beams: Sequence[WalkingBeam] = ()) -> Tuple[AxleConfig, ...]:
        """
        Axle list of the preset: each axle's body mass is its static suspension load over g.

        With these body masses the bodies are in equilibrium under the suspensions' static
        loads (the kernel's preload), so the static axle loads are the model's (the split is
        linear in g: it is computed with g = 1).  With walking ``beams`` the loads are those
        of the preset on them.
        """
        m = self.model
        loads = replace(m, beams=tuple(beams)).static_axle_loads(1.0)
        return tuple(AxleConfig(offset=x, body_mass=w - mw, wheel_mass=mw,
                                stiffness=k, damping=c,
                                tyre_stiffness=kt if tyres else 0.0,
                                tyre_damping=ct if tyres else 0.0)
                     for x, w, mw, k, c, kt, ct in zip(
                         m.offsets, loads, m.wheel_mass, m.stiffness, m.damping,
                         self.tyre_stiffness, self.tyre_damping))


_HINGE = 0.5 + 2.15
_TRAILER_CG = _HINGE + 6.15

#: FHWA class 9 (2S3) tractor-semitrailer (module docstring; VBI-2D example ``Vehicle_2A3``).
CLASS9 = RigidPreset(
    model=RigidVehicle(
        bodies=(Body(mass=4500.0, inertia=4604.0, x_cg=0.5),
                Body(mass=31450.0, inertia=16302.0, x_cg=_TRAILER_CG)),
        hinges=(_HINGE,),
        axle_body=(0, 0, 1, 1, 1),
        offsets=(0.0, 0.5 + 2.5, _TRAILER_CG + 1.8, _TRAILER_CG + 2.9, _TRAILER_CG + 4.0),
        stiffness=(400e3, 1000e3, 750e3, 750e3, 750e3),
        damping=(1e3, 1e3, 1e3, 1e3, 1e3),
        wheel_mass=(700.0, 1100.0, 750.0, 750.0, 750.0)),
    tyre_stiffness=(1750e3, 3500e3, 3500e3, 3500e3, 3500e3),
    tyre_damping=(1e4, 1e4, 1e4, 1e4, 1e4),
)

#: Rigid-body presets by ``vehicles.<name>.preset``.
RIGID_PRESETS = {'class9': CLASS9}
