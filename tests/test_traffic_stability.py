"""
Long traffic runs: bounded response, energy audit, the response guard, the damping warning.

The periodic feed of the report (identical FHWA class-9 trucks every 4.00 s, alternating
directions, on the undamped case study) is checked through the energy of the structures over
whole crossings (:mod:`vbi_twin.core.energy`); the full 3,000-truck run is in
``benchmarks/bench_traffic_stability.py``.  The guard and warning tests use the small Yang
corridor of ``test_traffic_stream.py``.
"""

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from vbi_twin import cli
from vbi_twin.commands import traffic as traffic_cmd
from vbi_twin.core.config import DeckConfig, SlabConfig, SolverConfig, VbiConfig, VehicleConfig
from vbi_twin.core.energy import band_quadratic, EnergyAudit
from vbi_twin.core.errors import DivergenceError, UnphysicalResponseError
from vbi_twin.core.model import build_model
from vbi_twin.core.stepper import BridgeStepper, FleetStepper
from vbi_twin.core.stream import TrafficStream
from vbi_twin.core.drive import block_steps, run_coupled
from vbi_twin.core.structures import band_to_dense
from vbi_twin.core.traffic import record_to_vehicle, TrafficRecord, vehicles_from_records
from vbi_twin.core.vehicles import build_fleet, Fleet
from vbi_twin.io.config_files import load_config
from vbi_twin.io.traffic import read_csv

YANG = Path(__file__).resolve().parents[1] / 'config' / 'yang2004.yaml'
HEADWAY = 4.0
SPEED_KMH = 90.0
CLASS9_LOADS_KN = (40.0, 60.0, 60.0, 55.0, 55.0)
CLASS9_SPACINGS_M = (5.2, 1.3, 9.4, 1.2)


def periodic_feed(n, headway=HEADWAY, speed_kmh=SPEED_KMH):
    """CSV lines of ``n`` identical class-9 trucks every ``headway`` s, alternating lanes."""
    yield 'time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m'
    loads = ';'.join(f'{w:g}' for w in CLASS9_LOADS_KN)
    spacings = ';'.join(f'{s:g}' for s in CLASS9_SPACINGS_M)
    for i in range(n):
        yield f'{i * headway:.3f},{1 + i % 2},{speed_kmh:g},9,{loads},{spacings}'


def class9(direction, gravity):
    """Return the class-9 truck of the feed as a vehicle entering at t = 0."""
    rec = TrafficRecord(0.0, 1 if direction > 0 else 2, SPEED_KMH / 3.6, direction,
                        CLASS9_SPACINGS_M, tuple(1e3 * w for w in CLASS9_LOADS_KN), 9)
    return record_to_vehicle(rec, gravity=gravity)


