"""
The bridge's side of the coupling protocol in memory: no ROS, a wall clock passed by hand.

Truck nodes are stood in for by :class:`Truck` (the sprung masses of some vehicles of the
fleet, stepped with the core's FleetStepper on the surfaces the bridge sends, or on the road
alone when none of its vehicles is on the corridor), so that a run of the machine can be
compared with ``simulate()`` of the same configuration; the faults are made by hand.
"""

from pathlib import Path

import numpy as np
import pytest

from vbi_twin.core.model import build_model
from vbi_twin.core.responses import midspan_operators
from vbi_twin.core.simulate import simulate
from vbi_twin.core.stepper import BridgeStepper, FleetStepper
from vbi_twin.core.vehicles import Fleet
from vbi_twin.io.config_files import load_config
from vbi_twin.protocol import bridge_side as bs
from vbi_twin.protocol.bridge_drops import REPAIR_S
from vbi_twin.protocol.blocks import axle_block, AxleIndex, Rejected

ROOT = Path(__file__).resolve().parents[1]
YANG = str(ROOT / 'config' / 'yang2004.yaml')
SHORT = 'solver.free_vibration=0.2'
TWO = """
/**:
  ros__parameters:
    vehicles:
      names: [first, second]
      first: {preset: sprung_mass, speed: 10.0, start_gap: 0.0,
              axles: {offset: [0.0], body_mass: [1200.0], wheel_mass: [0.0],
                      stiffness: [500000.0], damping: [0.0]}}
      second: {preset: sprung_mass, speed: 12.5, start_gap: 0.0, entry_time: 0.5,
               axles: {offset: [0.0], body_mass: [2400.0], wheel_mass: [0.0],
                       stiffness: [800000.0], damping: [0.0]}}
"""
REL = 1e-9
#: Speeds (m/s) that make the crossings of 1 or 2 trucks short, as ``config`` keys.
FAST = {1: {'vehicles.sprung_mass.speed': 40.0},
        2: {'vehicles.first.speed': 40.0, 'vehicles.second.speed': 50.0}}


def config(tmp_path, trucks, K, free_vibration=0.2, **more):
    """
    Return the Yang et al. 2004 beam with 1 or 2 sprung masses, blocks of K steps.

    ``more`` are further ``--set`` keys and values.
    """
    paths = [YANG]
    if trucks == 2:
        (tmp_path / 'two.yaml').write_text(TWO)
        paths.append(str(tmp_path / 'two.yaml'))
    sets = [f'solver.free_vibration={free_vibration}'] + [f'{k}={v}' for k, v in more.items()]
    if K == 1:
        sets.append('solver.coupling=staggered')
    else:
        sets += ['solver.coupling=block', f'solver.block_steps={K}']
    return load_config(paths, sets)


class Truck:
    """A truck node in memory: the truck side of the exchange for ``vehicles`` of the fleet."""

    def __init__(self, model, vehicles, K, index):
        fleet = model.fleet
        mask = np.isin(fleet.vehicle, vehicles)
        self.axles = np.flatnonzero(mask)
        self.sub = Fleet(fleet.veh[mask], fleet.kin[mask], fleet.vehicle[mask], fleet.names)
        self.stepper = FleetStepper(self.sub, model.structure.nm, model.profile)
        self.road = BridgeStepper(model.structure, model.profile)
        self.local = np.unique(self.sub.vehicle, return_inverse=True)[1]
        self.n, self.K, self.dt, self.index = model.n_steps, K, model.dt, index
        self.proto = None
        self.k = 0
        self.groups = {}

    registered = False

    def register(self):
        self.registered = True
        x, xd = self.stepper.kinematics(0.0)
        self.x_prev = x
        return self._send(0, x[None], xd[None], self.sub.static_loads[None])

    def _send(self, k0, xs, xds, fs):
        e = k0 + xs.shape[0] - 1
        nxt = min(e + self.K, self.n) - e
        n = len(self.axles)
        px, pv = np.empty((nxt, n)), np.empty((nxt, n))
        for j in range(nxt):
            px[j], pv[j] = self.stepper.kinematics((e + 1 + j) * self.dt)
        self.plan = (e + 1, px, pv)
        rows = np.stack([np.concatenate([xs, self.plan[1]]), np.concatenate([xds, self.plan[2]]),
                         np.concatenate([fs, np.full((nxt, len(self.axles)), np.nan)])], axis=2)
        return message(k0, xs.shape[0], self.axles, rows, self.index, self.groups)

    def engaged(self):
        _, x, xd = self.plan
        if not len(x):
            return False
        from vbi_twin.core.engagement import engaged_vehicles
        return bool(engaged_vehicles(x.ravel(), xd.ravel(), np.tile(self.local, x.shape[0]),
                                     int(self.local.max()) + 1, self.proto.extent,
                                     self.proto.patch, self.dt).any())

    def take(self, surf=None):
        """Step through the next block on ``surf`` (K, n, >= 3) or the road; the answer."""
        k0, xs, xds = self.plan
        s4 = np.zeros((xs.shape[0], len(self.axles), 4))
        if surf is None:
            for j in range(xs.shape[0]):
                s4[j] = self.road.surface(xs[j], xds[j], xs[j - 1] if j else self.x_prev)
        else:
            s4[:, :, :3] = surf[:, :, :3]
        self.x_prev = xs[-1]
        fs = self.stepper.step_block(s4)
        self.k = k0 + xs.shape[0] - 1
        return self._send(k0, xs, xds, fs)


