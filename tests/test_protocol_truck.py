"""
The truck's side of the block exchange in memory (no ROS): numbers, running ahead, faults.

A small bridge written here (a BridgeStepper: predict the block's surfaces with the forces
held, step the block with the truck's forces) drives the machine; the forces and the deck
response must be those of ``simulate()`` (``kernels.run_block_steps`` / ``run_steps``).
"""

from dataclasses import dataclass, replace
import math
from pathlib import Path

import numpy as np
import pytest

from vbi_twin.core.config import with_overrides
from vbi_twin.core.engagement import corridor_extent, engaged_vehicles
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.slots import PARK, QUARANTINE, slot_vehicles, SlotFleet, SlotTable
from vbi_twin.core.stepper import BridgeStepper
from vbi_twin.io.config_files import load_config
from vbi_twin.protocol.truck_side import RUN_AHEAD_BATCH, TruckSide
from vbi_twin.topics import MALFORMED, NON_FINITE, OUT_OF_ORDER

ROOT = Path(__file__).resolve().parents[1]
CASE = str(ROOT / 'config' / 'la_son_tuy_loan.yaml')


@dataclass(frozen=True)
class Surfaces:
    """A decoded surface block (as nodes.exchange_block.SurfaceBlock)."""

    k0: int
    axles: np.ndarray
    surf: np.ndarray


def config(coupling, K, **more):
    cfg = load_config(CASE)
    return with_overrides(cfg, {'solver.coupling': coupling, 'solver.block_steps': K,
                                'vehicles.0.entry_time': 0.3, **more})


class MiniBridge:
    """The bridge's side of the exchange for every axle of the fleet, in memory."""

    def __init__(self, model, K):
        self.model, self.K, self.n = model, K, model.n_steps
        self.st = BridgeStepper(model.structure, model.profile)
        self.extent = corridor_extent(model.structure)
        self.nax = model.fleet.n_axles
        self.b = 0
        self.states, self.plans = {}, {}
        self.sent = -1
        self.w = [0.0]
        self.exchanges = 0

    def take(self, out, axles=None):
        """Take the rows of a truck node's blocks (``axles``: its fleet axles; None: all)."""
        ax = np.arange(self.nax) if axles is None else axles
        for blk in out.blocks:
            for r in range(blk.x.shape[0]):
                table = self.states if r < blk.n_states else self.plans
                row = table.setdefault(blk.k0 + r, (np.full(self.nax, np.nan),
                                                    np.full(self.nax, np.nan)))
                row[0][ax] = blk.x[r]
                row[1][ax] = blk.f[r] if r < blk.n_states else blk.xdot[r]

    def surface(self):
        """Return the surface block of the next block if due (None: nobody on the corridor)."""
        e = min(self.b + self.K, self.n)
        if self.sent == self.b or any(k not in self.plans or np.isnan(self.plans[k][0]).any()
                                      for k in range(self.b + 1, e + 1)):
            return None
        self.sent = self.b
        px = np.array([self.plans[k][0] for k in range(self.b + 1, e + 1)])
        pv = np.array([self.plans[k][1] for k in range(self.b + 1, e + 1)])
        veh = np.tile(self.model.fleet.vehicle, px.shape[0])
        if not engaged_vehicles(px.ravel(), pv.ravel(), veh, len(self.model.fleet.names),
                                self.extent, float(self.model.profile.prof[4]),
                                self.model.dt).any():
            return None
        x_prev, f_hold = self.states[self.b]
        surf = self.st.predict_surfaces(px, pv, x_prev, f_hold)
        self.exchanges += 1
        return Surfaces(self.b + 1, np.arange(self.nax), surf[:, :, :3].copy())

    def step(self):
        e = min(self.b + self.K, self.n)
        if any(k not in self.states or np.isnan(self.states[k][0]).any()
               for k in range(self.b + 1, e + 1)):
            return False
        xs = np.array([self.states[k][0] for k in range(self.b + 1, e + 1)])
        fs = np.array([self.states[k][1] for k in range(self.b + 1, e + 1)])
        self.st.step_block(xs, fs)
        self.w.append(self.st.displacement_at(self.model.deck_mid))
        self.b = e
        return True


