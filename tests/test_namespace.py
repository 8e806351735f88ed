"""
Namespaced twins: the names under a node namespace, the launcher's plan, the readers.

Unit tier: no ROS process.  The twin's topics are taken relative to the node's namespace
(``/a/vbi/...``, ``/a/clock``), the default namespace keeps every name, ``/diagnostics`` stays
global; peers are looked for in the node's own namespace; ``launch --namespace`` is checked
before anything starts; a namespaced recording is read under the default names.
"""

import types

import pytest

from vbi_twin import cli, topics as T
from vbi_twin.commands import launch
from vbi_twin.commands.launch_fleet import fleet_bridges, read_fleet
from vbi_twin.commands.launch_plan import NodeSpec, write_params
from vbi_twin.commands.launch_supervise import node_command
from vbi_twin.core.errors import ConfigError


# --- the names ---------------------------------------------------------------------------------
def test_default_namespace_keeps_every_name():
    names = [*T.TYPES, T.shape_topic('deck'), T.truck_state_topic('hl93')]
    for name in names:
        assert T.resolve(name) == name, name
        assert T.resolve(name, '') == name, name


def test_twin_names_under_a_namespace():
    assert T.relative(T.AXLES) == 'vbi/axles'
    assert T.relative(T.CLOCK) == 'clock'
    assert T.relative(T.DIAGNOSTICS) == '/diagnostics'
    assert T.relative('/other/topic') == '/other/topic'
    assert T.resolve(T.AXLES_BLOCK, '/a') == '/a/vbi/axles/block'
    assert T.resolve(T.CLOCK, 'a') == '/a/clock'
    assert T.resolve(T.shape_topic('deck'), '/x/y') == '/x/y/vbi/deck/shape'
    assert T.resolve(T.DIAGNOSTICS, '/a') == '/diagnostics'
    assert T.resolve('vbi/pause', '/a') == '/a/vbi/pause'          # the services
    assert T.strip_namespace('/a/vbi/steps', '/a') == '/vbi/steps'
    assert T.strip_namespace('/ab/vbi/steps', '/a') == '/ab/vbi/steps'
    assert T.strip_namespace('/diagnostics', '/a') == '/diagnostics'
    for name in T.TYPES:
        assert T.strip_namespace(T.resolve(name, '/n1'), '/n1') == name


@pytest.mark.parametrize('bad', ['1a', 'a//b', 'a/', 'a-b', 'a b', '~a', 'a/1'])
def test_illegal_namespaces_are_refused(bad):
    with pytest.raises(ValueError, match='not a ROS namespace'):
        T.check_namespace(bad)


def test_legal_namespaces():
    assert T.check_namespace('a') == '/a'
    assert T.check_namespace('/a/b_2') == '/a/b_2'
    assert T.check_namespace('_x') == '/_x'
    assert T.check_namespace('/') == T.check_namespace('') == '/'


def test_namespace_of_recorded_topics():
    a = [T.resolve(n, '/north') for n in (T.STEPS, T.CLOCK, T.MIDSPAN)] + [T.DIAGNOSTICS]
    assert T.topics_namespace(a) == '/north'
    assert T.topics_namespace([T.STEPS, T.CLOCK, T.DIAGNOSTICS]) == '/'
    # two twins (or a twin and an un-namespaced one) in one file: nothing to strip
    assert T.topics_namespace(a + [T.resolve(T.STEPS, '/south')]) == '/'
    assert T.topics_namespace(a + [T.STEPS]) == '/'
    # a namespace that looks like a twin name, a nested one, unknown topics ignored
    for ns in ('/vbi', '/a/b', '/vbi/trucks'):
        names = [T.resolve(n, ns) for n in (*T.TYPES, T.shape_topic('deck'),
                                            T.truck_state_topic('hl93'))]
        assert T.topics_namespace(names + ['/other/topic']) == ns, ns
    assert T.topics_namespace(['/vbi/other', '/my/deck_mid', T.STEPS]) == '/'


def test_peers_are_the_nodes_of_the_own_namespace():
    graph = [('vbi_monitor', '/b'), ('vbi_bridge', '/a'), ('vbi_truck_0', '/a'),
             ('vbi_monitor', '/'), ('other', '/a/sub')]
    assert T.nodes_in_namespace(graph, '/a') == {'vbi_bridge', 'vbi_truck_0'}
    assert T.nodes_in_namespace(graph, '/') == {'vbi_monitor'}
    assert T.nodes_in_namespace(graph, '/b') == {'vbi_monitor'}


def test_status_names_carry_the_namespace():
    assert T.status_name('vbi_bridge') == 'vbi_bridge'
    assert T.status_name('vbi_bridge', '/north') == 'north/vbi_bridge'


