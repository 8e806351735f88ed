"""
Walking-beam axle groups: statics, free vibration, energy, load sharing, coupled runs, inputs.

The references are written here from the geometry: a one-body truck on a steer axle and a
walking beam (pivot between its two axles, one suspension for the group), as dense matrices
over ``(z, theta, w_0, z_B, phi)`` (tyres) or ``(z, theta)`` with the beam moved by the road
(no-jump wheels), integrated with the average-acceleration rule written out here.
"""

import dataclasses

import numpy as np
import pytest
from scipy.linalg import eigh

from vbi_twin.core import kernels, newmark
from vbi_twin.core.config import AxleConfig, VbiConfig, VehicleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.simulate import simulate
from vbi_twin.core.vehicle_models import build, of_vehicle
from vbi_twin.core.vehicles import build_fleet, HL93_AXLES, vehicle_axles
from vbi_twin.io.config_files import from_params, load_config, to_params

from tests.helpers import run_cli

G = 9.81
# one body (x -1.5 .. 8.0, centre of mass 3.2 m) on a steer axle and a walking beam
M, I, X = 14000.0, 6.0e4, 3.2
X0, X1, X2, XP = 0.0, 4.6, 5.9, 5.3
MW = (500.0, 700.0, 650.0)
K0, C0 = 4.0e5, 5.0e3
MB, JB, KG, CG = 400.0, 150.0, 2.0e6, 1.2e4
KT, CT = (1.0e6, 1.8e6, 1.7e6), (2.0e3, 3.0e3, 3.0e3)
D1, D2 = X1 - XP, X2 - XP


def _truck(tyres=False, damped=True, pivot=XP):
    c = 1.0 if damped else 0.0
    axles = tuple(AxleConfig(offset=x, wheel_mass=w, stiffness=K0 if i == 0 else 9e5,
                             damping=c * C0 if i == 0 else 0.0,
                             tyre_stiffness=KT[i] if tyres else 0.0,
                             tyre_damping=c * CT[i] if tyres else 0.0)
                  for i, (x, w) in enumerate(zip((X0, X1, X2), MW)))
    return VehicleConfig(preset='custom', model='custom', name='wb', axles=axles,
                         body_masses=(M,), body_inertias=(I,), body_positions=(X,),
                         body_fronts=(-1.5,), body_rears=(8.0,), axle_bodies=(0, 0, 0),
                         beam_axles=(1, 2), beam_pivots=(pivot,), beam_masses=(MB,),
                         beam_inertias=(JB,), beam_stiffness=(KG,),
                         beam_damping=(c * CG,))


def _lever_loads(pivot=XP):
    d1, d2 = X1 - pivot, X2 - pivot
    rs = M * G * (pivot - X) / pivot            # moments about the pivot / the steer axle
    rp = M * G * X / pivot
    return np.array([rs + MW[0] * G, (rp + MB * G) * d2 / (d2 - d1) + MW[1] * G,
                     (rp + MB * G) * -d1 / (d2 - d1) + MW[2] * G])


def _dense(tyres, damped=True):
    """M, C, K of the reference; with tyres also the tyre rows ``u = B x``."""
    c = 1.0 if damped else 0.0
    a0, ap = np.array([1.0, X0 - X]), np.array([1.0, XP - X])
    if not tyres:
        k = K0 * np.outer(a0, a0) + KG * np.outer(ap, ap)
        return np.diag([M, I]), c * (C0 * np.outer(a0, a0) + CG * np.outer(ap, ap)), k, None
    m = np.zeros((5, 5))
    m[:3, :3] = np.diag([M, I, MW[0]])
    m[3:, 3:] = [[MB + MW[1] + MW[2], MW[1] * D1 + MW[2] * D2],
                 [MW[1] * D1 + MW[2] * D2, JB + MW[1] * D1 ** 2 + MW[2] * D2 ** 2]]
    s0 = np.array([-a0[0], -a0[1], 1.0, 0.0, 0.0])       # steer suspension elongation
    sg = np.array([-ap[0], -ap[1], 0.0, 1.0, 0.0])       # group suspension elongation
    b = np.array([[0, 0, 1.0, 0, 0], [0, 0, 0, 1.0, D1], [0, 0, 0, 1.0, D2]])
    k = K0 * np.outer(s0, s0) + KG * np.outer(sg, sg)
    cm = c * (C0 * np.outer(s0, s0) + CG * np.outer(sg, sg))
    return m, cm, k, b


