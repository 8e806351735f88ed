"""When the vehicles of a stream enter and leave the model, per step and per block of steps."""

import math

import numpy as np
import pytest

from vbi_twin.core.config import VehicleConfig
from vbi_twin.core.model import build_model
from vbi_twin.core.vehicle_schedule import DynamicFleet, VehicleSchedule

from tests.test_traffic_stream import _cfg

DT = 1e-3


def _schedule(block_steps, entries=(0.0381, 0.0702)):
    model = build_model(_cfg())
    cfg = model.config
    fleet = DynamicFleet(cfg.corridor_length, cfg.solver.gravity, model.structure.nm,
                         model.profile)
    vehicles = [VehicleConfig(entry_time=t, name=f'v{i}') for i, t in enumerate(entries)]
    return VehicleSchedule(vehicles, fleet, DT, model.structure.span('deck'), block_steps)


def _due(t):
    return max(0, math.floor(t / DT) - 1)


def test_one_step_blocks_admit_each_vehicle_at_its_due_step():
    sched = _schedule(1)
    due = _due(0.0381)
    assert sched.next_arrival == due
    assert sched.admit(due - 1) == []
    assert [a.vehicle.name for a in sched.admit(due)] == ['v0']


@pytest.mark.parametrize('block', [7, 20])
def test_blocks_admit_at_the_boundary_before_and_release_at_the_boundary_after(block):
    sched = _schedule(block)
    due0, due1 = _due(0.0381), _due(0.0702)
    b0 = due0 // block * block                 # the last boundary at or before the due step
    assert b0 < due0 and sched.next_arrival == b0
    for k in range(b0 + 1, b0 + block):        # inside a block nothing enters
        assert sched.admit(k) == []
    got = sched.admit(b0)
    assert [a.vehicle.name for a in got] == ['v0']
    assert sched.next_arrival == due1 // block * block
    k_dep = got[0].k_depart
    first = -(-k_dep // block) * block         # the first boundary at or after it
    assert sched.next_departure == first
    if first != k_dep:
        assert sched.depart(k_dep) == []       # (not a boundary)
    assert sched.depart(first - block) == []
    assert sched.depart(first) == ['v0']


def test_block_steps_must_be_positive():
    with pytest.raises(ValueError, match='block_steps'):
        _schedule(0)


def test_fleet_carries_contact_forces_and_arrivals_start_with_their_static_loads():
    sched = _schedule(1)
    fleet = sched.fleet
    sched.admit(_due(0.0381))
    first = fleet.axles_of(0)
    np.testing.assert_array_equal(fleet.forces, fleet.fleet.static_loads)
    fleet.forces[first] = [1.0, 2.0, 3.0][:len(first)]      # as a driver's step leaves them
    held = fleet.forces[first].copy()
    sched.admit(_due(0.0702))
    assert fleet.names == ('v0', 'v1')
    np.testing.assert_array_equal(fleet.forces[fleet.axles_of(0)], held)
    loads = fleet.fleet.static_loads[fleet.axles_of(1)]
    assert loads.min() > 0
    np.testing.assert_array_equal(fleet.forces[fleet.axles_of(1)], loads)
    fleet.remove([0])
    np.testing.assert_array_equal(fleet.forces, loads)      # the one left keeps its forces
