"""The lockstep short cut: off the corridor the road alone gives the bridge's surface exactly."""

from pathlib import Path

import numpy as np

from vbi_twin.core.engagement import corridor_extent, engaged_vehicles, MARGIN
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.stepper import BridgeStepper
from vbi_twin.io.config_files import load_config

CASE = Path(__file__).resolve().parents[1] / 'config' / 'la_son_tuy_loan.yaml'


def test_extent_is_the_corridor():
    model = build_model(load_config(CASE))
    lo, hi = corridor_extent(model.structure)
    assert lo == 0.0
    assert hi == 6.0 + 33.0 + 6.0


def test_engaged_only_near_the_corridor():
    ext = (0.0, 45.0)
    dt = 1e-3
    v = 30.0
    edge = MARGIN + 4 * v * dt
    x = np.array([-edge - 1e-6, -edge + 1e-6, 20.0, 45.0 + edge + 1e-6, np.nan])
    got = engaged_vehicles(x, np.full(5, v), np.arange(5), 5, ext, 0.0, dt)
    assert got.tolist() == [False, True, True, False, False]
    # a vehicle is engaged when any of its axles is
    got = engaged_vehicles(np.array([-50.0, -2.0, 1.0]), np.full(3, v), np.array([0, 0, 1]),
                           2, ext, 0.0, dt)
    assert got.tolist() == [False, True]


def test_road_alone_equals_the_bridge_off_the_corridor():
    cfg = load_config(CASE, ['profile.kind=iso8608', 'profile.iso_class=C'])
    model = build_model(cfg)
    state = simulate(cfg, model, snapshot_at=[900]).snapshots.state(1)
    bridge = BridgeStepper(model.structure, model.profile)   # the truck on the deck at 900
    bridge.u, bridge.v, bridge.a = state.u, state.v, state.a
    assert np.max(np.abs(bridge.u)) > 1e-4
    road = BridgeStepper(model.structure, model.profile)
    ext = corridor_extent(model.structure)
    x = np.array([-30.0, -2.0, -1.0, ext[1] + 1.0, ext[1] + 7.0])
    xd = np.full(x.shape, 27.0)
    xprev = x - xd * model.dt
    near = engaged_vehicles(x, xd, np.arange(5), 5, ext, float(model.profile.prof[4]),
                            model.dt)
    assert not near.any()
    a = bridge.surface(x, xd, xprev)
    b = road.surface(x, xd, xprev)
    assert np.array_equal(a, b)
    assert np.any(a[:, 0] != 0.0)       # the rough road itself is there