def _state_of(x, v, a, tyres):
    """Kernel state (3, 6) of the reference coordinates ``x`` and their rates."""
    rows = np.array([[1.0, X0 - X], [1.0, X1 - X], [1.0, X2 - X]])
    z = np.zeros((3, 6))
    for c, u in enumerate((x, v, a)):
        z[:, c] = rows @ u[:2]
        if tyres:
            z[:, 3 + c] = (u[2], u[3] + D1 * u[4], u[3] + D2 * u[4])
    return z


def _coords_of(z):
    """Return the reference coordinates (5,) and rates of a kernel state with tyres."""
    rows = np.array([[1.0, X0 - X], [1.0, X1 - X]])
    out = []
    for c in range(2):
        q = np.linalg.solve(rows, z[:2, c])
        phi = (z[2, 3 + c] - z[1, 3 + c]) / (D2 - D1)
        zb = z[1, 3 + c] - D1 * phi
        out.append(np.array([q[0], q[1], z[0, 3 + c], zb, phi]))
    return out


def _kernel_run(veh, z, surfs, dt):
    nm = newmark.constants(dt, 0.25, 0.5)
    f, z1 = np.zeros(3), np.zeros((3, 6))
    zs, fs = [z.copy()], []
    for surf in surfs:
        kernels.vehicle_step(veh, z, surf, nm, f, z1)
        z, z1 = z1, z
        zs.append(z.copy())
        fs.append(f.copy())
    return np.array(zs), np.array(fs)


# --- statics -------------------------------------------------------------------------------

@pytest.mark.parametrize('tyres', [False, True])
def test_static_loads_are_the_lever_rule_and_a_run_from_rest_keeps_them(tyres):
    fleet = build_fleet([_truck(tyres)], 100.0, G)
    expect = _lever_loads()
    assert np.max(np.abs(fleet.static_loads - expect) / expect) <= 1e-9
    _, fs = _kernel_run(fleet.veh, np.zeros((3, 6)), [np.zeros((3, 4))] * 200, 2e-3)
    assert np.max(np.abs(fs / expect - 1.0)) <= 1e-9


def test_a_beam_pivoted_midway_shares_its_load_equally():
    mid = 0.5 * (X1 + X2)
    loads = build_fleet([_truck(pivot=mid)], 100.0, G).static_loads
    assert np.max(np.abs(loads - _lever_loads(mid)) / loads) <= 1e-9
    assert loads[1] - MW[1] * G == pytest.approx(loads[2] - MW[2] * G, rel=1e-12)


def test_rigid_truck_with_a_beam_keeps_the_axle_list_loads_at_their_centre():
    """Built from axles, the beam's mass comes out of its axles' body loads."""
    three = VehicleConfig(model='rigid_truck', beam_axles=(1, 2), beam_masses=(800.0,),
                          beam_inertias=(500.0,))
    loads = build_fleet([three], 100.0, G).static_loads
    hl93 = np.array([a.mass * G for a in HL93_AXLES])
    assert np.max(np.abs(loads - hl93) / hl93) <= 1e-9       # equal loads: pivot midway
    off = dataclasses.replace(three, beam_pivots=(6.0,))
    loads = build_fleet([off], 100.0, G).static_loads
    body = [a.body_mass for a in HL93_AXLES]
    group = (body[1] + body[2]) * G
    expect = hl93.copy()
    expect[1] = group * (8.6 - 6.0) / 4.3 + HL93_AXLES[1].wheel_mass * G
    expect[2] = group * (6.0 - 4.3) / 4.3 + HL93_AXLES[2].wheel_mass * G
    assert np.max(np.abs(loads - expect) / expect) <= 1e-9
    assert loads.sum() == pytest.approx(hl93.sum(), rel=1e-12)