def message(k0, ks, axles, rows, index, groups=None):
    """Check an axle block as the bridge's decoder does (a :class:`Rejected` if bad)."""
    return axle_block(np.array([k0, ks]), np.asarray(axles), np.asarray(rows, dtype=float),
                      index, groups=groups)


class Run:
    """The machine and its trucks, driven step by step; the wall clock advanced by hand."""

    def __init__(self, model, groups, K, limits=bs.Limits(), now=0.0):
        self.model = model
        self.proto = bs.BridgeProtocol.for_model(model, K, limits, now)
        self.index = AxleIndex(model.fleet)
        self.trucks = [Truck(model, g, K, self.index) for g in groups]
        for t in self.trucks:
            t.proto = self.proto
        self.now = now
        self.actions = []
        self.silent = set()        # trucks that answer nothing
        self.delivered = 0         # actions looked at by spin()

    def feed(self, blk):
        got = self.proto.on_axles(blk, self.now) if not isinstance(blk, Rejected) \
            else self.proto.on_rejected(blk)
        self.actions += got
        return got

    def register(self, trucks=None):
        for i in (range(len(self.trucks)) if trucks is None else trucks):
            self.feed(self.trucks[i].register())

    def spin(self, max_rounds=10 ** 6, until=None):
        """Deliver surfaces and let the trucks run ahead until nothing moves (or ``until``)."""
        for _ in range(max_rounds):
            moved = False
            new, self.delivered = self.actions[self.delivered:], len(self.actions)
            for act in new:
                if isinstance(act, bs.SendSurface):
                    for i, t in enumerate(self.trucks):
                        if i not in self.silent and t.k + 1 == act.k0:
                            pos = [int(np.flatnonzero(act.axles == a)[0]) for a in t.axles]
                            self.feed(t.take(act.surf[:, pos]))
                            moved = True
            for i, t in enumerate(self.trucks):
                if i not in self.silent and t.registered and t.k < t.n and not t.engaged():
                    self.feed(t.take())
                    moved = True
            if until is not None and until(self):
                return
            if not moved and len(self.actions) == self.delivered:
                return

    def outputs(self):
        return [a for a in self.actions if isinstance(a, bs.Outputs)]

    def of(self, kind):
        return [a for a in self.actions if isinstance(a, kind)]

    def tick(self, dt, polls=1):
        """Advance the wall clock by ``dt`` in ``polls`` polls."""
        for _ in range(polls):
            self.now += dt / polls
            self.actions += self.proto.poll(self.now)
            self.spin()


def histories(run):
    """Deck midspan w and axle forces per step, from the machine's outputs."""
    ops = midspan_operators(run.model)
    deck = list(ops.names).index('deck')
    outs = run.outputs()
    assert [o.k0 for o in outs] == sorted(o.k0 for o in outs)
    us = np.concatenate([o.us for o in outs])
    fs = np.concatenate([o.fs for o in outs])
    xs = np.concatenate([o.xs for o in outs])
    return us @ ops.w[deck], xs, fs


