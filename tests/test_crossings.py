"""
The crossing evaluator (:mod:`vbi_twin.core.crossings`): rows, extremes, the two window sources.

References: closed forms on hand-made responses, and a two-vehicle
:func:`~vbi_twin.core.simulate.simulate` run whose crossing windows are found here from the
axle positions.
"""

import dataclasses
import math

import numpy as np
import pytest

from vbi_twin.core.config import VbiConfig, VehicleConfig
from vbi_twin.core.crossings import CROSSING_COLUMNS, CrossingTracker, Extremes
from vbi_twin.core.crossings_observed import ObservedCrossings, OpenCrossing
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.core.stream import deck_times

#: The documented fields of a /vbi/crossings message (docs/traffic.md).
CROSSING_JSON = ('index', 'start_s', 'end_s', 'impact_factor', 'impact_factor_moment',
                 'deck_midspan_min_m', 'deck_midspan_static_min_m', 'contact_force_min_N',
                 'vehicles', 'complete', 'exceeds_limit', 'incomplete_reason', 'applied_end_s')


def test_extremes_and_rows_of_a_hand_made_event():
    e = Extremes()
    t = np.array([0.0, 0.1, 0.2, 0.3])
    w = np.array([-1.0, -3.0, -2.0, 0.5])
    ws = np.array([-1.0, -2.0, -2.0, 0.0])
    m = np.array([1.0, 5.0, 4.0, -1.0])
    ms = np.array([1.0, 4.0, 4.0, 0.0])
    e.update(t[:2], w[:2], ws[:2], m[:2], ms[:2], np.array([10.0, -1.0]), np.array([20.0, 30.0]))
    e.update(t[2:], w[2:], ws[2:], m[2:], ms[2:])
    assert e.impact_factor == 1.5 and e.impact_factor_moment == 1.25 and e.steps == 4
    res = e.result(7, 1.33, (0.0, 0.3, 0.05, 0.25), ('b', 'a'))
    assert res.exceeds_limit and not res.exceeds_limit_moment and res.complete
    assert (res.deck_midspan_min_m, res.t_deck_midspan_min_s) == (-3.0, 0.1)
    assert (res.deck_moment_max_Nm, res.contact_force_min_N, res.contact_force_max_N) == \
        (5.0, -1.0, 30.0)
    assert res.lift_off and res.applied_end == 0.3
    row = res.as_row()
    assert tuple(row) == CROSSING_COLUMNS and row['vehicles'] == 'b;a'
    entry = res.entry()
    assert set(CROSSING_JSON) <= set(entry) and entry['vehicles'] == ['a', 'b']
    assert (entry['start_s'], entry['end_s']) == (0.0, 0.3)
    # an incomplete crossing is never an exceedance
    cut = e.result(8, 1.33, (0.0, 0.3, 0.05, 0.25), ('a',), ('truck a dropped',))
    assert not cut.complete and not cut.exceeds_limit and cut.incomplete_reason == \
        'truck a dropped'
    none = Extremes().result(0, 1.33, (0.0, 0.1, 0.0, 0.0), ())
    assert math.isnan(none.impact_factor) and none.entry()['contact_force_min_N'] is None


def test_frozen_crossing_keeps_the_steps_before_the_fault():
    c = OpenCrossing(0)
    c.update(np.array([0.0, 0.001]), np.array([-1.0, -1.2]), np.array([-1.0, -1.0]),
             np.array([2.0, 2.0]), np.array([2.0, 2.0]))
    c.end = 1
    c.freeze(2, 'truck a dropped after step 1')
    c.freeze(3, 'another')
    assert c.frozen and c.window_end == 1 and c.reasons == ['truck a dropped after step 1',
                                                            'another']
    assert c.impact_factor == pytest.approx(1.2) and c.impact_factor_moment == 1.0
    fresh = OpenCrossing(10)
    fresh.freeze(10, 'gap')
    assert fresh.window_end == 9