def test_tractor_semitrailer_with_a_trailer_beam_is_in_equilibrium():
    axles = tuple(AxleConfig(offset=x, body_mass=m, wheel_mass=w, stiffness=k, damping=1e4)
                  for x, m, w, k in ((0.0, 4500., 500., 6e5), (5.5, 6200., 800., 1.2e6),
                                     (6.8, 6200., 800., 1.2e6), (15.0, 6000., 700., 1.1e6),
                                     (16.2, 6000., 700., 1.1e6)))
    v = VehicleConfig(preset='custom', axles=axles, model='tractor_semitrailer',
                      beam_axles=(1, 2, 3, 4), beam_masses=(500.0, 450.0),
                      beam_inertias=(200.0, 180.0), beam_pivots=(6.0, 15.5))
    fleet = build_fleet([v], 100.0, G)
    assert fleet.static_loads.sum() == pytest.approx(sum(a.mass for a in axles) * G, rel=1e-12)
    model = of_vehicle(v, vehicle_axles(v))
    # bodies in equilibrium under the supports, the kingpin by the hinge (T^T G)
    s, _, _ = model.support_map()
    w = fleet.static_loads
    support = np.array([w[0] - 500 * G, w[1] + w[2] - 1600 * G - 500 * G,
                        w[3] + w[4] - 1400 * G - 450 * G])
    res = s.T @ support - model.gravity_load(G)
    assert np.max(np.abs(res)) <= 1e-9 * w.sum()
    _, fs = _kernel_run_n(fleet.veh, 200)
    assert np.max(np.abs(fs / w - 1.0)) <= 1e-9


# --- free vibration and energy -------------------------------------------------------------

def _periods(tyres):
    m, _, k, b = _dense(tyres, damped=False)
    if tyres:
        k = k + b.T @ np.diag(KT) @ b
    lam, vec = eigh(k, m)
    fleet = build_fleet([_truck(tyres, damped=False)], 100.0, G)
    errors = []
    for mode in range(len(lam)):
        w = np.sqrt(lam[mode])
        dt = 2 * np.pi / w / 400.0
        x = vec[:, mode] * 1e-4 / np.abs(vec[:, mode]).max()
        z = _state_of(x, 0 * x, np.linalg.solve(m, -k @ x), tyres)
        zs, _ = _kernel_run(fleet.veh, z, [np.zeros((3, 4))] * 4000, dt)
        sig = zs[:, :, [0, 3]].reshape(len(zs), -1)
        y = sig[:, np.argmax(np.abs(sig[0]))]
        s = np.sign(y)
        idx = np.flatnonzero(s[1:] != s[:-1])
        tz = (idx + y[idx] / (y[idx] - y[idx + 1])) * dt
        w_num = 2.0 * np.arctan(w * dt / 2.0) / dt      # average acceleration per step
        errors.append(abs(np.pi / np.mean(np.diff(tz)) / w_num - 1.0))
    return np.sqrt(lam) / (2 * np.pi), errors


@pytest.mark.parametrize('tyres', [False, True])
def test_free_vibration_matches_the_dense_eigenproblem(tyres):
    freqs, errors = _periods(tyres)
    assert len(freqs) == (5 if tyres else 2)
    assert max(errors) < 1e-7, (freqs, errors)
    if not tyres:       # no-jump: the body on its supports, the beam held by the road
        model = of_vehicle(_truck(), _truck().axles)
        assert np.max(np.abs(model.frequencies() / freqs - 1.0)) <= 1e-12