# --- a normal run matches the in-process solver ---------------------------------------------
@pytest.mark.parametrize('trucks, groups, K', [
    (1, [[0]], 1), (1, [[0]], 20), (2, [[0, 1]], 20), (2, [[0], [1]], 20), (2, [[0], [1]], 1)])
def test_a_run_equals_simulate(tmp_path, trucks, groups, K):
    """
    A run of 1 or 2 trucks (on one node or two) equals ``simulate()`` to round-off.

    ``K = 1`` against the staggered scheme (``vbi-twin crossing --set
    solver.coupling=staggered``), ``K = 20`` against the block coupling of 20 steps.
    """
    # with K = 1 every step is an exchange of the machines: faster trucks, a shorter run
    cfg = config(tmp_path, trucks, K, **(FAST[trucks] if K == 1 else {}))
    assert cfg.solver.coupling == ('staggered' if K == 1 else 'block')
    model = build_model(cfg)
    ref = simulate(cfg, model)
    run = Run(model, groups, K)
    run.register()
    run.spin()
    assert run.proto.state == bs.FINISHED
    assert [a.state for a in run.of(bs.StateChanged)] == ['running', 'finished']
    w, xs, fs = histories(run)
    assert w.shape == ref.deck_mid.shape
    scale = np.max(np.abs(ref.deck_mid))
    assert np.max(np.abs(w - ref.deck_mid)) <= REL * scale
    assert np.max(np.abs(fs[1:] - ref.contact_force[1:])) <= REL * np.max(np.abs(fs))
    np.testing.assert_array_equal(xs, ref.x)
    impact = np.max(np.abs(w)) / np.max(np.abs(ref.deck_mid_static))
    summary = ref.summary()
    assert impact == pytest.approx(summary['impact_factor'], rel=REL)
    assert np.min(w) == pytest.approx(summary['deck_midspan_min_m'], rel=REL)
    assert np.max(fs) == pytest.approx(summary['contact_force_max_N'], rel=REL)
    # the engagement short cut: an exchange only for the blocks with a vehicle near the
    # corridor; the free vibration after the last has left needs none
    sends = run.of(bs.SendSurface)
    assert run.proto.steps_exchanged == sum(s.surf.shape[0] for s in sends) < model.n_steps
    assert all(s.surf.shape[0] == K for s in sends[:-1])
    assert len(run.proto.round_trips_ms()) == len(sends)
    assert not any(run.proto.rejected.values()) and not run.proto.dropped


# --- registration -----------------------------------------------------------------------------
def test_the_run_starts_when_every_truck_registered_and_the_readers_are_there(tmp_path):
    model = build_model(config(tmp_path, 2, 20))
    run = Run(model, [[0], [1]], 20)
    run.proto.readers_ready = False
    run.register([0])
    assert run.proto.state == bs.REGISTERING
    run.register([1])
    assert run.proto.state == bs.REGISTERING        # waits for the readers ...
    run.tick(1.0)
    assert run.proto.state == bs.REGISTERING
    run.tick(60.0)                                   # ... up to start_timeout
    assert run.proto.state in (bs.RUNNING, bs.FINISHED)
    assert [r.vehicles for r in run.of(bs.Registered)] == [('first',), ('second',)]


def test_a_truck_not_registered_in_start_timeout_is_dropped(tmp_path):
    model = build_model(config(tmp_path, 2, 20))
    run = Run(model, [[0], [1]], 20, bs.Limits(start_timeout=5.0))
    run.register([0])
    run.silent.add(1)
    run.tick(4.0)
    assert run.proto.state == bs.REGISTERING and not run.of(bs.Dropped)
    run.tick(2.0)
    (drop,) = run.of(bs.Dropped)
    assert drop.vehicle == 'second' and drop.last_step == -1
    assert 'not registered within start_timeout = 5 s' in drop.reason
    assert run.proto.state == bs.FINISHED
    assert run.proto.status()['dropped/second'] == -1
    # the axles of the dropped truck are NaN in the outputs, the other's are there
    _, xs, fs = histories(run)
    assert np.isnan(xs[:, 1]).all() and np.isfinite(xs[:, 0]).all()


def test_no_truck_registered_in_start_timeout_fails_the_run(tmp_path):
    model = build_model(config(tmp_path, 1, 20))
    run = Run(model, [[0]], 20, bs.Limits(start_timeout=5.0))
    run.tick(6.0)
    (change,) = run.of(bs.StateChanged)
    assert change.state == bs.FAILED == run.proto.state
    assert change.reason == 'no truck registered within start_timeout = 5 s'