def run(cfg, K, **kw):
    """Drive a machine for every vehicle through the run; return (machine, bridge)."""
    model = build_model(cfg)
    side = TruckSide(model, model.fleet.names, K, **kw)
    br = MiniBridge(model, K)
    now = 0.0
    out = side.register(now)
    br.take(out)
    while br.b < br.n:
        s = br.surface()
        if s is not None:
            out = side.on_surface(s, now)
            br.take(out)
        if br.step():
            continue
        assert out.again, f'stuck at step {br.b}'
        now += 1e-3
        out = side.run_ahead(now)
        br.take(out)
    return side, br


@pytest.mark.parametrize('coupling, K', [('staggered', 1), ('block', 1), ('block', 20)])
def test_one_vehicle_run_equals_simulate(coupling, K):
    # K = 1: the vehicle onto the deck (one Python round trip per step); K = 20: the crossing
    cfg = config(coupling, K, **({'solver.duration': 0.8} if K == 1 else {}))
    side, br = run(cfg, K)
    ref = simulate(cfg)
    n = br.n
    f = np.array([br.states[k][1] for k in range(n + 1)])
    x = np.array([br.states[k][0] for k in range(n + 1)])
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f, ref.contact_force, rtol=1e-9, atol=1e-6)
    w = np.array(br.w)
    # the deck midspan at the block ends
    ends = np.minimum(np.arange(len(w)) * K, n)
    np.testing.assert_allclose(w, ref.deck_mid[ends], rtol=1e-9, atol=1e-15)
    assert side.k == n and side.registered and not side.dropped
    # off the corridor (before the entry and in the free vibration) the truck ran ahead
    assert side.steps_ahead >= 300
    assert br.exchanges * K < n
    assert br.exchanges == -(-(n - side.steps_ahead) // K)


def test_running_ahead_is_batched_and_paced():
    cfg = config('block', 20)
    model = build_model(cfg)
    side = TruckSide(model, ['hl93'], 20, pace_rate=1.0)
    out = side.register(0.0)
    # paced: at wall 0 only step 0, then one block per 20 ms of wall time
    assert [b.n_states for b in out.blocks] == [1] and out.again
    out = side.run_ahead(0.0405)
    assert [b.k0 for b in out.blocks] == [1, 21] and out.again
    free = TruckSide(model, ['hl93'], 20)
    out = free.register(0.0)
    assert sum(b.n_states for b in out.blocks) - 1 == RUN_AHEAD_BATCH and out.again
    while out.again:
        out = free.run_ahead(0.0)
    # stops where the vehicle comes near the corridor: waits for the bridge's surface
    assert 300 < free.k < 480 and free._engaged.any()
    k = free.k
    assert not free.run_ahead(1.0).blocks and free.k == k


def test_two_truck_nodes_one_runs_ahead_while_the_other_is_on_the_corridor():
    """Two machines, one vehicle each, far apart: the numbers of simulate() for both."""
    K = 20
    base = config('block', K)
    v = base.vehicles[0]
    cfg = replace(base, vehicles=(replace(v, name='a', entry_time=0.0),
                                  replace(v, name='b', entry_time=2.5)))
    model = build_model(cfg)
    sides = [TruckSide(model, [name], K) for name in ('a', 'b')]
    br = MiniBridge(model, K)
    for side in sides:
        br.take(side.register(0.0), side.axle_idx)
    while br.b < br.n:
        s = br.surface()
        if s is not None:
            for side in sides:
                br.take(side.on_surface(s, 0.0), side.axle_idx)
        if not br.step():
            outs = [side.run_ahead(0.0) for side in sides]
            for side, out in zip(sides, outs):
                br.take(out, side.axle_idx)
            assert any(o.blocks for o in outs), f'stuck at step {br.b}'
    ref = simulate(cfg)
    f = np.array([br.states[k][1] for k in range(br.n + 1)])
    np.testing.assert_allclose(f, ref.contact_force, rtol=1e-9, atol=1e-6)
    # b waited at its start while a crossed; a ran ahead of the surfaces sent for b
    assert sides[0].surfaces_ignored > 0 and sides[1].surfaces_ignored > 0
    assert all(side.k == br.n and not side.rejected[OUT_OF_ORDER] for side in sides)


def surfaces_for(side, k0, rows, value=0.0):
    return Surfaces(k0, side.axle_idx.copy(), np.full((rows, len(side.axle_idx), 3), value))


def at_the_corridor(K=20):
    cfg = config('block', K, **{'vehicles.0.entry_time': 0.0, 'vehicles.0.start_gap': 0.0})
    model = build_model(cfg)
    side = TruckSide(model, ['hl93'], K)
    side.register(0.0)
    assert side.k == 0 and side._engaged.any()
    return side


def test_bad_surface_blocks_are_rejected_and_counted():
    side = at_the_corridor()
    for blk, reason in ((surfaces_for(side, 21, 20), OUT_OF_ORDER),
                        (surfaces_for(side, 1, 19), MALFORMED),
                        (surfaces_for(side, 1, 20, math.nan), NON_FINITE)):
        out = side.on_surface(blk, 0.0)
        assert not out.blocks and out.status and side.k == 0
        assert side.rejected[reason] == 1, side.rejected
        assert 'rejected' in out.notes[0][1]
    out = side.on_surface(surfaces_for(side, 1, 20), 0.0)
    assert side.k == 20 and out.blocks[0].k0 == 1 and out.blocks[0].n_states == 20
    again = side.on_surface(surfaces_for(side, 1, 20), 0.0)       # a duplicate
    assert not again.blocks and side.rejected[OUT_OF_ORDER] == 2 and side.k == 20
    assert side.reject(MALFORMED, 'layout').status and side.rejected[MALFORMED] == 2
    st = side.status().values()
    assert st['rejected/out_of_order'] == 2 and st['step'] == 20 and st['registered']


def test_dropped_by_the_bridge():
    side = at_the_corridor()
    blk = surfaces_for(side, 1, 20)
    out = side.on_surface(replace(blk, axles=blk.axles + 100, surf=blk.surf), 0.0)
    assert side.dropped and out.status and out.notes[0][0] == 'error' and not out.blocks
    assert not side.on_surface(blk, 0.0).blocks and not side.run_ahead(0.0).blocks
    assert side.status().values()['dropped'] is True
    other = at_the_corridor()
    out = other.on_bridge_status({'state': 'running', 'dropped/hl93': '0'})
    assert other.dropped and out.status and not out.done
    assert not other.on_surface(surfaces_for(other, 1, 20), 0.0).blocks


def test_end_of_run():
    side = at_the_corridor()
    assert not side.on_bridge_status({'state': 'running', 'dropped/other': '5'}).done
    assert not side.dropped
    out = side.on_bridge_status({'state': 'finished', 'step': '20'})
    assert out.done and side.done
    assert not side.on_surface(surfaces_for(side, 1, 20), 0.0).blocks
    failed = at_the_corridor()
    assert failed.on_bridge_status({'state': 'failed'}).done


def test_bad_settings():
    model = build_model(config('block', 20))
    for args in ((['nobody'], 20), (['hl93', 'hl93'], 20), (['hl93'], 0)):
        with pytest.raises(ConfigError):
            TruckSide(model, *args)


def slot_model(K, n_slots=2, max_axles=5, duration=6.0):
    base = load_config(CASE)
    solver = replace(base.solver, duration=duration, coupling='block', block_steps=K)
    return build_model(replace(base, solver=solver,
                               vehicles=slot_vehicles(n_slots, max_axles)))


def feed_vehicles(times):
    from vbi_twin.core.config import VehicleConfig
    return [VehicleConfig(preset='hl93', speed=25.0, entry_time=t, name=f'v{i}')
            for i, t in enumerate(times)]


def test_traffic_slots_enter_and_leave_at_block_boundaries():
    K = 20
    model = slot_model(K)
    slots = SlotFleet(model, SlotTable(2, 5), iter(feed_vehicles([0.013, 0.5, 3.3])),
                      block_steps=K)
    side = TruckSide(model, list(model.fleet.names), K, slots=slots)
    br = MiniBridge(model, K)
    now = 0.0
    admissions, loads = [], []
    out = side.register(now)
    while True:
        br.take(out)
        admissions += out.admissions
        loads += out.loads
        if br.b >= br.n:
            break
        s = br.surface()
        if s is not None:
            out = side.on_surface(s, now)
            continue
        if br.step():
            out = side.run_ahead(now)
            continue
        assert out.again, f'stuck at step {br.b}'
        out = side.run_ahead(now)
    # admitted at the boundary at or before the step each is due (floor(t / dt) - 1)
    assert [a.vehicle for a in admissions] == ['v0', 'v1', 'v2']
    assert [a.step for a in admissions] == [0, 480, 3280]
    assert all(a.step % K == 0 for a in admissions)
    assert [a.slot for a in admissions] == [0, 1, 0]
    c = slots.counters()
    assert c['admitted'] == 3 and c['departed'] >= 2 and c['no_slot'] == 0
    # the loads change at block boundaries; a parked slot carries none
    changes = [b for a, b in zip(loads, loads[1:]) if not np.array_equal(a.loads, b.loads)]
    assert [ld.k for ld in changes][:1] == [481]
    assert all((ld.k - 1) % K == 0 for ld in changes)
    assert all(b.k - a.k <= 100 for a, b in zip(loads, loads[1:])) and loads[-1].k == br.n
    assert loads[0].k == 1 and np.count_nonzero(loads[0].loads) == 3
    # the state row at a boundary where a vehicle takes a slot: its start, no force
    x480, f480 = br.states[480]
    assert x480[5] < 0 < x480[5] - PARK and f480[5] == 0.0
    assert np.all(br.states[479][0][5:] == PARK)
    # every step's forces: parked axles carry none; present axles their share
    f = np.array([br.states[k][1] for k in range(br.n + 1)])
    x = np.array([br.states[k][0] for k in range(br.n + 1)])
    assert np.all(f[x == PARK] == 0.0) and np.all(f[1:][x[1:] != PARK] >= 0.0)
    # v0 left its slot and slot 0 was taken again after the quarantine, at a boundary
    gone = max(k for k in range(br.n + 1) if x[k, 0] != PARK and k < 3280)
    assert gone % K == 0 and 3280 >= gone + QUARANTINE


def run_slots(model, vehicles, K):
    """Run a traffic stream on the slots through the machine; return (slot fleet, bridge)."""
    table = SlotTable(len(model.fleet.names), model.fleet.n_axles // len(model.fleet.names))
    slots = SlotFleet(model, table, iter(vehicles), block_steps=K)
    side = TruckSide(model, list(model.fleet.names), K, slots=slots)
    br = MiniBridge(model, K)
    out = side.register(0.0)
    while True:
        br.take(out)
        if br.b >= br.n:
            return slots, br
        s = br.surface()
        if s is not None:
            out = side.on_surface(s, 0.0)
        elif br.step() or out.again:
            out = side.run_ahead(0.0)
        else:
            raise AssertionError(f'stuck at step {br.b}')


def test_traffic_on_one_step_blocks_equals_the_stream():
    """K = 1: the deck response of each crossing is the in-process stream's (staggered)."""
    from vbi_twin.core.stream import TrafficStream
    vehicles = feed_vehicles([0.013, 0.3])
    model = slot_model(1, duration=1.5)
    slots, br = run_slots(model, vehicles, 1)
    assert slots.counters()['admitted'] == 2
    base = load_config(CASE)
    ref = list(TrafficStream(replace(base, solver=replace(base.solver, duration=1.5,
                                                          coupling='staggered')),
                             iter(vehicles), engine='step', t_end=1.5))
    assert ref
    w = np.array(br.w)
    for r in ref:
        k0, k1 = int(round(r.t_start / model.dt)), int(round(r.t_end / model.dt))
        assert w[k0:k1 + 1].min() == pytest.approx(r.deck_midspan_min_m, rel=1e-12)


def test_traffic_vehicle_on_blocks_equals_simulate():
    """K = 20: a vehicle of the stream gives the deck response simulate() gives for it."""
    K = 20
    v = feed_vehicles([0.5])[0]
    model = slot_model(K, duration=3.0)
    _, br = run_slots(model, [v], K)
    base = load_config(CASE)
    cfg = replace(base, vehicles=(replace(v, name='hl93'),),
                  solver=replace(base.solver, duration=3.0, coupling='block', block_steps=K))
    ref = simulate(cfg)
    ends = np.minimum(np.arange(len(br.w)) * K, br.n)
    np.testing.assert_allclose(br.w, ref.deck_mid[ends], rtol=1e-9, atol=1e-15)
    assert np.min(br.w) < -1e-4