def test_undamped_energy_is_conserved_on_a_flat_rigid_road():
    m, _, k, b = _dense(True, damped=False)
    k = k + b.T @ np.diag(KT) @ b
    x0 = np.array([2e-3, -4e-4, 1e-3, -1.5e-3, 3e-3])
    fleet = build_fleet([_truck(True, damped=False)], 100.0, G)
    z = _state_of(x0, 0 * x0, np.linalg.solve(m, -k @ x0), True)
    zs, fs = _kernel_run(fleet.veh, z, [np.zeros((3, 4))] * 3000, 1e-3)
    energy = []
    for zk in zs:
        x, v = _coords_of(zk)
        energy.append(0.5 * (v @ m @ v + x @ k @ x))
    energy = np.array(energy)
    assert np.all(fs > 0.0)                                  # the tyres stay on the road
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-10
    x_end, _ = _coords_of(zs[-1])
    assert np.abs(x_end - x0).max() > 1e-4                   # it does vibrate


# --- load sharing over a step bump ---------------------------------------------------------

V, XS, DT = 15.0, 7.0, 1e-3


def _road(x, h, length):
    """Return a cosine step of height ``h`` over ``length`` from XS: r, dr/dx, d2r/dx2."""
    xi = np.clip((x - XS) / length, 0.0, 1.0)
    inside = (x > XS) & (x < XS + length)
    r = 0.5 * h * (1.0 - np.cos(np.pi * xi))
    r1 = np.where(inside, 0.5 * h * np.pi / length * np.sin(np.pi * xi), 0.0)
    r2 = np.where(inside, 0.5 * h * (np.pi / length) ** 2 * np.cos(np.pi * xi), 0.0)
    return r, r1, r2


def _surfaces(h, length, steps):
    out = []
    for n in range(1, steps + 1):
        x = V * n * DT - np.array([X0, X1, X2])
        r, r1, r2 = _road(x, h, length)
        out.append(np.column_stack([r, r1 * V, r2 * V * V, np.zeros(3)]))
    return out


def _dense_no_jump(surfs, w):
    """Run the reference with the beam moved by the road: body on steer and group springs."""
    m, c, k, _ = _dense(False)
    a0, ap = np.array([1.0, X0 - X]), np.array([1.0, XP - X])
    mb = np.array([[MB + MW[1] + MW[2], MW[1] * D1 + MW[2] * D2],
                   [MW[1] * D1 + MW[2] * D2, JB + MW[1] * D1 ** 2 + MW[2] * D2 ** 2]])
    lever = np.array([[D2, -D1], [-1.0, 1.0]]) / (D2 - D1)   # (z_B, phi) of (s_1, s_2)
    x, v, a = np.zeros(2), np.zeros(2), np.zeros(2)
    eff = 4 / DT ** 2 * m + 2 / DT * c + k
    out = []
    for s in surfs:
        b = lever @ s[1:3, :3]          # rows z_B, phi; columns displacement, rate, accel.
        rhs = (a0 * (K0 * s[0, 0] + C0 * s[0, 1]) + ap * (KG * b[0, 0] + CG * b[0, 1])
               + m @ (4 / DT ** 2 * x + 4 / DT * v + a) + c @ (2 / DT * x + v))
        x1 = np.linalg.solve(eff, rhs)
        a1 = 4 / DT ** 2 * (x1 - x) - 4 / DT * v - a
        v1 = v + 0.5 * DT * (a + a1)
        x, v, a = x1, v1, a1
        fg = KG * (b[0, 0] - ap @ x) + CG * (b[0, 1] - ap @ v)
        r = mb @ b[:, 2] + np.array([fg, 0.0])
        f12 = np.linalg.solve(np.array([[1.0, 1.0], [D1, D2]]), r)
        f0 = K0 * (s[0, 0] - a0 @ x) + C0 * (s[0, 1] - a0 @ v) + MW[0] * s[0, 2]
        out.append(w + np.array([f0, *f12]))
    return np.array(out)