class PeriodDriver:
    """
    One truck per headway over the corridor, with the structures' energy audit.

    As in a traffic stream, each truck enters the model in static equilibrium and the
    structural state runs on from one truck to the next.  The coupling is the configuration's:
    blocks of ``K`` steps (``K = 1``: staggered), each predicted with the contact forces of the
    step before it held, the structure then stepped one step at a time so that the audit sees
    every step (with ``audit`` False, the compiled loop of the stream instead).  With
    ``homogeneous`` the static axle loads are left out, so that the map from the state before
    a crossing to the state after it is linear: its growth is that of a disturbance of the
    periodic response.
    """

    def __init__(self, cfg, homogeneous=False):
        self.model = build_model(cfg)
        self.solver = cfg.solver
        self.sm = self.model.structure
        self.pa = self.model.profile
        self.block = block_steps(cfg.solver)
        self.bridge = BridgeStepper(self.sm, self.pa)
        self.audit = EnergyAudit(self.sm, float(self.pa.prof[4]))
        self.n_steps = int(round(HEADWAY / cfg.solver.dt))
        self.fleets = {}
        for d in (1, -1):
            fl = build_fleet([class9(d, cfg.solver.gravity)], cfg.corridor_length,
                             cfg.solver.gravity)
            if homogeneous:
                fl.veh[:, 5] = 0.0
            self.fleets[d] = fl

    def energy(self):
        """Return the structural energy, J."""
        return self.audit.energy(self.bridge.u, self.bridge.v)

    def crossing(self, direction, audit=True):
        """Run one headway with a truck in ``direction``; return ``(E0, E1)`` (J)."""
        b = self.bridge
        k0 = b.step_index
        fl = self.fleets[direction]
        kin = fl.kin.copy()
        kin[:, 3] += k0 * b.dt  # the truck starts now
        fs = FleetStepper(Fleet(fl.veh, kin, fl.vehicle, fl.names), self.sm.nm, self.pa)
        e0 = self.energy()
        self.audit.reset()
        load0 = self.audit.load_vector(np.zeros(0), np.zeros(0))
        xprev, _ = fs.kinematics(k0 * b.dt)
        f_hold = fl.static_loads.copy()
        if not audit:
            n, nax = self.n_steps, fl.n_axles
            outs = tuple(np.zeros((n, nax)) for _ in range(4)) + (np.zeros((n, 0)),)
            rec = (np.zeros(0, dtype=np.int64), np.zeros((0, 1), dtype=np.int64),
                   np.zeros((0, 1)))                    # nothing recorded
            done, _ = run_coupled(self.sm, self.pa, self.solver, fs.fleet,
                                  (b.u, b.v, b.a, fs.z), f_hold, k0, n, rec, outs)
            assert done == n
            b.step_index += n
            return e0, self.energy()
        for k in range(k0, k0 + self.n_steps, self.block):
            moves = [fs.kinematics((j + 1) * b.dt)
                     for j in range(k, min(k + self.block, k0 + self.n_steps))]
            xs = np.array([x for x, _ in moves])
            fb = fs.step_block(b.predict_surfaces(xs, np.array([xd for _, xd in moves]),
                                                  xprev, f_hold))
            for x, f in zip(xs, fb):
                state0 = (b.u.copy(), b.v.copy(), b.a.copy())
                b.step(x, f)
                load1 = self.audit.load_vector(x, f)
                self.audit.step(state0, load0, (b.u, b.v, b.a), load1)
                load0 = load1
            xprev, f_hold = xs[-1], fb[-1]
        return e0, self.energy()


def _unresolved_deck_state(model, f_min, seed=0):
    """Return a deck state of unit energy in the modes above ``f_min`` Hz (not resolved)."""
    sm = model.structure
    k = band_to_dense(sm.asm.k_band)
    m = band_to_dense(sm.asm.m_band)
    lam, phi = scipy.linalg.eigh(k, m)
    lo, hi = sm.asm.free_ranges[sm.asm.index('deck')]
    on_deck = np.sum(phi[lo:hi] ** 2, axis=0) > 0.5 * np.sum(phi ** 2, axis=0)
    pick = np.flatnonzero(on_deck & (np.sqrt(lam) / (2 * np.pi) > f_min))
    rng = np.random.default_rng(seed)
    u = phi[:, pick] @ (rng.standard_normal(len(pick)) / np.sqrt(lam[pick]))
    v = phi[:, pick] @ rng.standard_normal(len(pick))
    e = 0.5 * (v @ m @ v + u @ k @ u)
    u, v = u / np.sqrt(e), v / np.sqrt(e)
    return u, v, np.linalg.solve(m, -k @ u)


def _growth_per_crossing(overrides, n=12):
    """Amplitude ratio per crossing of a disturbance of the unresolved deck modes."""
    cfg = load_config(None, overrides)
    drv = PeriodDriver(cfg, homogeneous=True)
    u, v, a = _unresolved_deck_state(drv.model, 50.0)
    drv.bridge.u[:], drv.bridge.v[:], drv.bridge.a[:] = u, v, a
    e_start = drv.energy()
    for i in range(n):
        drv.crossing(1 if i % 2 == 0 else -1, audit=False)
    return (drv.energy() / e_start) ** (0.5 / n)


def test_the_average_acceleration_rule_lets_the_periodic_feed_grow():
    """``solver.newmark_gamma = 0.5`` is the energy-conserving rule: the disturbance grows."""
    growth = _growth_per_crossing(['solver.coupling=staggered', 'solver.newmark_gamma=0.5'])
    assert growth > 1.01, f'amplitude growth {growth:.5f} per crossing'


