"""
The state messages of traffic slots: a rigid-body vehicle of a feed publishes its bodies.

A WIM record built as rigid bodies (class 9: tractor and semitrailer) runs through a truck
node's protocol machine on the slots, in memory; the state of its slot carries the per-axle
body displacements and each body's bounce and pitch, equal to ``simulate()`` of the same
vehicle.  With walking beams under the tandems the axle joints stay beside the bodies', and
each beam's bounce (its pivot) and pitch follow, from the wheel states of ``simulate()``.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vbi_twin.core import vehicle_models
from vbi_twin.core.model import build_model
from vbi_twin.core.records import TrafficRecord
from vbi_twin.core.simulate import simulate
from vbi_twin.core.slots import slot_vehicles, SlotFleet, SlotTable
from vbi_twin.core.stepper import BridgeStepper
from vbi_twin.core.traffic import record_to_vehicle
from vbi_twin.core.vehicles import vehicle_axles
from vbi_twin.io.config_files import load_config
from vbi_twin.nodes.messages import axle_ids
from vbi_twin.protocol.truck_side import TruckSide
from vbi_twin.protocol.truck_states import StateReadout

CASE = str(Path(__file__).resolve().parents[1] / 'config' / 'la_son_tuy_loan.yaml')
K, EVERY, DURATION, ENTRY = 20, 10, 2.5, 0.3


def _record():
    return TrafficRecord(time_s=ENTRY, lane=1, speed=25.0, direction=1,
                         axle_spacings=(3.6, 9.0, 1.3), axle_loads=(50e3, 70e3, 70e3, 60e3),
                         vehicle_class=9, name='wim1')


def _base():
    base = load_config(CASE)
    return replace(base, solver=replace(base.solver, duration=DURATION, coupling='block',
                                        block_steps=K))


def _live_states(vehicle):
    """Run the slots' machine against an in-memory bridge; the slot states it returns."""
    base = _base()
    model = build_model(replace(base, vehicles=slot_vehicles(2, 5)))
    slots = SlotFleet(model, SlotTable(2, 5), iter([vehicle]), block_steps=K)
    side = TruckSide(model, list(model.fleet.names), K, slots=slots, state_every=EVERY)
    readout = StateReadout(axle_ids(model.fleet), model.config.solver.tyres)
    st = BridgeStepper(model.structure, model.profile)
    n, nax = model.n_steps, model.fleet.n_axles
    states, plans, out, b = {}, {}, side.register(0.0), 0
    got = []
    while True:
        got += [s for body in out.bodies for s in readout.states(body)]
        for blk in out.blocks:
            for r in range(blk.x.shape[0]):
                (states if r < blk.n_states else plans)[blk.k0 + r] = (
                    blk.x[r], blk.f[r] if r < blk.n_states else blk.xdot[r])
        if b >= n:
            return got
        e = min(b + K, n)
        if all(k in plans for k in range(b + 1, e + 1)) and side.k == b:
            # always the bridge's surfaces (the road alone off the deck, as the bridge's)
            px = np.array([plans[k][0] for k in range(b + 1, e + 1)])
            pv = np.array([plans[k][1] for k in range(b + 1, e + 1)])
            surf = st.predict_surfaces(px, pv, *states[b])
            blk = type('S', (), {'k0': b + 1, 'axles': np.arange(nax),
                                 'surf': surf[:, :, :3].copy()})
            out = side.on_surface(blk, 0.0)
        elif all(k in states for k in range(b + 1, e + 1)):
            st.step_block(np.array([states[k][0] for k in range(b + 1, e + 1)]),
                          np.array([states[k][1] for k in range(b + 1, e + 1)]))
            b = e
            out = side.run_ahead(0.0)
        else:
            out = side.run_ahead(0.0)


@pytest.mark.parametrize('beams', [None, (400.0, 60.0)])
def test_a_rigid_slot_publishes_its_bodies_as_simulate(beams):
    vehicle = record_to_vehicle(_record(), gravity=_base().solver.gravity, model='rigid',
                                walking_beams=beams)
    assert vehicle.model == 'tractor_semitrailer'
    states = _live_states(vehicle)
    assert states and {s.vehicle for s in states} == {'slot00'}
    names = states[0].names
    assert names[:4] == tuple(axle_ids(build_model(replace(
        _base(), vehicles=slot_vehicles(2, 5))).fleet)[:4])     # the axles stay joints
    bodies = ('slot00/body0/bounce', 'slot00/body0/pitch', 'slot00/body1/bounce',
              'slot00/body1/pitch')
    assert names[4:8] == bodies
    ref = simulate(replace(_base(), vehicles=(vehicle,)))
    names_ro, ro = vehicle_models.body_readout(vehicle, ref.config.solver.tyres)
    assert len(names_ro) == 4
    # the walking beams under the tandems: the pivot's bounce and the beam's pitch
    model = vehicle_models.of_vehicle(vehicle, vehicle_axles(vehicle, ref.config.solver.tyres))
    assert names[8:] == tuple(f'slot00/beam{j}/{c}' for j in range(len(model.beams))
                              for c in ('bounce', 'pitch'))
    assert (len(model.beams) > 0) == (beams is not None)
    moved, checked, tilted = 0.0, 0, 0.0
    for s in states:
        assert s.k % EVERY == 0 and s.z.shape == (8 + 2 * len(model.beams), 3)
        np.testing.assert_allclose(s.z[:4, 0], ref.body[s.k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.z[4:8, 0], ro @ ref.body[s.k], rtol=0, atol=1e-9)
        for j, bm in enumerate(model.beams):
            i1, i2 = bm.axles
            x1, x2 = model.offsets[i1], model.offsets[i2]
            u1, u2 = ref.wheel[s.k, i1], ref.wheel[s.k, i2]
            slope = (u2 - u1) / (x2 - x1)
            np.testing.assert_allclose(s.z[8 + 2 * j:10 + 2 * j, 0],
                                       [u1 + slope * (bm.pivot - x1), slope], rtol=0,
                                       atol=1e-9)
            tilted = max(tilted, abs(slope))
        moved = max(moved, float(np.abs(s.z[4:8, 0]).max()))
        checked += 1
    assert checked > 20 and moved > 1e-4          # the bodies bounce and pitch on the way
    assert beams is None or tilted > 1e-5
