"""
The one coupled loop (:func:`vbi_twin.core.drive.drive` under ``simulate``).

Snapshots of the coupled state do not change the run (the stepwise path gives the numbers of
the compiled loop bit for bit, for every coupling scheme), a run resumed from a snapshot is
the rest of the run, and the one warm-up loads every kernel a node or a command calls.
"""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from vbi_twin.core import jit
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.stepper import BridgeStepper

SMALL = {'deck.n_elements': 10, 'slab.n_elements': 4, 'solver.free_vibration': 0.2}
SCHEMES = [('staggered', 1), ('block', 7), ('block', 20), ('iterated', 1)]
FIELDS = ('x', 'contact_force', 'body', 'wheel', 'deck_mid', 'deck_moment', 'slab1_mid',
          'slab2_mid', 'deck_mid_static')


def _cfg(coupling, k):
    return with_overrides(VbiConfig(), {**SMALL, 'solver.coupling': coupling,
                                        'solver.block_steps': k})


@pytest.mark.parametrize('coupling,k', SCHEMES)
def test_snapshots_leave_the_run_as_it_is(coupling, k):
    cfg = _cfg(coupling, k)
    model = build_model(cfg)
    plain = simulate(cfg, model)
    kept = simulate(cfg, model, snapshot_every=1)
    assert plain.snapshots is None
    for name in FIELDS:
        assert np.array_equal(getattr(plain, name), getattr(kept, name)), name
    assert kept.iterations == plain.iterations
    s = kept.snapshots
    assert s.steps.tolist() == list(range(model.n_steps + 1))
    assert np.array_equal(s.f, plain.contact_force) and np.array_equal(s.z[:, :, 0], plain.body)
    if coupling == 'iterated':    # the surface at the converged state
        assert np.allclose(s.surf[1:, :, 0], plain.wheel[1:], rtol=0,
                           atol=1e-6 * np.max(np.abs(plain.wheel)))
    else:                          # the surface the vehicles took the step on
        assert np.array_equal(s.surf[1:, :, 0], plain.wheel[1:])
    # the kept displacement is the state the recorded midspan comes from
    br = BridgeStepper(model.structure, model.profile)
    for i in (0, len(s.steps) // 3, len(s.steps) - 1):
        br.u = s.u[i]
        assert abs(br.displacement_at(model.deck_mid) - plain.deck_mid[i]) <= 1e-15
    assert np.max(np.abs(s.v)) > 1e-3 and np.max(np.abs(s.z[:, :, 1])) > 1e-3


@pytest.mark.parametrize('coupling,k,at', [('staggered', 1, 137), ('block', 7, 140),
                                           ('iterated', 1, 137)])
def test_a_run_resumed_from_a_snapshot_is_the_rest_of_the_run(coupling, k, at):
    cfg = _cfg(coupling, k)
    model = build_model(cfg)
    whole = simulate(cfg, model, snapshot_at=[at])
    s = whole.snapshots
    assert s.steps.tolist() == [0, at, model.n_steps]
    rest = simulate(cfg, model, initial=s.state(1))
    assert rest.t[0] == whole.t[at] and len(rest.t) == len(whole.t) - at
    for name in FIELDS:
        assert np.array_equal(getattr(rest, name), getattr(whole, name)[at:]), name


def test_snapshot_interval_and_bad_requests():
    cfg = _cfg('staggered', 1)
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=50)
    n = model.n_steps
    steps = res.snapshots.steps.tolist()
    assert steps == sorted(set(range(0, n + 1, 50)) | {n})
    assert res.snapshots.steps[res.snapshots.rows(100)].tolist() == sorted(
        set(range(0, n + 1, 100)) | {n})
    with pytest.raises(ValueError, match='no snapshot of step 30'):
        res.snapshots.rows(30)
    late = dataclasses.replace(res.snapshots.state(1), step=n + 1)
    with pytest.raises(ValueError, match='outside the run'):
        simulate(cfg, model, initial=late)


