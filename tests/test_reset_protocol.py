"""
Runs of the live twin in memory (no ROS): a reset gives a second identical run.

The bridge's machine and a truck node's machine (:class:`TruckSide`) are coupled here by hand
as the nodes couple them over DDS; the bridge status values between them are those the bridge
node publishes (:func:`vbi_twin.protocol.run_reset.run_values`).  The old run's messages that
arrive in the new one are dropped and counted; the loaded configuration's checks refuse what
the running nodes cannot follow.
"""

import numpy as np
import pytest

from test_protocol_bridge import config, FAST
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.protocol import bridge_side as bs
from vbi_twin.protocol import run_reset as rr
from vbi_twin.protocol.blocks import axle_block, AxleIndex
from vbi_twin.protocol.truck_side import TruckSide


class Twin:
    """The bridge's machine and one truck machine for every vehicle, coupled in memory."""

    def __init__(self, model, K, run=1, side=None):
        self.model, self.K = model, K
        self.proto = bs.BridgeProtocol.for_model(model, K, bs.Limits(), 0.0)
        self.proto.run = run
        self.index = AxleIndex(model.fleet)
        self.side = side if side is not None else TruckSide(model, model.fleet.names, K)
        self.outputs, self.surfaces, self.sent = [], [], []

    def block(self, b):
        rows = np.stack([b.x, b.xdot, b.f], axis=2)
        return axle_block(np.array([b.k0, b.n_states]), self.side.axle_idx, rows, self.index)

    def feed(self, out):
        for b in out.blocks:
            self.sent.append(b)
            for act in self.proto.on_axles(self.block(b), 0.0):
                if isinstance(act, bs.SendSurface):
                    self.surfaces.append(act)
                elif isinstance(act, bs.Outputs):
                    self.outputs.append(act)

    def run(self):
        self.feed(self.side.register(0.0))
        while self.proto.state == bs.RUNNING:
            if self.surfaces:
                s = self.surfaces.pop(0)
                self.feed(self.side.on_surface(_Surf(s.k0, s.axles, s.surf[:, :, :3]), 0.0))
            else:
                out = self.side.run_ahead(0.0)
                assert out.blocks, f'stuck at step {self.proto.b}'
                self.feed(out)
        assert self.proto.state == bs.FINISHED
        return self

    def status(self, hold):
        values = {**self.proto.status(), **rr.run_values(self.proto.run, hold, '', '')}
        return {k: str(v) for k, v in values.items()}

    def histories(self):
        us = np.concatenate([o.us for o in self.outputs])
        fs = np.concatenate([o.fs for o in self.outputs])
        return us, fs


class _Surf:
    def __init__(self, k0, axles, surf):
        self.k0, self.axles, self.surf = k0, axles, surf


@pytest.mark.parametrize('K', [1, 20])
def test_a_reset_gives_a_second_identical_run(tmp_path, K):
    # a fast crossing (0.7 s): with K = 1 each of its steps is an exchange of the machines
    cfg = config(tmp_path, 1, K, free_vibration=0.05, **FAST[1])
    model = build_model(cfg)
    first = Twin(model, K).run()
    side = first.side
    # the bridge holds at the end of run 1: the truck machine waits instead of exiting
    out = side.on_bridge_status(first.status(hold=True))
    assert not out.done and not side.done and not out.restart
    # the bridge node's reset: a new machine of run 2; the old run's last block comes late
    second = Twin(model, K, run=2, side=side)
    second.feed(type(out)(blocks=(first.sent[-1],)))
    assert second.proto.stale == 1 and second.proto.state == bs.REGISTERING
    assert second.proto.status()['stale_run'] == 1
    # the truck follows the new run id: its vehicles restart from their initial state
    out = side.on_bridge_status(second.status(hold=False))
    assert out.restart and 'run 2' in out.notes[0][1]
    second.side = side.restarted(model)
    assert second.side.runs.run == 2 and second.side.k == -1
    # a surface of run 1 that arrives after the restart is dropped, counted
    late = _Surf(1, side.axle_idx, np.zeros((K, len(side.axle_idx), 3)))
    assert not second.side.on_surface(late, 0.0).blocks and second.side.stale == 1
    # a status of run 1 seen after run 2's: ignored (counted), no second restart
    assert not second.side.on_bridge_status(first.status(hold=True)).restart
    assert second.side.runs.stale == 1
    second.run()
    u1, f1 = first.histories()
    u2, f2 = second.histories()
    assert u1.shape == u2.shape and np.array_equal(u1, u2) and np.array_equal(f1, f2)
    assert second.side.status().values()['run'] == 2
    # and both are the in-process run
    ref = simulate(cfg, model)
    np.testing.assert_allclose(f2[1:], ref.contact_force[1:], rtol=1e-9, atol=1e-6)
    # the last run (the bridge does not hold): the truck machine is done
    assert second.side.on_bridge_status(second.status(hold=False)).done


