"""Virtual sensors: rows against closed forms, the time loop's probes against snapshots."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from vbi_twin.core.config import DeckConfig, VbiConfig, with_overrides
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import build_model
from vbi_twin.core.sensors import (Measurements, QUANTITIES, sample, Sensor, sensor_row,
                                   SensorsConfig, UNITS)
from vbi_twin.core.simulate import simulate

#: A sensor of every quantity on every structure, at ends, nodes and inside elements.
ALL = SensorsConfig((
    Sensor('d_mid', 'deck', 16.5, 'displacement'),
    Sensor('d_vel', 'deck', 10.3, 'velocity'),
    Sensor('d_acc', 'deck', 16.5, 'acceleration'),
    Sensor('d_rot0', 'deck', 0.0, 'rotation'),
    Sensor('d_rot1', 'deck', 33.0, 'rotation'),
    Sensor('d_eps', 'deck', 16.5, 'strain'),
    Sensor('d_eps2', 'deck', 7.1, 'strain'),
    Sensor('s1_acc', 'slab1', 3.0, 'acceleration'),
    Sensor('s1_eps', 'slab1', 2.2, 'strain'),
    Sensor('s2_vel', 'slab2', 3.7, 'velocity'),
    Sensor('s2_d', 'slab2', 3.0, 'displacement'),
))

#: A coarser mesh and a shorter free vibration than the case study's (every sensor off a node).
COARSE = {'deck.n_elements': 10, 'slab.n_elements': 4, 'solver.free_vibration': 0.2}

#: A washed-out abutment end on stiff soil: tensionless slabs lift off and land.
LIFTING = {'soil.modulus': 1e9, 'soil.void_length': 3.0, 'soil.tensionless': True}


def _cfg(**over):
    base = VbiConfig(deck=DeckConfig(section_depth=1.6, neutral_axis=1.1), sensors=ALL)
    return with_overrides(base, over)


@pytest.mark.parametrize('coupling', ['staggered', 'block', 'iterated'])
@pytest.mark.parametrize('variant', ['linear', 'tensionless', 'tyres'])
def test_recorded_sensors_equal_the_rows_on_the_snapshot_states(coupling, variant):
    """Result.sensors (probes of the time loop, Newmark rates) = r @ (u, v, a) of every step."""
    over = {'solver.coupling': coupling, **COARSE}
    if variant == 'tensionless':
        over.update(LIFTING)
    if variant == 'tyres':
        over['solver.tyres'] = True
    cfg = _cfg(**over)
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    snaps = res.snapshots
    assert np.array_equal(snaps.steps, np.arange(len(res.t)))
    for s in cfg.sensors:
        state = {'velocity': snaps.v, 'acceleration': snaps.a}.get(s.quantity, snaps.u)
        ref = state @ sensor_row(model, s)
        assert np.max(np.abs(ref)) > 0.0, s.name
        err = np.max(np.abs(res.sensors[s.name] - ref)) / np.max(np.abs(ref))
        assert err < 1e-9, (s.name, err)
    plain = simulate(cfg, model)            # without snapshots: the compiled loop
    for name, y in res.sensors.items():
        assert np.max(np.abs(plain.sensors[name] - y)) <= 1e-9 * np.max(np.abs(y)), name
    if variant == 'tensionless':
        assert res.contact is not None


def test_a_run_from_a_mid_run_state_continues_the_sensors():
    """Velocity and acceleration start from r @ v, r @ a of the initial state."""
    cfg = _cfg(**{'solver.coupling': 'staggered'})
    model = build_model(cfg)
    full = simulate(cfg, model, snapshot_at=(700,))
    snaps = full.snapshots
    i = int(np.flatnonzero(snaps.steps == 700)[0])
    tail = simulate(cfg, model, initial=snaps.state(i))
    for name, y in tail.sensors.items():
        ref = full.sensors[name][700:]
        assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref)), name


def test_without_sensors_the_result_has_none():
    res = simulate(with_overrides(VbiConfig(), {'solver.duration': 0.05}))
    assert res.sensors == {}


def _static(model, loads):
    """Displacement (free DOFs) under downward point loads ``[(x m, P N)]``, solved with K."""
    f = np.zeros(model.structure.asm.n_free)
    from vbi_twin.core.responses import operator_vector
    for x, p in loads:
        f -= p * operator_vector(model, x, 1, 0)
    return scipy.linalg.cho_solve_banded((model.structure.k_factor, False), f)


@pytest.mark.parametrize('a', [8.25, 13.2, 16.5])
def test_rows_give_the_simply_supported_beam_under_a_static_load(a):
    """w, dw/dx and the bottom-fibre strain M c / EI (M = P a b / L at the load) of a beam."""
    c, depth = 0.7, 1.6
    cfg = with_overrides(VbiConfig(), {'slab.length': 0.0, 'deck.section_depth': depth,
                                       'deck.neutral_axis': c})
    model = build_model(cfg)
    deck = cfg.deck
    span, ei, p = deck.span, deck.modulus * deck.inertia, 2.0e5
    b = span - a
    u = _static(model, [(a, p)])

    def w(x):          # up +: a downward load deflects the beam down
        if x <= a:
            return -p * b * x * (span ** 2 - b ** 2 - x ** 2) / (6 * span * ei)
        return -p * a * (span - x) * (span ** 2 - a ** 2 - (span - x) ** 2) / (6 * span * ei)

    def slope(x):
        if x <= a:
            return -p * b * (span ** 2 - b ** 2 - 3 * x ** 2) / (6 * span * ei)
        xr = span - x
        return p * a * (span ** 2 - a ** 2 - 3 * xr ** 2) / (6 * span * ei)

    def moment(x):     # sagging +
        return p * b * x / span if x <= a else p * a * (span - x) / span

    for x in (0.0, 3.3, 5.0, a, 20.1, 29.7, 33.0):
        for q, ref in (('displacement', w(x)), ('rotation', slope(x)),
                       ('strain', moment(x) * c / ei)):
            got = sensor_row(model, Sensor('s', 'deck', x, q)) @ u
            scale = {'displacement': abs(w(a)), 'rotation': abs(slope(0.0)),
                     'strain': moment(a) * c / ei}[q]
            assert abs(got - ref) <= 1e-9 * scale, (x, q, got, ref)
    strain = sensor_row(model, Sensor('s', 'deck', a, 'strain')) @ u
    assert strain > 0.0                     # sagging: the bottom fibre in tension
    half = with_overrides(cfg, {'deck.neutral_axis': None})
    assert half.deck.fibre_distance == depth / 2


def test_slab_strain_uses_its_thickness_and_neutral_axis():
    cfg = with_overrides(VbiConfig(sensors=SensorsConfig((
        Sensor('e1', 'slab1', 2.5, 'strain'), Sensor('e2', 'slab2', 2.5, 'strain')))),
        {'slab2.neutral_axis': 0.05})
    model = build_model(cfg)
    u = _static(model, [(2.5, 1e5), (model.structure.span('slab2')[0] + 2.5, 1e5)])
    r1, r2 = (sensor_row(model, s) for s in cfg.sensors)
    from vbi_twin.core.responses import operator_vector
    x2 = model.structure.span('slab2')[0] + 2.5
    k1, k2 = (0.5 * (operator_vector(model, x, -1, 2) + operator_vector(model, x, 1, 2)) @ u
              for x in (2.5, x2))              # at a node: the mean of both sides
    assert r1 @ u == pytest.approx(0.1 * k1, rel=1e-12)    # thickness 0.2 / 2
    assert r2 @ u == pytest.approx(0.05 * k2, rel=1e-12)
    assert r1 @ u > 0.0


def test_crawling_force_reads_the_static_closed_forms():
    """A slow moving force: the recorded midspan strain follows M c / EI of the load."""
    from vbi_twin.core import validation
    from vbi_twin.core.config import VehicleConfig
    import dataclasses
    veh = VehicleConfig(preset='moving_force', speed=0.5, start_gap=0.0,
                        axles=(validation.YANG_AXLE,))
    base = validation.yang_config('moving_force', free_vibration=0.0)
    cfg = dataclasses.replace(
        base, vehicles=(veh,), deck=dataclasses.replace(base.deck, section_depth=1.0),
        sensors=SensorsConfig((Sensor('eps', 'deck', base.deck.span / 2, 'strain'),
                               Sensor('w', 'deck', base.deck.span / 4, 'displacement'))))
    res = simulate(cfg)
    span, ei = cfg.deck.span, cfg.deck.modulus * cfg.deck.inertia
    p = validation.YANG_AXLE.body_mass * cfg.solver.gravity
    x0 = cfg.slab_of(1).length
    a = np.clip(res.x[:, 0] - x0, 0.0, span)
    moment = p * np.where(a <= span / 2, a / 2, (span - a) / 2)
    eps = moment * 0.5 / ei
    assert np.max(np.abs(res.sensors['eps'] - eps)) < 0.04 * np.max(eps)    # the deck rings
    xs = span / 4
    b = span - a
    w = np.where(xs <= a, -p * b * xs * (span ** 2 - b ** 2 - xs ** 2),
                 -p * a * (span - xs) * (span ** 2 - a ** 2 - (span - xs) ** 2)) / (6 * span * ei)
    assert np.max(np.abs(res.sensors['w'] - w)) < 0.04 * np.max(np.abs(w))


def test_sample_interpolates_in_time_and_is_nan_outside():
    cfg = with_overrides(VbiConfig(sensors=SensorsConfig((
        Sensor('d', 'deck', 16.5, 'displacement'),))), {'solver.duration': 0.2})
    res = simulate(cfg)
    t = np.array([-0.01, 0.0, 0.0105, 0.2, 0.25])
    got = sample(res, t)['d']
    y = res.sensors['d']
    k = 10
    assert got[2] == pytest.approx(0.5 * (y[k] + y[k + 1]), rel=1e-9, abs=1e-18)
    assert got[1] == y[0] and got[3] == y[-1]
    assert np.isnan(got[0]) and np.isnan(got[4])
    with pytest.raises(ConfigError, match='sensors.names'):
        sample(res, t, ['nope'])


@pytest.mark.parametrize('kwargs, key', [
    (dict(structure='pier'), 'sensors.s.structure'),
    (dict(quantity='torque'), 'sensors.s.quantity'),
    (dict(position=-1.0), 'sensors.s.position'),
    (dict(position=float('nan')), 'sensors.s.position'),
    (dict(noise=-1.0), 'sensors.s.noise'),
    (dict(rate=0.0), 'sensors.s.rate'),
    (dict(name=''), 'sensors.names'),
    (dict(name='a,b'), 'sensors.names'),
    (dict(name='t_s'), 'sensors.names'),
])
def test_bad_sensor_fields_name_the_key(kwargs, key):
    args = dict(name='s', structure='deck', position=1.0, quantity='displacement', **{})
    args.update(kwargs)
    with pytest.raises(ConfigError) as exc:
        Sensor(**args)
    assert exc.value.key == key


def test_sensors_config_names_get_and_duplicates():
    a, b = Sensor('a', 'deck', 1.0, 'strain'), Sensor('b', 'slab1', 1.0, 'rotation')
    sc = SensorsConfig((a, b))
    assert sc.names == ('a', 'b') and sc.get('b') is b and len(sc) == 2
    with pytest.raises(ConfigError, match='sensors.names'):
        sc.get('c')
    with pytest.raises(ConfigError, match="'a' is given more than once"):
        SensorsConfig((a, a))
    assert set(UNITS) == set(QUANTITIES)


@pytest.mark.parametrize('over, key', [
    ({'deck.span': 20.0}, 'sensors.d_mid.position'),            # 16.5 fits; d_rot1 at 33 not
    ({'slab.length': 0.0}, 'sensors.s1_acc.structure'),
    ({'slab2.length': 0.0}, 'sensors.s2_vel.structure'),
    ({'slab1.length': 2.0}, 'sensors.s1_acc.position'),
    ({'deck.neutral_axis': None, 'deck.section_depth': None}, 'deck.section_depth'),
    ({'deck.neutral_axis': 2.0}, 'deck.neutral_axis'),
    ({'slab.neutral_axis': 0.3}, 'slab.neutral_axis'),
])
def test_sensors_off_their_structure_are_refused(over, key):
    with pytest.raises(ConfigError) as exc:
        _cfg(**over)
    if key == 'sensors.d_mid.position':
        assert exc.value.key.startswith('sensors.') and exc.value.key.endswith('.position')
    else:
        assert exc.value.key == key


def test_measurements_validate_their_shape_and_time():
    m = Measurements(np.array([0.0, 0.1]), {'a': [1.0, np.nan]}, 'x.csv', 1)
    assert m.names == ('a',) and np.isnan(m.values['a'][1])
    with pytest.raises(ConfigError):
        Measurements(np.array([0.0, 0.0]), {'a': [1.0, 2.0]})
    with pytest.raises(ConfigError):
        Measurements(np.array([0.0, 0.1]), {'a': [1.0]})
