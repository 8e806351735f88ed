"""
WIM records as rigid bodies scaled from the class preset (``--vehicle-model rigid``).

Classes 8-10: every axle's body frequency, damping ratio and wheel fraction are those of the
class 9 (2S3) preset's axle of its role, the pitch inertias ``I_9 (m / m_9) (L / L_9)^2`` with
the preset's published bodies and lengths (written here) and the body masses of the rule
(written here: lever rule with the kingpin share); the static axle loads of 200 random records
equal the record's to 1e-9 (the fleet, the bodies' equilibrium, a run from rest).  Single
units keep their rule (no rigid single-unit preset).
"""

import math

import numpy as np
import pytest

from vbi_twin.core import kernels, newmark
from vbi_twin.core.config import VehicleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.traffic import (axle_roles, HL93_ROLES, record_to_vehicle, RoleParams,
                                   TrafficRecord)
from vbi_twin.core.vehicle_models import build, of_vehicle
from vbi_twin.core.vehicle_models.presets import CLASS9
from vbi_twin.core.vehicles import build_fleet, vehicle_axles

G = 9.81
# the class 9 preset's published bodies (VBI-2D Vehicle_2A3): mass (kg), inertia (kg m^2)
M9 = (4500.0, 31450.0)
I9 = (4604.0, 16302.0)
# its lengths: steer axle to the drive axle (2.5 + 0.5 m); fifth wheel (0.5 + 2.15 m behind
# the steer axle) to the centre of the three trailer axles (6.15 + 2.9 m behind it)
L9 = (3.0, 6.15 + 2.9)


def _random_records(n, seed=16):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        cls = int(rng.integers(4, 11))
        if cls <= 7:
            na = {4: int(rng.integers(2, 4)), 5: 2, 6: 3}.get(cls, int(rng.integers(4, 6)))
            spacings = [rng.uniform(3.0, 7.0)] + list(rng.uniform(1.0, 1.8, na - 2))
        else:
            drive = int(rng.integers(1, 3))
            trailer = int(rng.integers(1, 4 if cls > 8 else 3))
            spacings = ([rng.uniform(3.0, 6.0)] + list(rng.uniform(1.1, 1.6, drive - 1))
                        + [rng.uniform(5.0, 12.0)] + list(rng.uniform(1.1, 1.6, trailer - 1)))
        loads = rng.uniform(20e3, 120e3, len(spacings) + 1)
        out.append(TrafficRecord(time_s=1.0, lane=1, speed=25.0, direction=1,
                                 axle_spacings=tuple(float(s) for s in spacings),
                                 axle_loads=tuple(float(w) for w in loads),
                                 vehicle_class=cls, name=f'r{len(out)}'))
    return out


RECORDS = _random_records(200)


def _class9_role(role):
    """Dimensionless numbers of the preset's axle of ``role`` (trailer: the mean axle)."""
    axles = CLASS9.axles()
    if role != 'trailer':
        a = axles[{'steer': 0, 'drive': 1}[role]]
        mv, mw, k, c = a.body_mass, a.wheel_mass, a.stiffness, a.damping
    else:
        mv = np.mean([a.body_mass for a in axles[2:]])
        mw = np.mean([a.wheel_mass for a in axles[2:]])
        k, c = 750e3, 1e3
    return math.sqrt(k / mv) / (2 * math.pi), c / (2 * math.sqrt(k * mv)), mw / (mv + mw)


def _rest(fleet, steps=40):
    n = fleet.n_axles
    z, z1, f = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros(n)
    nm = newmark.constants(2e-3, 0.25, 0.5)
    worst = 0.0
    for _ in range(steps):
        kernels.vehicle_step(fleet.veh, z, np.zeros((n, 4)), nm, f, z1)
        z, z1 = z1, z
        worst = max(worst, float(np.max(np.abs(f / fleet.static_loads - 1.0))))
    return worst