def test_run_follower_and_run_values():
    f = rr.RunFollower()
    assert f.see({}) == rr.SAME and f.run == 1           # a bridge without run ids: run 1
    assert f.see({'run': '3'}) == rr.NEW and f.run == 3
    assert f.see({'run': '3'}) == rr.SAME
    assert f.see({'run': '2'}) == rr.STALE and f.stale == 1
    assert f.see({'run': 'x'}) == rr.STALE and f.malformed == 1
    assert f.see({'run': '0'}) == rr.STALE and f.malformed == 2 and f.run == 3
    v = rr.run_values(2, True, 'b.yaml', 'abc')
    assert v == {'run': 2, 'hold': 'true', 'config': 'b.yaml', 'config_digest': 'abc'}
    assert rr.held({'hold': 'true'}) and not rr.held({}) and not rr.held({'hold': 'false'})


def test_steps_gate_fences_the_old_run_off():
    g = rr.StepsGate()
    assert g.admit(0, 'a0', progressed=False)            # run 1's step 0
    assert g.admit(20, 'a20', progressed=False)
    # run 1 over (held): a block of step 0 is the next run's, before its run id
    assert not g.admit(0, 'b0', progressed=True) and not g.admit(20, 'b20', progressed=True)
    assert g.new_run() == [(0, 'b0'), (20, 'b20')] and not g.fenced
    assert g.admit(40, 'b40', progressed=False)
    # a new run id before any block of it: the old run's late blocks are stale until step 0
    assert g.new_run() == [] and g.fenced
    assert not g.admit(60, 'b60', progressed=False) and g.stale == 1
    assert g.admit(0, 'c0', progressed=False) and g.admit(20, 'c20', progressed=False)
    # a duplicate of step 0 at the end of a run with no new run id: counted at the end
    assert not g.admit(0, 'dup', progressed=True)
    assert g.drop_pending() == 1 and g.stale == 2 and g.pending == []


def test_the_configuration_of_a_run(tmp_path):
    base = config(tmp_path, 1, 20)
    faster = tmp_path / 'faster.yaml'
    faster.write_text('/**:\n  ros__parameters:\n    deck: {modulus: 3.0e10}\n')
    cfg = rr.config_for_run(base, str(faster))
    assert cfg.deck.modulus == 3.0e10 and cfg.solver == base.solver
    assert cfg.vehicles == base.vehicles
    assert rr.config_for_run(base, '') is base
    assert rr.config_digest(cfg) != rr.config_digest(base)
    assert rr.config_digest(rr.config_for_run(base, str(faster))) == rr.config_digest(cfg)
    rr.check_compatible(build_model(base), build_model(cfg))
    # another vehicle: the truck nodes cannot follow
    two = config(tmp_path, 2, 20)
    with pytest.raises(ConfigError, match='the vehicles of the running twin'):
        rr.check_compatible(build_model(base), build_model(two))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    deck: {modulus: -1.0}\n')
    with pytest.raises(ConfigError, match='deck.modulus'):
        rr.config_for_run(base, str(bad))
    with pytest.raises(ConfigError):
        rr.config_for_run(base, str(tmp_path / 'missing.yaml'))
    # what a truck node or the monitor takes from the bridge's status
    got, model = rr.run_model(base, {rr.CONFIG: str(faster), rr.DIGEST: rr.config_digest(cfg)})
    assert got == cfg and model.config == cfg
    with pytest.raises(ConfigError, match='digest differs'):
        rr.run_model(base, {rr.CONFIG: str(faster), rr.DIGEST: rr.config_digest(base)})


def test_a_reset_on_the_last_run_is_refused():
    assert rr.reset_refusal(1, 2, 'finished') == ''
    assert rr.reset_refusal(5, 0, 'running') == ''
    text = rr.reset_refusal(2, 2, 'running')
    assert 'last of the runs = 2' in text


@pytest.mark.parametrize('argv', [['--runs', '0'], ['--runs', '-1'], ['--serve', '--runs', '-2']])
def test_launch_refuses_a_bad_number_of_runs(argv):
    from helpers import run_cli
    code, out, err = run_cli('launch', *argv)
    assert code == 2 and '--runs' in err and 'with --serve' in err, err
    assert 'started' not in err


def test_the_nodes_exchange_blocks_of_k_steps_and_refuse_the_iterated_scheme():
    from types import SimpleNamespace as NS
    assert rr.exchange_steps(NS(coupling='block', block_steps=20)) == 20
    assert rr.exchange_steps(NS(coupling='staggered', block_steps=20)) == 1
    with pytest.raises(ConfigError, match='solver.coupling'):
        rr.exchange_steps(NS(coupling='iterated', block_steps=20))