def _dense_tyres(surfs, w):
    """Run the reference with every wheel on a tyre (unilateral contact, the kernel's law)."""
    m, c, k, b = _dense(True)
    kt, ct = np.array(KT), np.array(CT)
    x, v, a = np.zeros(5), np.zeros(5), np.zeros(5)
    out = []
    for s in surfs:
        on = np.ones(3, dtype=bool)
        for _ in range(8):
            ks = k + b[on].T @ np.diag(kt[on]) @ b[on]
            cs = c + b[on].T @ np.diag(ct[on]) @ b[on]
            load = b[on].T @ (kt[on] * s[on, 0] + ct[on] * s[on, 1]) - b[~on].T @ w[~on]
            rhs = load + m @ (4 / DT ** 2 * x + 4 / DT * v + a) + cs @ (2 / DT * x + v)
            x1 = np.linalg.solve(4 / DT ** 2 * m + 2 / DT * cs + ks, rhs)
            a1 = 4 / DT ** 2 * (x1 - x) - 4 / DT * v - a
            v1 = v + 0.5 * DT * (a + a1)
            ft = w + kt * (s[:, 0] - b @ x1) + ct * (s[:, 1] - b @ v1)
            flip = (on & (ft < 0.0)) | (~on & (ft > 0.0))
            if not flip.any():
                break
            on = on ^ flip
        x, v, a = x1, v1, a1
        out.append(np.where(on, ft, 0.0))
    return np.array(out)


@pytest.mark.parametrize('tyres, h, length', [(False, 0.02, 0.5), (True, 0.02, 0.5),
                                              (True, 0.08, 0.2)])
def test_load_sharing_over_a_step_matches_the_dense_model(tyres, h, length):
    steps = int((XS + X2 + 6.0) / V / DT)
    surfs = _surfaces(h, length, steps)
    fleet = build_fleet([_truck(tyres)], 100.0, G)
    w = fleet.static_loads
    _, fs = _kernel_run(fleet.veh, np.zeros((3, 6)), surfs, DT)
    ref = (_dense_tyres if tyres else _dense_no_jump)(surfs, w)
    scale = np.abs(ref).max()
    assert np.max(np.abs(fs - ref)) <= 1e-9 * scale, np.max(np.abs(fs - ref)) / scale
    # the front beam axle climbs first: the beam shares the climb with the rear one
    t1 = int((XS + X1) / V / DT)
    t2 = int((XS + X2) / V / DT)
    assert np.max(np.abs(fs[t1:t2, 2] - w[2])) > 0.02 * w[2]
    if h > 0.05:
        assert np.any(ref[:, 1:] == 0.0)        # a beam tyre leaves the road


# --- coupled runs and inputs ---------------------------------------------------------------

def test_walking_beam_truck_crosses_the_case_study():
    v = _truck(tyres=True)
    res = simulate(VbiConfig(vehicles=(dataclasses.replace(v, speed=80 / 3.6),)))
    assert np.isfinite(res.impact_factor) and 1.0 <= res.impact_factor < 1.5
    assert np.allclose(res.contact_force[0], _lever_loads(), rtol=1e-9)
    assert np.all(np.isfinite(res.contact_force))


@pytest.mark.parametrize('change, key', [
    ({'beam_pivots': (6.2,)}, 'vehicle.beam_pivots'),            # behind its rear axle
    ({'beam_pivots': (4.6,)}, 'vehicle.beam_pivots'),            # on an axle
    ({'beam_axles': (0, 2)}, 'vehicle.beam_axles'),              # not consecutive
    ({'beam_axles': (1,)}, 'vehicle.beam_axles'),                # not a pair
    ({'beam_axles': (2, 3)}, 'vehicle.beam_axles'),              # no axle 3
    ({'beam_masses': (0.0,)}, 'vehicle.beam_masses'),
    ({'beam_inertias': (-1.0,)}, 'vehicle.beam_inertias'),
    ({'beam_masses': ()}, 'vehicle.beam_masses'),
    ({'beam_stiffness': (1e6, 1e6)}, 'vehicle.beam_stiffness'),
    ({'beam_damping': (-1.0,)}, 'vehicle.beam_damping'),
])
def test_bad_beams_are_refused(change, key):
    with pytest.raises(ConfigError, match=key.replace('.', r'\.')):
        dataclasses.replace(_truck(), **change)