# --- drops --------------------------------------------------------------------------------------
def silent_second(tmp_path, limits, blocks=10):
    """Run two truck nodes, the second one silent after ``blocks`` blocks."""
    model = build_model(config(tmp_path, 2, 20, free_vibration=0.1))
    run = Run(model, [[0], [1]], 20, limits)
    run.register()
    run.spin(until=lambda r: r.trucks[1].k >= 20 * blocks)
    run.silent.add(1)
    run.spin()
    assert run.proto.state == bs.RUNNING
    return run


def test_a_silent_truck_is_dropped_after_truck_timeout_and_the_run_goes_on(tmp_path):
    run = silent_second(tmp_path, bs.Limits(truck_timeout=1.0))
    stuck = run.proto.b
    run.tick(0.9, polls=3)
    assert not run.of(bs.Dropped)
    run.tick(0.3, polls=3)
    (drop,) = run.of(bs.Dropped)
    assert drop.vehicle == 'second' and drop.step == stuck
    assert drop.last_step == stuck and 'within truck_timeout = 1 s' in drop.reason
    assert run.proto.state == bs.FINISHED and run.proto.b == run.proto.n_steps
    assert run.proto.drops() == [{'truck': 'second', 'last_step': stuck,
                                  'reason': drop.reason}]
    # a late message of the dropped truck is rejected
    run.silent.clear()
    blk = run.trucks[1].take(None)
    (rej,) = run.feed(blk)
    assert rej.reason == 'dropped_truck'


def test_a_silent_truck_reported_alive_is_waited_for_up_to_truck_wait_limit(tmp_path):
    run = silent_second(tmp_path, bs.Limits(truck_timeout=1.0, truck_wait_limit=5.0))
    stuck = run.proto.b
    for _ in range(8):                  # 4 s of reports at 2 Hz: no drop
        run.proto.on_liveness(['second'], stuck, run.now)
        run.tick(0.5)
    assert not run.of(bs.Dropped) and run.proto.b == stuck
    assert len(run.of(bs.Waiting)) == 1 and run.proto.waits == 1
    for _ in range(4):
        run.proto.on_liveness(['second'], stuck, run.now)
        run.tick(0.5)
    (drop,) = run.of(bs.Dropped)
    assert 'within truck_wait_limit = 5 s (the truck node is alive)' in drop.reason


def test_a_truck_that_reported_the_missing_block_sent_is_waited_for_the_repair(tmp_path):
    run = silent_second(tmp_path, bs.Limits(truck_timeout=1.0))
    proto = run.proto
    sent = proto.b + (proto.K if proto.planned else 0)
    proto.on_liveness(['second'], sent, run.now)       # then silence: no report, no sample
    run.tick(REPAIR_S - 1.0, polls=20)
    assert not run.of(bs.Dropped)
    run.tick(2.0, polls=4)
    assert len(run.of(bs.Dropped)) == 1


def test_a_bridge_held_back_by_a_reader_drops_nobody(tmp_path):
    run = silent_second(tmp_path, bs.Limits(truck_timeout=1.0))
    for _ in range(6):
        run.proto.held_back(run.now)
        run.tick(0.5)
    assert not run.of(bs.Dropped)


def test_every_truck_dropped_fails_the_run(tmp_path):
    model = build_model(config(tmp_path, 1, 20))
    run = Run(model, [[0]], 20, bs.Limits(truck_timeout=1.0))
    run.register()
    run.spin(until=lambda r: r.trucks[0].k >= 100)
    run.silent.add(0)
    run.spin()
    run.tick(1.5, polls=3)
    assert [a.state for a in run.of(bs.StateChanged)] == ['running', 'failed']
    assert run.proto.state == bs.FAILED
    assert run.proto.failure.startswith('every truck was dropped by step')
    assert run.proto.status()['state'] == 'failed'


