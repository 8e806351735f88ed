"""
Faults of the live twin, in memory: the monitor fed ``/vbi/steps`` blocks without a ROS graph.

The blocks are built from an in-process :func:`vbi_twin.core.simulate.simulate` run (the
reference), then damaged as a fault would: blocks lost, a truck dropped.  The monitor node is
built in this process (``rclpy.init`` with its params file) and its handlers are called
directly; nothing is spun.
"""

import csv
import importlib
import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from vbi_twin.commands.launch_plan import BRIDGE, MONITOR, NodeSpec, write_params  # noqa: E402
from vbi_twin.core.config import VbiConfig, VehicleConfig  # noqa: E402
from vbi_twin.core.model import build_model  # noqa: E402
from vbi_twin.core.simulate import simulate  # noqa: E402
from vbi_twin.nodes import step_block as sb  # noqa: E402

ROWS = 20


class _Capture:
    """Stands in for a publisher: keeps what is published."""

    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg)

    def wait_for_all_acked(self, timeout=None):
        return True


@pytest.fixture
def twin_node(tmp_path, ros_domain_id):
    """Return a factory of twin nodes built in this process (destroyed at the end)."""
    made = []

    def make(module, name, cfg, capture=True, **settings):
        result = tmp_path / f'{name}{len(made)}.json'
        spec = NodeSpec(name, module, {'result_file': str(result), **settings}, str(result))
        params = write_params(cfg, [spec], tmp_path / f'params{len(made)}.yaml')
        if rclpy.ok():
            rclpy.shutdown()
        rclpy.init(args=[name, '--ros-args', '--params-file', str(params),
                         '-r', f'__node:={name}'])
        cls = {'monitor_node': 'MonitorNode', 'bridge_node': 'BridgeNode',
               'truck_node': 'TruckNode'}[module]
        node = getattr(importlib.import_module(f'vbi_twin.nodes.{module}'), cls)()
        if capture:
            node.pub_diag = _Capture()
        made.append(node)
        return node

    yield make
    for node in made:
        node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


@pytest.fixture
def monitor(twin_node):
    """Return a factory of monitor nodes (``make(cfg, **settings)``)."""
    return lambda cfg, **settings: twin_node('monitor_node', MONITOR, cfg, **settings)


def rows_of(res):
    """Return the /vbi/steps columns of an in-process run: (midspan (n, 9), x, f)."""
    n = len(res.t)
    mid = np.full((n, sb.X0 - 1), np.nan)
    deck = sb.midspan_column('deck') - 1
    mid[:, deck] = res.deck_mid
    mid[:, deck + 1] = 0.0
    mid[:, deck + 2] = res.deck_moment
    return mid, res.x.copy(), res.contact_force.copy()


def blocks_of(mid, x, f):
    """Messages of ROWS steps each (the last one shorter), as the bridge sends them."""
    writer = sb.StepBlockWriter(x.shape[1], ROWS)
    msgs = writer.add_rows(0, mid, x, f)
    last = writer.take()
    return msgs + ([last] if last is not None else [])


def feed(node, msgs, final_step):
    """Hand the blocks to the monitor, then the bridge's end of run."""
    for msg in msgs:
        node._on_steps(msg)
    node._drain()
    node._on_status(status_msg('finished', final_step))
    assert node.finished