def test_observed_frozen_steps_count_for_nothing():
    names = []
    obs = ObservedCrossings(0.1, 0.2, 1.33, np.array([0]), lambda v, k: names.append(k) or 'a')
    kk = np.arange(8)
    inside = np.array([[0], [1], [1], [1], [0], [0], [0], [0]], dtype=bool)
    w = -np.arange(8.0)
    ws = np.full(8, -1.0)
    inf = np.full(8, np.inf)
    counted, running, done = obs.feed(kk[:2], w[:2], ws[:2], w[:2], ws[:2], inside[:2],
                                      inf[:2], -inf[:2])
    assert counted.all() and not done and obs.crossing.start == 1
    obs.fault(2, ['truck a dropped after step 1'])
    counted, running, done = obs.feed(kk[2:], w[2:], ws[2:], w[2:], ws[2:], inside[2:],
                                      inf[2:], -inf[2:])
    # the crossing ends at step 5 (0.2 s after step 3, the last on the deck)
    assert counted.tolist() == [False] * 4 + [True] * 2
    (res,) = done
    assert res.impact_factor == 1.0 and res.applied_end == pytest.approx(0.1)
    assert (res.t_start, res.t_end, res.t_deck_clear) == pytest.approx((0.1, 0.5, 0.3))
    assert not res.complete and res.vehicles == ('a',) and obs.crossing is None
    assert running == [(k, 1.0) for k in range(2, 6)]     # the frozen crossing's value


def observed_windows(x, deck, dt, free_vibration):
    """Crossing windows (start, end step) found from the axle positions."""
    on = np.any((x >= deck[0]) & (x <= deck[1]), axis=1)
    out, start, last = [], None, None
    for k, flag in enumerate(on):
        if flag:
            start = k if start is None else start
            last = k
        elif start is not None and (k - last) * dt >= free_vibration - 0.5 * dt:
            out.append((start, k))
            start = None
    return out


@pytest.mark.parametrize('fv', [0.2, 1.0])
def test_kinematic_and_observed_windows_give_the_same_crossings(fv):
    cfg = VbiConfig(vehicles=(VehicleConfig(name='early'),
                              VehicleConfig(name='late', entry_time=3.0)))
    cfg = dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver, free_vibration=fv))
    model = build_model(cfg)
    res = simulate(cfg, model)
    dt, deck, fleet = model.dt, model.structure.span('deck'), model.fleet
    f = res.contact_force.copy()
    f[0] = np.inf                                   # (step 0 carries the static loads)
    fmin, fmax = f.min(axis=1), np.where(np.isinf(f), -np.inf, f).max(axis=1)
    tracker = CrossingTracker(dt, fv)
    for v, name in enumerate(fleet.names):
        tracker.add(name, *deck_times(fleet.kin[fleet.vehicle == v], deck))
    tracker.update(-1, res.deck_mid, res.deck_mid_static, res.deck_moment,
                   res.deck_moment_static, fmin, fmax)
    kinematic = tracker.close(len(res.t))
    obs = ObservedCrossings(dt, fv, 1.33, fleet.vehicle, lambda v, k: fleet.names[v])
    inside = (res.x >= deck[0]) & (res.x <= deck[1])
    *_, observed = obs.feed(np.arange(len(res.t)), res.deck_mid, res.deck_mid_static,
                            res.deck_moment, res.deck_moment_static, inside, fmin, fmax)
    windows = observed_windows(res.x, deck, dt, fv)
    assert len(kinematic) == len(observed) == len(windows) == 2
    for a, b, (k0, k1) in zip(kinematic, observed, windows):
        assert a.vehicles == b.vehicles
        assert (b.t_start, b.t_end) == pytest.approx((k0 * dt, k1 * dt), abs=1e-12)
        assert abs(a.t_start - b.t_start) <= dt + 1e-12 and abs(a.t_end - b.t_end) <= dt + 1e-12
        ref = (np.abs(res.deck_mid[k0:k1 + 1]).max()
               / np.abs(res.deck_mid_static[k0:k1 + 1]).max())
        for r in (a, b):
            assert r.complete and r.impact_factor == pytest.approx(ref, rel=1e-9)
        assert a.impact_factor_moment == pytest.approx(b.impact_factor_moment, rel=1e-9)
        assert a.contact_force_min_N == pytest.approx(b.contact_force_min_N, rel=1e-9)
        assert a.as_row().keys() == b.as_row().keys()


def test_stream_stopping_mid_window_is_incomplete_and_no_exceedance():
    tracker = CrossingTracker(0.01, 0.2, limit=1.0)
    tracker.add('a', 0.0, 1.0)
    tracker.update(-1, np.full(10, -2.0), np.full(10, -1.0), np.ones(10), np.ones(10))
    (res,) = tracker.flush()
    assert not res.complete and res.impact_factor == 2.0 and not res.exceeds_limit
    assert res.applied_end == pytest.approx(0.09) and res.incomplete_reason
    assert tracker.flagged == 0