WARM = '''
import json
import numpy as np
from vbi_twin.core import drive, kernels
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate, warm_up
from vbi_twin.core.stepper import BridgeStepper, FleetStepper


def signatures():
    return {n: len(f.signatures) for m in (kernels, drive) for n, f in vars(m).items()
            if hasattr(f, 'signatures')}


cfg = with_overrides(VbiConfig(), {'deck.n_elements': 10, 'slab.n_elements': 4,
                                   'solver.free_vibration': 0.0})
model = build_model(cfg)
warm_up(model)
before = signatures()
br = BridgeStepper(model.structure, model.profile)
fl = FleetStepper(model.fleet, model.structure.nm, model.profile)
x0, _ = fl.kinematics(0.0)
kin = [fl.kinematics(k * model.dt) for k in (1, 2, 3)]
xs, xds = np.array([a for a, _ in kin]), np.array([b for _, b in kin])
f = fl.step(br.surface(xs[0], xds[0], x0))
br.step(xs[0], f)
fs = fl.step_block(br.predict_surfaces(xs, xds, x0, f))
br.step_block(xs, fs)
br.shape('deck')
for coupling in ('staggered', 'block', 'iterated'):
    c = with_overrides(cfg, {'solver.coupling': coupling, 'solver.duration': 0.05})
    simulate(c, build_model(c))
    simulate(c, build_model(c), snapshot_every=1)
after = signatures()
print(json.dumps(sorted(n for n in after if after[n] != before[n])))
'''


@pytest.mark.skipif(not jit.ENABLED, reason='numba is off: nothing is compiled')
def test_the_warm_up_loads_every_kernel_a_run_or_a_node_calls():
    """In a fresh interpreter nothing is compiled or loaded after :func:`warm_up`."""
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, '-c', WARM], capture_output=True, text=True,
                          env=env, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.splitlines()[-1]) == []


@pytest.mark.parametrize('coupling,k', [('staggered', 1), ('block', 7)])
def test_a_run_taken_in_pieces_is_the_run(coupling, k):
    """``drive(..., steps=)`` goes on from its final state (the traffic stream's use)."""
    from vbi_twin.core.drive import drive, initial_state
    cfg = _cfg(coupling, k)
    model = build_model(cfg)
    probes = np.array([(model.deck_mid, 1, 0)])
    whole = drive(model, cfg.solver, initial_state(model), probes)
    state, rows = initial_state(model), [whole.rec[:1]]
    for steps in (140, 7, 350, model.n_steps - 497):
        part = drive(model, cfg.solver, state, probes, steps=steps)
        assert part.final.step == state.step + steps
        rows.append(part.rec[1:])
        state = part.final
    assert np.array_equal(np.concatenate(rows), whole.rec)
    assert np.array_equal(state.u, whole.final.u) and np.array_equal(state.z, whole.final.z)
    with pytest.raises(ValueError, match='leave the run'):
        drive(model, cfg.solver, state, probes, steps=1)


@pytest.mark.parametrize('coupling,k', [('staggered', 1), ('block', 7), ('iterated', 1)])
def test_a_non_finite_state_stops_the_stepwise_run_where_the_compiled_one_stops(coupling, k):
    from vbi_twin.core.drive import drive, initial_state
    from vbi_twin.core.errors import DivergenceError
    cfg = _cfg(coupling, k)
    model = build_model(cfg)
    veh = model.fleet.veh.copy()
    veh[1, 2] = 1e60                  # a stiff suspension spring: the explicit exchange blows up
    bad = dataclasses.replace(model, fleet=dataclasses.replace(model.fleet, veh=veh))
    probes = np.array([(model.deck_mid, 1, 0)])
    fast = drive(bad, cfg.solver, initial_state(bad), probes)
    kept = drive(bad, cfg.solver, initial_state(bad), probes, snapshot_every=1)
    assert 0 < fast.done == kept.done < model.n_steps
    with pytest.raises(DivergenceError, match=f'non-finite at step {fast.done} '):
        simulate(cfg, bad, snapshot_every=1)