def test_200_random_records_keep_the_record_loads_and_the_preset_frequencies():
    worst = {'fleet': 0.0, 'equilibrium': 0.0, 'rest': 0.0, 'role': 0.0, 'inertia': 0.0}
    for rec in RECORDS:
        v = record_to_vehicle(rec, gravity=G, model='rigid')
        loads = np.array(rec.axle_loads)
        fleet = build_fleet([v], 100.0, G)
        worst['fleet'] = max(worst['fleet'], np.max(np.abs(fleet.static_loads / loads - 1)))
        model = of_vehicle(v, vehicle_axles(v))
        susp = np.array([a.body_mass * G for a in v.axles])
        res = model.equilibrium_residual(susp, G)
        worst['equilibrium'] = max(worst['equilibrium'], np.max(np.abs(res)) / susp.sum())
        worst['rest'] = max(worst['rest'], _rest(fleet))
        roles = axle_roles(rec.axle_spacings)
        if rec.vehicle_class <= 7:
            assert v.model == 'rigid_truck' and v.body_inertias == ()
            continue
        assert v.model == 'tractor_semitrailer'
        for a, r in zip(v.axles, roles):
            got = (math.sqrt(a.stiffness / a.body_mass) / (2 * math.pi),
                   a.damping / (2 * math.sqrt(a.stiffness * a.body_mass)),
                   a.wheel_mass / a.mass)
            worst['role'] = max(worst['role'], np.max(np.abs(np.array(got)
                                                             / _class9_role(r) - 1.0)))
        # the bodies of the rule: kingpin half the drive group's body load, hinge at its centre
        x = np.concatenate([[0.0], np.cumsum(rec.axle_spacings)])
        mv = np.array([a.body_mass for a in v.axles])
        drive = [i for i, r in enumerate(roles) if r == 'drive']
        trailer = [i for i, r in enumerate(roles) if r == 'trailer']
        h = 0.5 * mv[drive].sum()
        masses = (mv[0] + mv[drive].sum() - h, h + mv[trailer].sum())
        hinge = x[drive].mean()
        lengths = (x[drive].mean() - x[0], x[trailer].mean() - hinge)
        expect = [i9 * m / m9 * (ln / l9) ** 2
                  for i9, m, m9, ln, l9 in zip(I9, masses, M9, lengths, L9)]
        assert [b.mass for b in model.bodies] == pytest.approx(masses, rel=1e-12)
        worst['inertia'] = max(worst['inertia'], np.max(np.abs(
            np.array([b.inertia for b in model.bodies]) / expect - 1.0)))
    assert worst['fleet'] <= 1e-9 and worst['rest'] <= 1e-9, worst
    assert worst['equilibrium'] <= 1e-12 and worst['role'] <= 1e-12, worst
    assert worst['inertia'] <= 1e-12, worst
    assert sum(r.vehicle_class >= 8 for r in RECORDS) > 60


def test_a_record_of_the_class9_preset_gets_its_suspensions():
    axles = CLASS9.axles()
    rec = TrafficRecord(time_s=0.0, lane=1, speed=25.0, direction=1,
                        axle_spacings=tuple(b.offset - a.offset
                                            for a, b in zip(axles, axles[1:])),
                        axle_loads=tuple(a.mass * G for a in axles), vehicle_class=9)
    v = record_to_vehicle(rec, gravity=G, model='rigid')
    k = [a.stiffness for a in v.axles]
    assert k[:2] == pytest.approx([400e3, 1000e3], rel=1e-12)
    assert k[2:] == pytest.approx([750e3] * 3, rel=6e-3)         # the trailer axles' spread
    assert [a.wheel_mass for a in v.axles[:2]] == pytest.approx([700.0, 1100.0], rel=1e-12)
    (it, i_s) = v.body_inertias
    model = of_vehicle(v, vehicle_axles(v))
    assert it == pytest.approx(I9[0] * model.bodies[0].mass / M9[0], rel=1e-12)   # L = L_9


def test_sprung_records_and_single_units_keep_their_rule():
    rec = next(r for r in RECORDS if r.vehicle_class == 9)
    sprung = record_to_vehicle(rec, gravity=G)
    roles = axle_roles(rec.axle_spacings)
    for a, r, w in zip(sprung.axles, roles, rec.axle_loads):
        assert a == HL93_ROLES[r].axle(w, a.offset, G)
    unit = next(r for r in RECORDS if r.vehicle_class == 6)
    assert record_to_vehicle(unit, gravity=G, model='rigid').axles == \
        record_to_vehicle(unit, gravity=G).axles
    assert isinstance(HL93_ROLES['steer'], RoleParams)