@pytest.mark.parametrize('coupling', ['staggered', 'block'])
def test_periodic_feed_does_not_amplify_a_disturbance(coupling):
    """
    A disturbance of the periodic response decays (or stays) over crossings of the feed.

    The linear map of one crossing (static loads left out) is started from the deck modes the
    1 ms step cannot resolve (above 1/(20 dt) = 50 Hz), where the growing mode of the report
    lives.  A linear undamped structure under a passing vehicle whose suspension is damped
    cannot gain energy crossing after crossing; the amplitude ratio over 12 crossings must stay
    below 1, for the staggered scheme and for blocks of ``solver.block_steps`` steps (with the
    energy-conserving rule it grows, the test above).
    """
    cfg = load_config(None, [f'solver.coupling={coupling}'])
    drv = PeriodDriver(cfg, homogeneous=True)
    u, v, a = _unresolved_deck_state(drv.model, 50.0)
    drv.bridge.u[:], drv.bridge.v[:], drv.bridge.a[:] = u, v, a
    e_start = drv.energy()
    n = 12
    for i in range(n):
        drv.crossing(1 if i % 2 == 0 else -1, audit=False)
    growth = (drv.energy() / e_start) ** (0.5 / n)
    print(f"amplitude ratio per crossing {growth:.5f}")
    assert growth < 1.0, f'amplitude growth {growth:.5f} per crossing'


@pytest.mark.parametrize('coupling', ['staggered', 'block'])
def test_energy_audit_closes_per_crossing(coupling):
    """
    Per crossing, the change of structural energy equals the work of the axle forces.

    The driver runs the stream's sequence (each truck enters in static equilibrium, the
    structural state runs on); at the end its state equals a :class:`TrafficStream`'s.

    The Newmark energy identity (module docstring of :mod:`vbi_twin.core.energy`) holds to
    round-off, so the residual is compared with the energy throughput of the crossing (the
    largest of the work and the energies) times 1e-9: 4,000 steps of about 1e-16 relative
    round-off each, with a wide margin.  The integrator's own share is a loss (the
    unresolved modes it damps, :mod:`vbi_twin.core.newmark`), and a small one: at most a
    tenth of the energy the axles put in (about 5 % here).
    """
    cfg = load_config(None, [f'solver.coupling={coupling}'])
    drv = PeriodDriver(cfg)
    for i in range(3):
        e0, e1 = drv.crossing(1 if i % 2 == 0 else -1)
        au = drv.audit
        scale = max(abs(au.work), e0, e1)
        assert scale > 0.0 and au.dissipated == 0.0
        assert abs((e1 - e0) - au.balance) <= 1e-9 * scale, (i, e0, e1, au.work)
        print(f'crossing {i}: E {e0:.6g} -> {e1:.6g} J, work {au.work:.6g} J, '
              f'integrator {au.algorithmic:.3g} J')
        assert -0.1 * scale <= au.algorithmic <= 1e-9 * scale, (i, au.algorithmic, scale)
    # the driver is the stream: same state after the three headways, entries and exits included
    feed = read_csv(periodic_feed(3))
    stream = TrafficStream(cfg, vehicles_from_records(feed, gravity=cfg.solver.gravity),
                           t_end=3 * HEADWAY)
    assert len(list(stream)) == 3
    while stream.bridge.step_index < drv.bridge.step_index:  # free vibration to the same time
        stream.bridge.step(np.zeros(0), np.zeros(0))
    np.testing.assert_allclose(stream.bridge.u, drv.bridge.u, rtol=0,
                               atol=1e-9 * np.max(np.abs(drv.bridge.u)))


def test_band_quadratic_equals_dense():
    rng = np.random.default_rng(3)
    cfg = load_config(None, [])
    asm = build_model(cfg).structure.asm
    x = rng.standard_normal(asm.n_free)
    dense = band_to_dense(asm.k_band)
    assert band_quadratic(asm.k_band, x) == pytest.approx(x @ dense @ x, rel=1e-12)


# -- guard and warning (small corridor) ------------------------------------------------------

def _small(**solver):
    solver = {'free_vibration': 0.2, **solver}
    return VbiConfig(deck=DeckConfig(span=25.0, area=2.0, inertia=0.12, modulus=2.75e10,
                                     density=2400.0, n_elements=10),
                     slab=SlabConfig(length=3.0, n_elements=4), solver=SolverConfig(**solver))