def _estimator_stub(namespace, graph):
    """Return an object with what EstimatorNode._maybe_end reads, on a given graph."""
    from vbi_twin.nodes.runtime import TwinNode
    stub = types.SimpleNamespace(monitor_seen=False, run_over=False,
                                 get_namespace=lambda: namespace,
                                 get_node_names_and_namespaces=lambda: graph)
    stub.peer_names = types.MethodType(TwinNode.peer_names, stub)
    return stub


def test_estimator_sees_only_the_monitor_of_its_own_twin():
    from vbi_twin.nodes.estimator_node import EstimatorNode
    other = _estimator_stub('/a', [('vbi_monitor', '/b'), ('vbi_estimator', '/a')])
    EstimatorNode._maybe_end(other)
    assert not other.monitor_seen              # another twin's monitor is no peer
    own = _estimator_stub('/a', [('vbi_monitor', '/b'), ('vbi_monitor', '/a')])
    EstimatorNode._maybe_end(own)
    assert own.monitor_seen
    default = _estimator_stub('/', [('vbi_monitor', '/')])
    EstimatorNode._maybe_end(default)
    assert default.monitor_seen


def test_recorder_patterns_of_a_namespace():
    from vbi_twin.io.ros_record import DEFAULT_PATTERNS, record_patterns
    assert record_patterns('/') == DEFAULT_PATTERNS
    assert record_patterns('/a') == ('/a/vbi/*', '/a/clock')


# --- the launcher ------------------------------------------------------------------------------
@pytest.fixture
def no_start(monkeypatch):
    """Make starting a node (and compiling the kernels for it) a test failure."""
    def start(*args, **kwargs):
        raise AssertionError('a node was started')
    monkeypatch.setattr(launch, 'start_node', start)
    monkeypatch.setattr(launch, 'warm_kernels', lambda cfg, args: None)


@pytest.mark.parametrize('bad', ['1a', 'a//b', 'a-b', 'a/'])
def test_bad_namespace_exits_2_before_any_node_starts(bad, capsys, no_start):
    rc = cli.main(['launch', '--namespace', bad])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith('vbi-twin: configuration error: --namespace') and bad in err[0]


def test_good_namespace_passes_the_checks(no_start):
    with pytest.raises(AssertionError, match='a node was started'):
        cli.main(['launch', '--namespace', 'north', '--timeout', '0'])


def test_nodes_start_in_their_namespace(tmp_path):
    import yaml
    spec = NodeSpec('vbi_bridge', 'bridge_node', {'mode': 'lockstep'}, 'r.json',
                    namespace='/north')
    cmd = node_command(spec, tmp_path / 'p.yaml')
    i = cmd.index('__ns:=/north')
    assert cmd[i - 1] == '-r' and '__node:=vbi_bridge' in cmd
    plain = NodeSpec('vbi_bridge', 'bridge_node', {}, 'r.json')
    assert not any(c.startswith('__ns') for c in node_command(plain, tmp_path / 'p.yaml'))
    from vbi_twin.core.config import VbiConfig
    doc = yaml.safe_load(write_params(VbiConfig(), [spec], tmp_path / 'p.yaml').read_text())
    assert doc['/north/vbi_bridge']['ros__parameters'] == {'mode': 'lockstep'}
    assert '/**' in doc


def test_fleet_file_and_bridge_files(tmp_path):
    a, b = tmp_path / 'north.yaml', tmp_path / 'south.yaml'
    for f in (a, b):
        f.write_text('/**:\n  ros__parameters: {}\n')
    fleet = tmp_path / 'fleet.yaml'
    fleet.write_text('bridges:\n  - {name: n1, config: north.yaml}\n'
                     '  - {name: s1, config: south.yaml, traffic: south.yaml}\n')
    got = read_fleet(str(fleet))
    assert [(x.name, x.config, x.traffic) for x in got] == [
        ('n1', str(a), None), ('s1', str(b), str(b))]
    args = types.SimpleNamespace(bridges=[str(a), str(b)], fleet=None)
    assert [x.name for x in fleet_bridges(args)] == ['north', 'south']
    with pytest.raises(ConfigError, match='one twin per name'):
        fleet_bridges(types.SimpleNamespace(bridges=[str(a), str(a)], fleet=None))
    bad = tmp_path / 'bad-name.yaml'
    bad.write_text('/**:\n  ros__parameters: {}\n')
    with pytest.raises(ConfigError, match='ROS name'):
        fleet_bridges(types.SimpleNamespace(bridges=[str(bad)], fleet=None))
    fleet.write_text('bridges:\n  - {name: n1, config: missing.yaml}\n')
    with pytest.raises(ConfigError, match='existing params file'):
        read_fleet(str(fleet))