def test_walking_beams_under_the_tandems_keep_the_record_loads():
    """Beams on request: pivoted at the centre of their axles' body loads."""
    beams = 0
    for rec in RECORDS[:120]:
        v = record_to_vehicle(rec, gravity=G, model='rigid', walking_beams=(400.0, 150.0))
        loads = np.array(rec.axle_loads)
        fleet = build_fleet([v], 100.0, G)
        assert np.max(np.abs(fleet.static_loads / loads - 1.0)) <= 1e-9
        assert _rest(fleet) <= 1e-9
        roles = axle_roles(rec.axle_spacings)
        tandems = [i for i in range(1, len(roles) - 1)
                   if roles[i] != 'steer' and rec.axle_spacings[i] <= 96 * 0.0254
                   and roles[i] == roles[i + 1]
                   and rec.axle_spacings[i - 1] > 96 * 0.0254
                   and (i + 1 == len(roles) - 1 or rec.axle_spacings[i + 1] > 96 * 0.0254)]
        if rec.vehicle_class <= 7:
            assert v.beam_axles == ()
            continue
        assert v.beam_axles[::2] == tuple(tandems)
        beams += len(tandems)
        model = of_vehicle(v, vehicle_axles(v))
        assert len(model.beams) == len(tandems)
        assert sum(b.mass for b in model.bodies) + 400.0 * len(tandems) == pytest.approx(
            sum(a.body_mass for a in v.axles), rel=1e-12)
    assert beams > 20
    heavy = next(r for r in RECORDS if r.vehicle_class == 9 and len(r.axle_loads) == 5)
    with pytest.raises(ConfigError, match=r'vehicle\.beam_masses'):
        record_to_vehicle(heavy, gravity=G, model='rigid', walking_beams=(3e4, 150.0))


def test_a_class9_record_on_walking_beams_crosses_the_case_study():
    from vbi_twin.core.config import VbiConfig
    from vbi_twin.core.simulate import simulate
    rec = TrafficRecord(time_s=0.0, lane=1, speed=22.0, direction=1,
                        axle_spacings=(5.2, 1.3, 9.6, 1.2),
                        axle_loads=(52.1e3, 71.3e3, 70.8e3, 66.0e3, 64.2e3), vehicle_class=9)
    v = record_to_vehicle(rec, gravity=G, model='rigid', walking_beams=(400.0, 150.0))
    assert v.beam_axles == (1, 2, 3, 4)
    res = simulate(VbiConfig(vehicles=(v,)))
    assert np.allclose(res.contact_force[0], rec.axle_loads, rtol=1e-9)
    assert np.isfinite(res.impact_factor) and 1.0 <= res.impact_factor < 1.5


def test_body_inertias_of_built_models_are_checked():
    with pytest.raises(ConfigError, match=r'vehicle\.body_inertias'):
        VehicleConfig(model='tractor_semitrailer', body_inertias=(1e4,))
    with pytest.raises(ConfigError, match=r'vehicle\.body_inertias'):
        VehicleConfig(model='rigid_truck', body_inertias=(1e4,), pitch_radius=0.3)
    with pytest.raises(ConfigError, match=r'vehicle\.body_inertias'):
        VehicleConfig(model='sprung_mass', body_inertias=(1e4,))
    with pytest.raises(ConfigError, match=r'vehicle\.body_inertias'):
        VehicleConfig(preset='class9', model='tractor_semitrailer', body_inertias=(1e4, 2e4))
    v = VehicleConfig(model='tractor_semitrailer', body_inertias=(1.2e4, 3.4e4))
    model = of_vehicle(v, vehicle_axles(v))
    assert [b.inertia for b in model.bodies] == [1.2e4, 3.4e4]
    lumped = build('tractor_semitrailer', vehicle_axles(v))
    assert [b.mass for b in model.bodies] == [b.mass for b in lumped.bodies]