def _trucks(n, headway=2.0):
    return [VehicleConfig(entry_time=headway * i, name=f'v{i}', speed=25.0) for i in range(n)]


class _Injecting(TrafficStream):
    """A stream whose structural state is spoilt when vehicle ``at`` is drawn from the feed."""

    def __init__(self, cfg, vehicles, at, value, **kw):
        def feed():
            for i, v in enumerate(vehicles):
                if i == at:
                    self.bridge.v[:] += value
                yield v
        super().__init__(cfg, feed(), **kw)


def _collect(stream):
    got = []
    with pytest.raises(DivergenceError) as info:
        for c in stream:
            got.append(c)
    return got, info.value


def test_guard_stops_with_typed_error_and_keeps_crossings():
    cfg = _small(damping_ratios=(0.02, 0.02))
    ref = list(TrafficStream(cfg, _trucks(6)))
    assert len(ref) == 6 and max(c.impact_factor for c in ref) < 2
    got, err = _collect(_Injecting(cfg, _trucks(6), at=4, value=10.0))
    assert isinstance(err, UnphysicalResponseError)
    assert 'no longer physical' in str(err) and abs(err.value) > err.bound > 0
    done = [c for c in got if c.complete]
    assert len(done) >= 3
    for a, b in zip(done[:3], ref[:3]):
        assert a.vehicles == b.vehicles and a.impact_factor == b.impact_factor
    assert not got[-1].complete and got[-1].impact_factor > 10


@pytest.mark.parametrize('coupling, engine', [('staggered', 'compiled'), ('block', 'compiled'),
                                              ('block', 'step')])
def test_non_finite_state_stops_and_keeps_crossings(coupling, engine):
    cfg = _small(damping_ratios=(0.02, 0.02), coupling=coupling, block_steps=7)
    got, err = _collect(_Injecting(cfg, _trucks(6), at=4, value=np.nan, engine=engine))
    assert not isinstance(err, UnphysicalResponseError) and 'non-finite' in str(err)
    assert sum(c.complete for c in got) >= 3


def test_cli_stops_with_exit_1_and_writes_stats(tmp_path, monkeypatch, capsys):
    feed = tmp_path / 'feed.csv'
    feed.write_text('\n'.join(periodic_feed(6, headway=2.0)) + '\n')

    class Stream(_Injecting):
        def __init__(self, cfg, vehicles, **kw):
            super().__init__(cfg, vehicles, at=4, value=10.0, **kw)

    monkeypatch.setattr(traffic_cmd, 'TrafficStream', Stream)
    out = tmp_path / 'out'
    out.mkdir()
    code = cli.main(['traffic', str(feed), '--config', str(YANG),
                     '--set', 'solver.free_vibration=0.2', '--set', 'slab.length=3.0',
                     '--set', 'solver.damping_ratios=[0.02,0.02]', '--out', str(out)])
    text = capsys.readouterr()
    assert code == 1
    assert 'stopped: ' in text.out and 'no longer physical' in text.out
    assert 'vbi-twin: the run stopped after' in text.err
    stats = json.loads((out / 'traffic_stats.json').read_text())
    assert 'no longer physical' in stats['stopped'] and stats['crossings'] >= 3
    rows = (out / 'crossings.csv').read_text().splitlines()
    assert len(rows) == 1 + stats['crossings']


def test_zero_damping_warning(caplog, tmp_path, capsys):
    with caplog.at_level(logging.WARNING, logger='vbi_twin.core.stream'):
        s = TrafficStream(_small(), [])
    assert len(s.warnings) == 1 and '1-3 %' in s.warnings[0]
    assert 'undamped' in caplog.text
    assert TrafficStream(_small(damping_ratios=(0.0, 0.01)), []).warnings == []
    feed = tmp_path / 'feed.csv'
    feed.write_text('\n'.join(periodic_feed(1)) + '\n')
    code = cli.main(['traffic', str(feed), '--config', str(YANG),
                     '--set', 'solver.free_vibration=0.2', '--out', str(tmp_path), '--json'])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert len(summary['warnings']) == 1 and 'undamped' in summary['warnings'][0]
    stats = json.loads((tmp_path / 'traffic_stats.json').read_text())
    assert stats['warnings'] == summary['warnings'] and stats['stopped'] is None