def test_beams_need_a_rigid_body_model_and_one_body():
    with pytest.raises(ConfigError, match=r'vehicle\.beam_axles'):
        VehicleConfig(beam_axles=(1, 2), beam_masses=(500.0,), beam_inertias=(100.0,))
    with pytest.raises(ConfigError, match=r'vehicle\.beam_masses'):
        VehicleConfig(model='rigid_truck', beam_masses=(500.0,))
    # across the fifth wheel: the drive axle on the tractor, the first trailer axle behind it
    with pytest.raises(ConfigError, match=r'vehicle\.beam_axles'):
        VehicleConfig(preset='class9', model='tractor_semitrailer', beam_axles=(1, 2),
                      beam_masses=(500.0,), beam_inertias=(100.0,))
    # a beam heavier than the body load of its axles (a model built from the axle list)
    with pytest.raises(ConfigError, match=r'vehicle\.beam_masses'):
        VehicleConfig(model='rigid_truck', beam_axles=(1, 2), beam_masses=(3.0e4,),
                      beam_inertias=(100.0,))
    # a body on one beam alone pitches freely
    two = tuple(AxleConfig(offset=x, body_mass=5000.0, wheel_mass=500.0, stiffness=1e6)
                for x in (0.0, 1.3))
    with pytest.raises(ConfigError, match=r'vehicle\.beam_axles'):
        VehicleConfig(preset='custom', axles=two, model='rigid_truck', beam_axles=(0, 1),
                      beam_masses=(500.0,), beam_inertias=(100.0,))
    mixed = dataclasses.replace(_truck().axles[2], tyre_stiffness=1e6)
    with pytest.raises(ConfigError, match=r'tyre_stiffness'):
        dataclasses.replace(_truck(), axles=_truck().axles[:2] + (mixed,))
    assert build('rigid_truck', HL93_AXLES).beams == ()


def test_class9_with_a_beam_on_its_trailer_tandem():
    v = VehicleConfig(preset='class9', model='tractor_semitrailer', beam_axles=(3, 4),
                      beam_masses=(600.0,), beam_inertias=(250.0,))
    fleet = build_fleet([v], 100.0, G)
    base = build_fleet([VehicleConfig(preset='class9', model='tractor_semitrailer')],
                       100.0, G)
    assert fleet.static_loads.sum() == pytest.approx(base.static_loads.sum() + 600.0 * G,
                                                     rel=1e-12)
    # pivot midway: the two beam axles carry equal loads above their wheels
    assert fleet.veh[3, 0] == pytest.approx(fleet.veh[4, 0], rel=1e-12)
    _, fs = _kernel_run_n(fleet.veh, 300)
    assert np.max(np.abs(fs / fleet.static_loads - 1.0)) <= 1e-9


def _kernel_run_n(veh, steps):
    n = veh.shape[0]
    nm = newmark.constants(2e-3, 0.25, 0.5)
    z, z1, f = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros(n)
    fs = []
    for _ in range(steps):
        kernels.vehicle_step(veh, z, np.zeros((n, 4)), nm, f, z1)
        z, z1 = z1, z
        fs.append(f.copy())
    return z, np.array(fs)


YAML = """
/**:
  ros__parameters:
    vehicles:
      names: [wb]
      wb:
        preset: hl93
        model: rigid_truck
        beam_axles: [1, 2]
        beam_pivots: [6.0]
        beam_masses: [800.0]
        beam_inertias: [%s]
"""


def test_yaml_round_trip_and_cli_refusal(tmp_path):
    good = tmp_path / 'good.yaml'
    good.write_text(YAML % '500.0')
    cfg = load_config(str(good))
    (v,) = cfg.vehicles
    assert v.beam_axles == (1, 2) and v.beam_pivots == (6.0,)
    assert from_params(to_params(cfg)) == cfg
    bad = tmp_path / 'bad.yaml'
    bad.write_text(YAML % '-500.0')
    code, _, err = run_cli('crossing', '--config', str(bad))
    assert code == 2 and 'beam_inertias' in err and 'Traceback' not in err