# --- rejections ---------------------------------------------------------------------------------
def test_bad_messages_are_rejected_by_reason_and_the_run_goes_on(tmp_path):
    cfg = config(tmp_path, 1, 20)
    model = build_model(cfg)
    ref = simulate(cfg, model)
    run = Run(model, [[0]], 20)
    idx = run.index
    run.register()
    run.spin(until=lambda r: r.trucks[0].k >= 200)
    truck = run.trucks[0]
    k = truck.k
    good = np.array([[[1.0, 10.0, 1e4]]])
    bad = {
        'non_finite': lambda: message(k + 1, 1, [0], np.array([[[np.nan, 10.0, 1e4]]]), idx),
        'negative_load': lambda: message(0, 1, [0], np.array([[[0.0, 0.0, -11772.0]]]), idx),
        'unknown_truck': lambda: message(k + 1, 1, [7], good, idx),
        'malformed': lambda: message(k + 1, 3, [0], good, idx),
    }
    for reason, make in bad.items():
        with pytest.raises(Rejected) as err:
            make()
        assert err.value.reason == reason
        run.feed(err.value)
    # out of order: a block ahead of its turn; a duplicate of the last one
    (ahead,) = run.feed(message(k + 21, 1, [0], good, idx))
    assert ahead.reason == 'out_of_order' and 'expected step' in ahead.detail
    (dup,) = run.feed(message(0, 1, [0], np.array([[[0.0, 0.0, 11772.0]]]), idx))
    assert dup.reason == 'out_of_order' and 'duplicate' in dup.detail
    assert dup.total == 6
    counts = run.proto.rejected
    assert counts == {'non_finite': 1, 'negative_load': 1, 'unknown_truck': 1,
                      'out_of_order': 2, 'malformed': 1, 'dropped_truck': 0}
    assert run.proto.status()['rejected/out_of_order'] == 2
    run.spin()
    assert run.proto.state == bs.FINISHED and not run.proto.dropped
    w, _, _ = histories(run)
    assert np.max(np.abs(w - ref.deck_mid)) <= REL * np.max(np.abs(ref.deck_mid))


def test_states_of_an_engaged_block_before_its_surface_are_out_of_order(tmp_path):
    model = build_model(config(tmp_path, 1, 20))
    run = Run(model, [[0]], 20)
    run.proto.readers_ready = False            # registered, not started: no surface yet
    run.feed(run.trucks[0].register())
    assert not run.of(bs.SendSurface)
    (rej,) = run.feed(run.trucks[0].take())    # the truck starts on the beam
    assert rej.reason == 'out_of_order' and 'before its surface' in rej.detail


def test_a_parked_slot_axle_may_register_with_no_load():
    from vbi_twin.core.config import VbiConfig
    from vbi_twin.core.slots import slot_vehicles
    index = AxleIndex(build_model(VbiConfig(vehicles=slot_vehicles(1, 2))).fleet)
    blk = message(0, 1, [0, 1], np.array([[[-1e4, 0.0, 0.0], [-1e4, 0.0, 0.0]]]), index)
    assert blk.f[0].tolist() == [0.0, 0.0]
    with pytest.raises(Rejected, match='negative_load'):
        message(0, 1, [0, 1], np.array([[[-1e4, 0.0, -1.0], [-1e4, 0.0, 0.0]]]), index)


# --- realtime pacing --------------------------------------------------------------------------
def test_realtime_takes_each_block_when_it_is_due(tmp_path):
    model = build_model(config(tmp_path, 1, 20))
    run = Run(model, [[0]], 20, bs.Limits(rate=0.5))
    run.register()
    run.spin()
    proto = run.proto
    assert proto.state == bs.RUNNING and proto.b == 0
    due = proto.due()
    assert due == pytest.approx(20 * model.dt / 0.5)
    run.now = due - 1e-6
    run.actions += proto.poll(run.now)
    assert proto.b == 0
    run.now = due + 1e-4
    run.actions += proto.poll(run.now)
    assert proto.b == 20
    assert proto.lags_ms()[1:] == pytest.approx(
        1e3 * (run.now - np.arange(1, 21) * model.dt / 0.5))
    assert proto.lags_ms(exchange_ends=True) == pytest.approx([0.1], abs=1e-6)


def test_the_protocol_needs_no_ros():
    """The protocol package imports neither rclpy, nor message types, nor the nodes."""
    import ast
    ros = ('rclpy', 'std_msgs', 'sensor_msgs', 'diagnostic_msgs', 'builtin_interfaces',
           'vbi_twin.nodes')
    for path in (ROOT / 'vbi_twin' / 'protocol').glob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.startswith(ros) for n in names), (path.name, names)
