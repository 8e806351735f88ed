"""
The walking beams on the truck state topics: ``<name>/beam<j>/bounce`` and ``/pitch`` rows.

A class 9 record built on walking beams (tandem drive and tandem trailer axles) is stepped
alone on a road whose surface under each axle is given (no-jump wheels: the beam points are
the road's); the state message's beam rows must be the pivot's displacement (m, up +) and the
beam's slope (rad, rear up +) of those surfaces, with their rates and accelerations.  On tyres
the beam points are the wheel states: the rows must give them back at both axles.
"""

import numpy as np
import pytest

from vbi_twin.core import kernels, newmark
from vbi_twin.core.traffic import record_to_vehicle, TrafficRecord
from vbi_twin.core.vehicle_models import of_vehicle
from vbi_twin.core.vehicles import build_fleet, vehicle_axles
from vbi_twin.protocol.truck_states import StateReadout
from vbi_twin.protocol.truck_vehicles import BodyState

G, DT = 9.81, 2e-3
REC = TrafficRecord(time_s=0.0, lane=1, speed=22.0, direction=1,
                    axle_spacings=(5.2, 1.3, 9.6, 1.2),
                    axle_loads=(52.1e3, 71.3e3, 70.8e3, 66.0e3, 64.2e3), vehicle_class=9,
                    name='c9')


def _surface(t, offsets):
    """Return a road wave under each axle (m, m/s, m/s^2): travelling at 22 m/s, 3 m long."""
    w = 2 * np.pi * 22.0 / 3.0
    ph = w * (t - np.asarray(offsets) / 22.0)
    return 0.01 * np.sin(ph), 0.01 * w * np.cos(ph), -0.01 * w * w * np.sin(ph)


def _state(tyres, steps=120):
    v = record_to_vehicle(REC, gravity=G, model='rigid', walking_beams=(400.0, 150.0))
    fleet = build_fleet([v], 100.0, G, tyres=tyres)
    model = of_vehicle(v, vehicle_axles(v, tyres))
    n = fleet.n_axles
    z, z1, f = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros(n)
    nm = newmark.constants(DT, 0.25, 0.5)
    for k in range(1, steps + 1):
        surf = np.zeros((n, 4))
        surf[:, 0], surf[:, 1], surf[:, 2] = _surface(k * DT, model.offsets)
        kernels.vehicle_step(fleet.veh, z, surf, nm, f, z1)
        z, z1 = z1, z
    rows = np.arange(n)
    st, = StateReadout([f'c9/{i}' for i in range(n)], tyres).states(
        BodyState(steps, z, (('c9', rows, rows, v),)))
    return v, model, z, st, steps * DT


def test_beam_rows_are_the_pivot_and_slope_of_the_road_under_the_beam():
    v, model, z, st, t = _state(tyres=False)
    assert len(model.beams) == 2
    names = list(st.names)
    assert names[-4:] == ['c9/beam0/bounce', 'c9/beam0/pitch', 'c9/beam1/bounce',
                          'c9/beam1/pitch']
    assert names[5:9] == ['c9/body0/bounce', 'c9/body0/pitch', 'c9/body1/bounce',
                          'c9/body1/pitch']
    assert st.z.shape == (len(names), 3)
    s = np.array(_surface(t, model.offsets)).T            # (axle, [s, s', s''])
    moved = 0.0
    for j, bm in enumerate(model.beams):
        i1, i2 = bm.axles
        x1, x2 = model.offsets[i1], model.offsets[i2]
        share = (bm.pivot - x1) / (x2 - x1)
        bounce = s[i1] + share * (s[i2] - s[i1])           # the road at the pivot
        pitch = (s[i2] - s[i1]) / (x2 - x1)                # rear up +: the rear axle higher
        scale = np.abs(s).max(axis=0)                      # of s, s', s''
        assert np.all(np.abs(st.z[names.index(f'c9/beam{j}/bounce')] - bounce)
                      <= 1e-12 * scale)
        assert np.all(np.abs(st.z[names.index(f'c9/beam{j}/pitch')] - pitch)
                      <= 1e-12 * scale)
        moved = max(moved, abs(pitch[0]))
    assert moved > 1e-4                                    # the wave pitches the beams


def test_beam_rows_give_back_the_wheel_states_on_tyres():
    v, model, z, st, t = _state(tyres=True)
    names = list(st.names)
    assert np.abs(z[:, 3]).max() > 1e-4
    for j, bm in enumerate(model.beams):
        zb = st.z[names.index(f'c9/beam{j}/bounce')]
        phi = st.z[names.index(f'c9/beam{j}/pitch')]
        for i in bm.axles:
            d = model.offsets[i] - bm.pivot
            np.testing.assert_allclose(zb + phi * d, z[i, 3:6], rtol=1e-9, atol=1e-15)


def test_vehicles_without_beams_have_no_beam_rows():
    v = record_to_vehicle(REC, gravity=G, model='rigid')
    n = len(v.axles)
    rows = np.arange(n)
    st, = StateReadout([f'c9/{i}' for i in range(n)]).states(
        BodyState(0, np.zeros((n, 6)), (('c9', rows, rows, v),)))
    assert not any('/beam' in j for j in st.names)
    assert sum('/body' in j for j in st.names) == 4


@pytest.mark.parametrize('preset', ['hl93'])
def test_sprung_masses_have_axle_rows_only(preset):
    from vbi_twin.core.config import VehicleConfig
    v = VehicleConfig(preset=preset, name='t')
    rows = np.arange(3)
    st, = StateReadout(['t/0', 't/1', 't/2']).states(
        BodyState(0, np.zeros((3, 6)), (('t', rows, rows, v),)))
    assert st.names == ('t/0', 't/1', 't/2')


def test_a_node_of_mixed_vehicles_reads_each_as_alone_and_a_nan_stays_in_its_vehicle():
    """Sprung, rigid and beamed vehicles in one body state: each message as of it alone."""
    from vbi_twin.core.config import VehicleConfig
    vehicles = [record_to_vehicle(REC, gravity=G, model='rigid', walking_beams=(400.0, 150.0)),
                VehicleConfig(preset='hl93', name='t'),
                record_to_vehicle(REC, gravity=G, model='rigid'),
                record_to_vehicle(REC, gravity=G, model='rigid', walking_beams=(400.0, 150.0))]
    names = ['a', 't', 'b', 'c']
    counts = [5, 3, 5, 5]
    rng = np.random.default_rng(5)
    z = rng.normal(size=(sum(counts), 6))
    z[0, 0] = np.nan                                       # vehicle a's front axle
    ids = [f'{n}/{i}' for n, c in zip(names, counts) for i in range(c)]
    starts = np.cumsum([0] + counts)
    owners = tuple((n, np.arange(a, a + c)[::-1], np.arange(a, a + c)[::-1], v)
                   for n, v, a, c in zip(names, vehicles, starts, counts))
    together = StateReadout(ids).states(BodyState(3, z, owners))
    assert [s.vehicle for s in together] == names
    for own, got in zip(owners, together):
        alone, = StateReadout(ids).states(BodyState(3, z, (own,)))
        assert got.names == alone.names and got.k == 3
        np.testing.assert_array_equal(got.z, alone.z)
    assert np.isnan(together[0].z).any()
    assert all(np.isfinite(s.z).all() for s in together[1:])
    assert [len(s.names) for s in together] == [5 + 4 + 4, 3, 5 + 4, 5 + 4 + 4]
    # the reversed rows: the axle rows follow the owner's row order
    np.testing.assert_array_equal(together[1].z, z[starts[1]:starts[2]][::-1, :3])