def status_msg(state, step):
    """Return the bridge's run status (``/vbi/bridge/status``)."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    return DiagnosticStatus(name='vbi_bridge', hardware_id='vbi_twin/bridge',
                            values=[KeyValue(key='state', value=state),
                                    KeyValue(key='step', value=str(step))])


def on_deck(res, model):
    d0, d1 = model.structure.span('deck')
    return ((res.x >= d0) & (res.x <= d1)).any(axis=1)


def window_if(res, a, b):
    """Deflection 1+IM over steps a .. b - 1 of the reference (closed form of the ratio)."""
    return np.abs(res.deck_mid[a:b]).max() / np.abs(res.deck_mid_static[a:b]).max()


# --- the monitor node ---------------------------------------------------------------------------
def test_monitor_resyncs_after_missing_the_first_blocks(monitor):
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    msgs = blocks_of(*rows_of(res))
    node = monitor(cfg)
    n = len(res.t)
    assert not on_deck(res, model)[:2 * ROWS].any()
    feed(node, msgs[2:], n - 1)                     # the first two blocks never came
    out = node.result()
    assert node.rejected['out_of_order'] == 0
    assert out['steps'] == n - 1 and out['gap_steps'] == 2 * ROWS
    assert not out['complete'] and f'{2 * ROWS} step(s) missing on /vbi/steps' in out['problems']
    # the crossing lies after the gap: complete, and the reference's 1+IM
    (c,) = out['crossings']
    assert c['complete'] and c['incomplete_reason'] == ''
    assert c['impact_factor'] == pytest.approx(res.impact_factor, rel=1e-9)
    assert out['impact_factor'] == pytest.approx(res.impact_factor, rel=1e-9)


def test_gap_in_a_crossing_is_a_gap_and_the_crossing_stops_there(monitor, tmp_path):
    cfg = VbiConfig()
    model = build_model(cfg)
    res = simulate(cfg, model)
    msgs = blocks_of(*rows_of(res))
    deck = on_deck(res, model)
    start = int(np.argmax(deck))
    lost = (start // ROWS) + 10                     # a block in the middle of the crossing
    k_gap = lost * ROWS
    assert deck[k_gap:k_gap + ROWS].all()
    node = monitor(cfg, impact_limit=0.5, crossings_csv=str(tmp_path / 'crossings.csv'))
    feed(node, msgs[:lost] + msgs[lost + 1:], len(res.t) - 1)
    out = node.result()
    assert out['gap_steps'] == ROWS and node.rejected['out_of_order'] == 0
    (c,) = out['crossings']
    assert not c['complete'] and not c['exceeds_limit']
    assert c['incomplete_reason'] == f'{ROWS} steps missing ({k_gap}..{k_gap + ROWS - 1})'
    assert c['applied_end_s'] == pytest.approx((k_gap - 1) * model.dt)
    assert c['impact_factor'] == pytest.approx(window_if(res, start, k_gap), rel=1e-9)
    with open(tmp_path / 'crossings.csv', newline='') as fh:
        (row,) = list(csv.DictReader(fh))
    assert row['complete'] == 'False' and row['exceeds_limit'] == 'False'
    assert row['incomplete_reason'] == c['incomplete_reason']


def platoon():
    return VbiConfig(vehicles=(VehicleConfig(name='truck_a'),
                               VehicleConfig(name='truck_b', entry_time=0.4)))


def test_dropped_truck_is_no_exceedance_and_its_crossing_stops_at_the_drop(monitor, tmp_path):
    cfg = platoon()
    model = build_model(cfg)
    res = simulate(cfg, model)
    mid, x, f = rows_of(res)
    deck = on_deck(res, model)
    start = int(np.argmax(deck))
    axles_a = np.flatnonzero(model.fleet.vehicle == 0)
    # truck_a is dropped while both trucks are on the deck; what follows is not the
    # platoon's response (the deck rebounds as the truck's load vanishes): make it large
    both = np.flatnonzero(((x >= model.structure.span('deck')[0])
                           & (x <= model.structure.span('deck')[1])).any(axis=0))
    assert len(both) == x.shape[1]
    k_drop = start + int(0.6 / model.dt)
    assert deck[k_drop]
    x[k_drop:, axles_a] = np.nan
    f[k_drop:, axles_a] = np.nan
    mid[k_drop:, sb.midspan_column('deck') - 1] *= 3.0
    node = monitor(cfg, impact_limit=1.0, crossings_csv=str(tmp_path / 'crossings.csv'))
    feed(node, blocks_of(mid, x, f), len(res.t) - 1)
    out = node.result()
    assert out['dropped'] == {'truck_a': k_drop - 1}
    (c,) = out['crossings']
    assert not c['complete'] and not c['exceeds_limit']
    assert c['incomplete_reason'] == f'truck truck_a dropped after step {k_drop - 1}'
    assert c['applied_end_s'] == pytest.approx((k_drop - 1) * model.dt)
    expected = window_if(res, start, k_drop)
    assert c['impact_factor'] == pytest.approx(expected, rel=1e-9)
    # the run's values: over what was applied too
    assert out['impact_factor'] == pytest.approx(window_if(res, 0, k_drop), rel=1e-9)
    assert not out['complete'] and f'truck truck_a dropped after step {k_drop - 1}' \
        in out['problems']
    with open(tmp_path / 'crossings.csv', newline='') as fh:
        (row,) = list(csv.DictReader(fh))
    assert row['exceeds_limit'] == 'False' and row['complete'] == 'False'
    # /diagnostics: no crossing above the limit, one incomplete
    status = node.pub_diag.sent[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert values['crossings_above_limit'] == '0' and values['incomplete_crossings'] == '1'
    assert 'above' not in status.message and 'incomplete' in status.message
    assert values['last_crossing_incomplete_reason'] == c['incomplete_reason']


def test_end_of_run_is_not_held_back_by_the_monitors_own_diagnostics(monitor):
    cfg = VbiConfig()
    res = simulate(cfg, build_model(cfg))
    period = 0.15
    node = monitor(cfg, diagnostics_period=period)
    (diag_timer,) = [t for t in node.timers
                     if abs(t.timer_period_ns - period * 1e9) < 1e3]
    feed(node, blocks_of(*rows_of(res)), len(res.t) - 1)
    t0 = time.monotonic()
    next_diag = t0
    while not node.done and time.monotonic() - t0 < 3.0:
        now = time.monotonic()
        if now >= next_diag:                        # what the executor would run
            diag_timer.callback()
            next_diag = now + period
        node._poll()
        time.sleep(0.02)
    assert node.done and time.monotonic() - t0 < 1.0


# --- stopping (SIGINT/SIGTERM shut the context down) ---------------------------------------------
def test_a_node_stopped_while_starting_ends_quietly(capfd, ros_domain_id):
    from std_msgs.msg import Float64
    from vbi_twin.nodes.runtime import run

    def factory():
        node = rclpy.create_node('vbi_stopping')
        rclpy.try_shutdown()            # what rclpy's signal handler does meanwhile
        node.create_publisher(Float64, '/vbi/x', 10)      # rclpy raises RCLError

    assert run(factory, 'test_node', ['test_node']) == 0
    err = capfd.readouterr().err
    assert 'Traceback' not in err and 'FATAL' not in err and 'Error' not in err, err
    assert len(err.strip().splitlines()) <= 1


def test_stopped_monitor_and_bridge_write_their_results_without_errors(twin_node, capfd):
    cfg = VbiConfig()
    res = simulate(cfg, build_model(cfg))
    msgs = blocks_of(*rows_of(res))
    mon = twin_node('monitor_node', MONITOR, cfg, capture=False)
    for msg in msgs[:len(msgs) // 2]:
        mon._on_steps(msg)              # queued: the drain comes with the stop
    rclpy.shutdown()
    mon.finish(interrupted=True)
    out = json.loads(Path(mon.settings['result_file']).read_text())
    assert out['steps'] == len(msgs) // 2 * ROWS - 1 and not out['complete']
    assert 'the run did not finish' in out['problems']
    bridge = twin_node('bridge_node', BRIDGE, cfg, capture=False)
    n = len(bridge.ids)
    bridge.block.add(0, np.zeros(sb.X0 - 1), np.zeros(n), np.zeros(n))
    rclpy.shutdown()
    bridge.finish(interrupted=True)
    assert Path(bridge.settings['result_file']).is_file()
    err = capfd.readouterr().err
    assert 'ERROR' not in err and 'Failed' not in err and 'Traceback' not in err, err


def test_truck_names_the_topic_of_a_rejected_surface_block(twin_node, capfd):
    from std_msgs.msg import Float64MultiArray
    truck = twin_node('truck_node', 'vbi_truck_0', VbiConfig(), vehicle_subset=['truck'])
    truck.registered = True
    truck._on_surface_block(Float64MultiArray(data=[1.0, 2.0]))      # no layout: malformed
    assert sum(truck.rejected.values()) == 1
    err = capfd.readouterr().err
    assert 'rejected a message on /vbi/surface/block: ' in err, err


def _params(tmp_path, name, module, cfg, **settings):
    result = tmp_path / f'{name}.json'
    spec = NodeSpec(name, module, {'result_file': str(result), **settings}, str(result))
    params = write_params(cfg, [spec], tmp_path / f'{name}.yaml')
    return result, [name, '--ros-args', '--params-file', str(params), '-r', f'__node:={name}']


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_a_running_node_quietly(tmp_path, ros_domain_id, capfd, sig):
    from vbi_twin.nodes.monitor_node import MonitorNode
    from vbi_twin.nodes.runtime import run
    if rclpy.ok():
        rclpy.shutdown()
    result, argv = _params(tmp_path, MONITOR, 'monitor_node', VbiConfig())
    # the monitor waits for a bridge that never comes: the signal ends it (the node is built in
    # well under a second; a signal while it is being built is kept, and ends it the same way)
    timer = threading.Timer(1.0, os.kill, (os.getpid(), sig))
    timer.start()
    t0 = time.monotonic()
    try:
        rc = run(MonitorNode, 'monitor_node', argv)
    finally:
        timer.cancel()
    assert rc == 0 and time.monotonic() - t0 < 30.0
    out = json.loads(result.read_text())
    assert not out['complete'] and 'the run did not finish' in out['problems']
    err = capfd.readouterr().err
    assert 'Traceback' not in err and 'ERROR' not in err and 'Failed' not in err, err
    assert signal.getsignal(sig) is not None          # the handlers were put back


def test_finished_crossing_topics_are_latched(monitor):
    from rclpy.qos import DurabilityPolicy
    from vbi_twin import topics as T
    from vbi_twin.qos import OFFERED_QOS, RESULTS_QOS
    node = monitor(VbiConfig())
    for pub, topic in ((node.pub_crossings, T.CROSSINGS),
                       (node.pub_if_crossing, T.IMPACT_CROSSING)):
        assert pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
        assert pub.qos_profile.depth == RESULTS_QOS.depth > 1, topic   # every crossing
        assert OFFERED_QOS[topic] == RESULTS_QOS, topic


def _registration(bridge):
    """Return the truck's registration block: its state at t = 0, the first block's plan."""
    from vbi_twin.core.stepper import FleetStepper
    from vbi_twin.nodes import exchange_block as eb
    model = bridge.model
    fleet = FleetStepper(model.fleet, model.structure.nm, model.profile)
    K, n = bridge.K, model.fleet.n_axles
    x = np.array([fleet.kinematics(k * model.dt)[0] for k in range(K + 1)])
    xd = np.array([fleet.kinematics(k * model.dt)[1] for k in range(K + 1)])
    f = np.full((K + 1, n), np.nan)
    f[0] = model.fleet.static_loads
    return eb.encode_axles(0, np.arange(n), x, xd, f, 1)


def test_bridge_node_waits_for_its_readers_even_when_the_trucks_register_first(twin_node):
    """A registration that comes before the readers (the monitor) does not start the run."""
    cfg = VbiConfig()
    bridge = twin_node('bridge_node', BRIDGE, cfg, wait_for_subscribers=1, start_timeout=30.0)
    bridge.pub_surface_block = _Capture()
    bridge._on_axles_block(_registration(bridge))   # before any _poll
    assert bridge.proto.state == 'registering'          # no /vbi/steps reader yet
    assert bridge.pub_surface_block.sent == []


def test_bridge_node_wires_the_exchange_and_reports_its_state(twin_node):
    """Decode -> protocol machine -> publish, in memory: registration, a surface, the status."""
    from std_msgs.msg import Float64MultiArray
    from vbi_twin.nodes import exchange_block as eb
    cfg = VbiConfig()
    bridge = twin_node('bridge_node', BRIDGE, cfg, start_timeout=0.5, truck_timeout=1.0)
    for name in ('pub_status', 'pub_surface_block'):
        setattr(bridge, name, _Capture())
    model = bridge.model
    bridge._publish_status()                # (what the diagnostics timer does)
    states = [{kv.key: kv.value for kv in st.values} for st in bridge.pub_status.sent]
    assert states[-1]['state'] == 'registering'
    # a registration: the state at t = 0 and the kinematics of the first block
    K, n = bridge.K, model.fleet.n_axles
    bridge._on_axles_block(_registration(bridge))
    bridge._on_axles_block(Float64MultiArray(data=[1.0, 2.0]))        # malformed: counted
    bridge._poll()
    states = [{kv.key: kv.value for kv in st.values} for st in bridge.pub_status.sent]
    seq = [s['state'] for s in states]
    assert seq[0] == 'registering' and seq[-1] == 'running'     # on the change and the rejection
    assert states[-1]['rejected/malformed'] == '1' and states[-1]['steps_total'] == str(
        model.n_steps)
    sent = bridge.pub_surface_block.sent
    if sent:        # the truck starts near the corridor: the first block's surfaces go out
        blk = eb.decode_surface(sent[0])
        assert blk.k0 == 1 and blk.surf.shape == (K, n, 3)
    # then the truck goes silent: dropped, and with no truck left the run fails
    time.sleep(1.2)                         # > truck_timeout
    bridge._poll()
    states = [{kv.key: kv.value for kv in st.values} for st in bridge.pub_status.sent]
    assert states[-1]['state'] == 'failed' and states[-1][f'dropped/{model.fleet.names[0]}'] == '0'
    assert bridge.done and bridge.exit_code == 1