def test_fleet_refuses_single_twin_options(tmp_path, capsys, no_start):
    a = tmp_path / 'north.yaml'
    a.write_text('/**:\n  ros__parameters: {}\n')
    for extra in (['--namespace', 'x'], ['--rrd', str(tmp_path / 'x.rrd')],
                  ['--crossings', str(tmp_path / 'c.csv')], ['--runs', '2'], ['--serve'],
                  ['--managed']):
        rc = cli.main(['launch', '--bridges', str(a), *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and extra[0] in err[0], err


# --- reading a namespaced recording ------------------------------------------------------------
def _namespaced_copy(src, dst, namespace):
    """Copy a recording with every twin topic under ``namespace``."""
    from vbi_twin.io.mcap_rosbag2 import Recording, Rosbag2McapWriter
    rec = Recording(src)
    w = Rosbag2McapWriter(dst, flush_thread=False)
    for name, info in rec.topics.items():
        w.add_topic(T.resolve(name, namespace), info.type, definition=info.definition or None)
    for msg in rec.messages(time_order=False):
        w.write(T.resolve(msg.topic, namespace), msg.data, msg.log_time_ns,
                msg.publish_time_ns)
    w.close()
    return Recording(dst)


def test_to_rrd_reads_a_namespaced_recording(tmp_path):
    from vbi_twin.core.config import VbiConfig, with_overrides
    from vbi_twin.core.model import build_model
    from vbi_twin.core.simulate import simulate
    from vbi_twin.io.mcap_rerun import mcap_to_rrd
    from vbi_twin.io.mcap_rerun.roles import strip_namespace
    from vbi_twin.io.resimulate import write_twin_session
    cfg = with_overrides(VbiConfig(), {'deck.n_elements': 6, 'slab.n_elements': 2,
                                       'solver.free_vibration': 0.0,
                                       'solver.duration': 0.4})
    model = build_model(cfg)
    plain = tmp_path / 'plain.mcap'
    write_twin_session(plain, model, simulate(cfg, model, snapshot_every=1))
    rec = _namespaced_copy(plain, tmp_path / 'ns.mcap', '/north')
    assert all(n.startswith('/north/') or n == T.DIAGNOSTICS for n in rec.topics)
    assert strip_namespace(rec) == '/north'
    assert set(rec.topics) == set(_namespaced_copy(plain, tmp_path / 'same.mcap', '/').topics)
    assert {m.topic for m in rec.messages()} <= set(rec.topics)
    a = mcap_to_rrd(plain, tmp_path / 'plain.rrd')
    b = mcap_to_rrd(tmp_path / 'ns.mcap', tmp_path / 'ns.rrd')
    assert a.rows and b.rows == a.rows
    assert b.used == a.used


def test_one_feed_split_by_its_bridge_column(tmp_path):
    from vbi_twin.commands.launch_fleet import FleetBridge, split_feed, twin_args
    from vbi_twin.io.traffic import read_feed
    feed = tmp_path / 'all.csv'
    feed.write_text('# one stream for the fleet\n'
                    'time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m,bridge\n'
                    '0.0,1,80,5,40;80,4.5,north\n'
                    '1.0,1,70,5,41;81,4.6,south\n'
                    '2.0,2,90,5,42;82,4.7,north\n'
                    '3.0,1,60,5,43;83,4.8,east\n')
    got = split_feed(str(feed), ['north', 'south'], tmp_path)
    loads = {n: [r.axle_loads[0] / 1e3 for r in read_feed(p, 'csv')] for n, p in got.items()}
    assert loads == {'north': [40.0, 42.0], 'south': [41.0]}
    labels = {n: [r.name for r in read_feed(p, 'csv')] for n, p in got.items()}
    assert labels == {'north': ['c5_L3', 'c5_L5'], 'south': ['c5_L4']}   # the whole feed's
    plain = tmp_path / 'plain.csv'
    plain.write_text('time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m\n'
                     '0.0,1,80,5,40;80,4.5\n')
    assert split_feed(str(plain), ['north'], tmp_path) is None
    args = types.SimpleNamespace(config=['base.yaml'], record=None, traffic=None)
    a = twin_args(args, FleetBridge('north', 'n.yaml'), tmp_path, got['north'])
    assert (a.config, a.namespace, a.record, a.traffic) == (
        ['base.yaml', 'n.yaml'], 'north', str(tmp_path / 'north.mcap'), got['north'])
    own = twin_args(args, FleetBridge('north', 'n.yaml', 'own.csv'), None, got['north'])
    assert own.traffic == 'own.csv' and own.record is None
