"""
MCAP files in rosbag2's layout, checked with independent readers.

The files written by :mod:`vbi_twin.io.mcap_rosbag2` are opened with the ``rosbags`` library (a
bare ``.mcap`` through ``AnyReader``, and as a rosbag2 directory whose ``metadata.yaml`` is the
file's ``rosbag2`` record) and, under Node.js, with Foxglove's ``@mcap/core`` and
``@foxglove/rosmsg2-serialization`` (tests/js/read_mcap.mjs); every message is decoded and
compared with what was written.  Type hashes are checked against ``rosbags``' own RIHS01
computation.  Damaged and truncated files must give what is readable.
"""

import json
import os
from pathlib import Path
import shutil
import subprocess

import pytest
import yaml

from vbi_twin.io.mcap_rosbag2 import (
    DefinitionNotFoundError, DefinitionResolver, McapWriteError, NotMcapError, QosProfile,
    Recording, Rosbag2McapWriter, ScanReport, cdr_encoder, check_mcap, playback_schedule,
    qos_profiles_yaml, recover, stream_messages)

ROOT = Path(__file__).resolve().parents[1]
JS_DIR = ROOT / 'tests' / 'js'
VENV = ROOT / '.venv'

os.environ.setdefault('AMENT_PREFIX_PATH', str(VENV))

TYPES = {
    '/vbi/axles': 'sensor_msgs/msg/JointState',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/vbi/impact_factor': 'std_msgs/msg/Float64',
    '/vbi/deck/shape': 'visualization_msgs/msg/Marker',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def _stamp(ns):
    return {'sec': ns // 10**9, 'nanosec': ns % 10**9}


def _messages(n=300, dt_ns=1_000_000, t0_ns=5 * 10**9):
    """``(topic, dict, log_time_ns)`` of a small session of every test type."""
    out = []
    for k in range(n):
        ns = t0_ns + k * dt_ns
        head = {'stamp': _stamp(ns), 'frame_id': 'road'}
        out.append(('/clock', {'clock': _stamp(ns)}, ns))
        out.append(('/vbi/axles', {'header': head, 'name': ['hl93/0', 'hl93/1'],
                                   'position': [0.01 * k, 0.01 * k - 4.3], 'velocity': [27.8] * 2,
                                   'effort': [1e5 + k, 2e5 - k]}, ns))
        out.append(('/vbi/impact_factor', {'data': 1.0 + 1e-4 * k}, ns))
        if k % 20 == 0:
            pts = [{'x': float(x), 'y': 0.0, 'z': -1e-3 * x * (10 - x)} for x in range(11)]
            out.append(('/vbi/deck/shape', _marker(head, pts), ns))
    out.append(('/diagnostics', {'header': {'stamp': _stamp(t0_ns), 'frame_id': ''}, 'status': [{
        'level': 1, 'name': 'monitor', 'message': '1+IM above limit', 'hardware_id': 'twin',
        'values': [{'key': 'crossing_impact_factor', 'value': '1.41'}]}]}, t0_ns + n * dt_ns))
    return out


def _marker(head, pts):
    zero = {'x': 0.0, 'y': 0.0, 'z': 0.0}
    return {'header': head, 'ns': 'deck', 'id': 0, 'type': 4, 'action': 0,
            'pose': {'position': zero, 'orientation': {**zero, 'w': 1.0}},
            'scale': {'x': 0.05, 'y': 0.0, 'z': 0.0}, 'color': {'r': 0.0, 'g': 0.0, 'b': 1.0,
                                                                'a': 1.0},
            'lifetime': {'sec': 0, 'nanosec': 0}, 'frame_locked': False, 'points': pts,
            'colors': [], 'texture_resource': '', 'texture': {'header': head, 'format': '',
                                                              'data': b''},
            'uv_coordinates': [], 'text': '', 'mesh_resource': '',
            'mesh_file': {'filename': '', 'data': b''}, 'mesh_use_embedded_materials': False}


QOS = {
    '/clock': QosProfile(depth=1, reliability='best_effort'),
    '/diagnostics': [QosProfile(durability='transient_local', depth=5), QosProfile()],
}


def _write(path, msgs, **kwargs):
    enc = {t: cdr_encoder(ty) for t, ty in TYPES.items()}
    with Rosbag2McapWriter(path, **kwargs) as w:
        for topic, typ in TYPES.items():
            w.add_topic(topic, typ, QOS.get(topic))
        for topic, msg, ns in msgs:
            w.write(topic, enc[topic](msg), ns)
    return w


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp('mcap') / 'session.mcap'
    msgs = _messages()
    _write(path, msgs)
    return path, msgs


def test_definition_text_is_rosbag2_concatenation():
    r = DefinitionResolver()
    text = r.definition('sensor_msgs/msg/JointState')
    own = (VENV / 'share/sensor_msgs/msg/JointState.msg').read_text()
    assert text.startswith(own)
    sep = '\n' + '=' * 80 + '\n'
    parts = text.split(sep)
    assert [p.splitlines()[0] for p in parts[1:]] == ['MSG: std_msgs/Header',
                                                      'MSG: builtin_interfaces/Time']
    # every nested type of Marker appears once, depth first in sorted order
    marker = r.definition('visualization_msgs/msg/Marker')
    names = [line[5:] for line in marker.splitlines() if line.startswith('MSG: ')]
    assert len(names) == len(set(names))
    assert names[:4] == ['builtin_interfaces/Duration', 'geometry_msgs/Point',
                         'geometry_msgs/Pose', 'geometry_msgs/Quaternion']
    assert 'visualization_msgs/UVCoordinate' in names
    with pytest.raises(DefinitionNotFoundError):
        r.definition('no_such_msgs/msg/Thing')


@pytest.mark.parametrize('typ', sorted(set(TYPES.values())))
def test_type_hash_matches_rosbags_rihs01(typ):
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    ours = DefinitionResolver().type_hash(typ)
    assert ours.startswith('RIHS01_') and len(ours) == 7 + 64
    assert ours == ts.hash_rihs01(typ)


def test_qos_yaml_is_rosbag2_v9():
    doc = yaml.safe_load(qos_profiles_yaml([QosProfile(depth=3, deadline_ns=1_500_000_000)]))
    assert doc == [{'history': 'keep_last', 'depth': 3, 'reliability': 'reliable',
                    'durability': 'volatile', 'deadline': {'sec': 1, 'nsec': 500_000_000},
                    'lifespan': {'sec': 9223372036, 'nsec': 854775807},
                    'liveliness': 'automatic',
                    'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
                    'avoid_ros_namespace_conventions': False}]
    with pytest.raises(McapWriteError):
        QosProfile(reliability='sometimes')


def test_qos_from_rclpy_profile():
    rclpy_qos = pytest.importorskip('rclpy.qos')
    from rclpy.duration import Duration
    q = rclpy_qos.QoSProfile(depth=7, reliability=rclpy_qos.ReliabilityPolicy.BEST_EFFORT,
                             durability=rclpy_qos.DurabilityPolicy.TRANSIENT_LOCAL,
                             deadline=Duration(seconds=2))
    p = QosProfile.from_rclpy(q)
    assert (p.history, p.depth, p.reliability, p.durability) == (
        'keep_last', 7, 'best_effort', 'transient_local')
    assert p.deadline_ns == 2 * 10**9


def test_rosbags_anyreader_decodes_every_message(session):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    path, msgs = session
    ts = get_typestore(Stores.ROS2_JAZZY)
    got = {}
    with AnyReader([path], default_typestore=ts) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(TYPES)
        for topic, typ in TYPES.items():
            assert conns[topic].msgtype == typ
        qos = conns['/clock'].ext.offered_qos_profiles
        assert len(qos) == 1 and qos[0].depth == 1 and qos[0].reliability.name == 'BEST_EFFORT'
        assert [q.durability.name for q in conns['/diagnostics'].ext.offered_qos_profiles] == [
            'TRANSIENT_LOCAL', 'VOLATILE']
        for conn, t_ns, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    assert sum(len(v) for v in got.values()) == len(msgs)
    axles = [(ns, m) for topic, m, ns in msgs if topic == '/vbi/axles']
    assert [t for t, _ in got['/vbi/axles']] == [ns for ns, _ in axles]
    for (_, ref), (_, dec) in zip(axles, got['/vbi/axles']):
        assert list(dec.name) == ref['name']
        assert dec.position.tolist() == ref['position']
        assert dec.effort.tolist() == ref['effort']
        assert (dec.header.stamp.sec, dec.header.stamp.nanosec) == (
            ref['header']['stamp']['sec'], ref['header']['stamp']['nanosec'])
    shape = got['/vbi/deck/shape'][3][1]
    assert [p.z for p in shape.points] == [-1e-3 * x * (10 - x) for x in range(11)]
    diag = got['/diagnostics'][0][1].status[0]
    assert (diag.level, diag.values[0].key, diag.values[0].value) == (
        1, 'crossing_impact_factor', '1.41')


def test_rosbag2_directory_metadata_reads_in_rosbags(session, tmp_path):
    """The ``rosbag2`` record is a valid metadata.yaml (what ``ros2 bag info`` reads)."""
    from rosbags.rosbag2 import Reader
    path, msgs = session
    rec = Recording(path)
    meta = rec.rosbag2_metadata()
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == len(msgs)
    assert meta['ros_distro'] == 'jazzy'
    bag = tmp_path / 'bag'
    bag.mkdir()
    shutil.copy(path, bag / path.name)
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': meta},
                                                      sort_keys=False))
    with Reader(bag) as reader:
        assert reader.message_count == len(msgs)
        assert reader.duration == msgs[-1][2] - msgs[0][2] + 1
        by_topic = {c.topic: c for c in reader.connections}
        hashes = DefinitionResolver()
        for topic, typ in TYPES.items():
            assert by_topic[topic].digest == hashes.type_hash(typ)
            assert by_topic[topic].msgcount == sum(1 for t, _, _ in msgs if t == topic)
        n = sum(1 for _ in reader.messages())
    assert n == len(msgs)


def test_layout_records(session):
    from mcap.reader import make_reader
    path, msgs = session
    with open(path, 'rb') as f:
        reader = make_reader(f)
        head = reader.get_header()
        summary = reader.get_summary()
        assert head.profile == 'ros2'
        assert all(s.encoding == 'ros2msg' for s in summary.schemas.values())
        assert {s.name for s in summary.schemas.values()} == set(TYPES.values())
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert set(ch.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
        assert all(c.compression == 'zstd' for c in summary.chunk_indexes)
        assert summary.statistics.message_count == len(msgs)
        meta = list(reader.iter_metadata())
        assert [m.name for m in meta] == ['rosbag2']
        assert set(meta[0].metadata) == {'serialized_metadata'}


def _node_reader():
    node = shutil.which('node')
    npm = shutil.which('npm')
    if node is None or npm is None:
        pytest.skip('Node.js/npm not installed: the @mcap/core cross-check needs them')
    need = ['@mcap/core', '@mcap/support', '@foxglove/rosmsg',
            '@foxglove/rosmsg2-serialization']
    if not all((JS_DIR / 'node_modules' / p / 'package.json').is_file() for p in need):
        r = subprocess.run([npm, 'install', '--prefix', str(JS_DIR), '--no-audit', '--no-fund',
                            '--loglevel=error'], capture_output=True, text=True, timeout=300,
                           check=False)
        if r.returncode != 0:
            pytest.fail('npm install of the JS MCAP reader failed:\n' + r.stderr[-2000:])
    return node


def _read_js(path):
    node = _node_reader()
    r = subprocess.run([node, str(JS_DIR / 'read_mcap.mjs'), str(path)], capture_output=True,
                       text=True, timeout=120, check=False)
    return r


def test_foxglove_typescript_reader_decodes_every_message(session):
    path, msgs = session
    r = _read_js(path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out['errors'] == []
    assert out['profile'] == 'ros2'
    assert out['streamDone'] is True
    assert out['statistics']['messageCount'] == len(msgs)
    assert out['streamRecords']['Message'] == len(msgs)
    assert 'serialized_metadata' in out['metadata']['rosbag2']
    for topic, typ in TYPES.items():
        t = out['topics'][topic]
        n = sum(1 for tp, _, _ in msgs if tp == topic)
        assert (t['type'], t['schemaEncoding'], t['messageEncoding']) == (typ, 'ros2msg', 'cdr')
        assert t['count'] == t['decoded'] == n
        assert t['errors'] == 0 and t['trailing'] == 0
        assert t['channelMetadata']['topic_type_hash'] == DefinitionResolver().type_hash(typ)
    axles = [(ns, m) for tp, m, ns in msgs if tp == '/vbi/axles']
    last = out['topics']['/vbi/axles']['samples'][-1]
    assert int(last['logTime']) == axles[-1][0]
    assert last['msg']['position'] == axles[-1][1]['position']
    assert last['msg']['effort'] == axles[-1][1]['effort']
    assert last['msg']['header']['stamp'] == axles[-1][1]['header']['stamp']


def test_foxglove_reader_on_recovered_file(session, tmp_path):
    path, msgs = session
    data = path.read_bytes()
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(data[: len(data) * 2 // 3])
    rep = recover(broken, tmp_path / 'fixed.mcap')
    r = _read_js(tmp_path / 'fixed.mcap')
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out['errors'] == []
    assert out['statistics']['messageCount'] == rep.messages > 0
    assert all(t['errors'] == 0 and t['trailing'] == 0 for t in out['topics'].values())


@pytest.fixture(scope='module')
def chunked(tmp_path_factory):
    """Write a session of 3 s of log time at 200 Hz, in several 0.8 s chunks."""
    msgs = _messages(n=600, dt_ns=5_000_000)
    path = tmp_path_factory.mktemp('chunked') / 'full.mcap'
    _write(path, msgs, flush_thread=False)
    return path, msgs


def test_truncated_file_gives_complete_chunks(chunked, tmp_path):
    path, msgs = chunked
    full = Recording(path)
    assert full.complete and full.report.chunks >= 4
    data = path.read_bytes()
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    # in the middle of the second, the third and the last chunk; in the summary section
    ends = [c.chunk_start_offset + c.chunk_length // 2 for c in (chunks[1], chunks[2],
                                                                 chunks[-1])]
    ends.append(int(len(data) * 0.97))
    assert ends[-2] < chunks[-1].chunk_start_offset + chunks[-1].chunk_length < ends[-1]
    prev = -1
    for i, end in enumerate(ends):
        cut = tmp_path / f'cut{i}.mcap'
        cut.write_bytes(data[:end])
        rec = Recording(cut)
        assert not rec.complete
        assert 'ends' in rec.report.problem
        assert 'NOT complete' in rec.report.describe()
        n = rec.report.messages
        assert prev <= n <= len(msgs)
        if i < 3:  # the last cut only loses part of the summary section
            assert n < len(msgs)
        prev = n
        got = list(rec.messages())
        rep2 = ScanReport(str(cut), cut.stat().st_size)
        streamed = list(stream_messages(cut, report=rep2))  # the same, without keeping them
        assert [m.data for m in streamed] == [m.data for m in rec.messages(time_order=False)]
        assert not rep2.complete and rep2.messages == n and rep2.problem == rec.report.problem
        # what is readable is exactly a prefix in log time of what was written
        ref = sorted(ns for _, _, ns in msgs)[:n]
        assert [m.log_time_ns for m in got] == ref
        fixed = tmp_path / f'fixed{i}.mcap'
        rep = recover(cut, fixed)
        assert rep.messages == n
        again = Recording(fixed)
        assert again.complete and again.report.messages == n
        assert again.rosbag2_metadata()['message_count'] == n
        assert again.rosbag2_metadata()['custom_data']['recovered_from'] == cut.name
        assert [m.data for m in again.messages()] == [m.data for m in got]
    assert prev > 0


def test_damaged_chunk_is_skipped(chunked, tmp_path):
    path, msgs = chunked
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    victim = chunks[1]
    data = bytearray(path.read_bytes())
    mid = victim.chunk_start_offset + victim.chunk_length // 2
    data[mid:mid + 16] = bytes(16)
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    rec = Recording(bad)
    assert rec.report.bad_chunks == 1
    assert not rec.complete and 'damaged chunk' in rec.report.problem
    # the messages of the victim chunk, read from the intact file (counting them by the chunk's
    # time range would count twice a log time that a chunk boundary split)
    from mcap.records import Message
    from mcap.stream_reader import breakup_chunk, StreamReader
    with open(path, 'rb') as f:
        f.seek(victim.chunk_start_offset)
        chunk = next(StreamReader(f, skip_magic=True, emit_chunks=True).records)
    lost = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
    assert 0 < lost < len(msgs)
    assert rec.report.messages == len(msgs) - lost


def test_not_mcap_is_refused(tmp_path):
    p = tmp_path / 'x.mcap'
    p.write_text('topic,value\n1,2\n')
    with pytest.raises(NotMcapError):
        check_mcap(p)
    with pytest.raises(NotMcapError):
        Recording(p)
    with pytest.raises(NotMcapError):
        recover(p, tmp_path / 'y.mcap')
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    with pytest.raises(NotMcapError):
        Recording(empty)


def test_writer_rejects_bad_use(tmp_path):
    w = Rosbag2McapWriter(tmp_path / 'w.mcap', flush_thread=False)
    w.add_topic('/a', 'std_msgs/Float64')
    assert w.add_topic('/a', 'std_msgs/msg/Float64') == w.topics['/a'].channel_id
    with pytest.raises(McapWriteError):
        w.add_topic('/a', 'std_msgs/msg/Int32')
    with pytest.raises(McapWriteError):
        w.add_topic('relative', 'std_msgs/msg/Float64')
    with pytest.raises(McapWriteError):
        w.write('/b', b'\x00\x01\x00\x00', 1)
    with pytest.raises(McapWriteError):
        w.write('/a', {'data': 1.0}, 1)
    with pytest.raises(McapWriteError):
        w.write('/a', b'\x00\x01\x00\x00', -5)
    w.close()
    w.close()  # idempotent
    with pytest.raises(McapWriteError):
        w.write('/a', b'\x00\x01\x00\x00', 1)
    assert Recording(tmp_path / 'w.mcap').complete


def test_time_order_and_playback_schedule(tmp_path):
    enc = cdr_encoder('std_msgs/msg/Float64')
    path = tmp_path / 'o.mcap'
    times = [5, 1, 3, 2, 4]
    with Rosbag2McapWriter(path, flush_interval_s=0.0, flush_thread=False) as w:
        w.add_topic('/v', 'std_msgs/msg/Float64')
        for t in times:
            w.write('/v', enc({'data': float(t)}), t * 10**9)
    rec = Recording(path)
    assert rec.report.chunks == len(times)  # flush_interval 0: one chunk per message
    assert [m.log_time_ns // 10**9 for m in rec.messages()] == sorted(times)
    assert [m.log_time_ns // 10**9 for m in rec.messages(time_order=False)] == times
    sched = list(playback_schedule(rec.messages(), rate=2.0, start_s=1.0))
    assert [round(off, 9) for off, _ in sched] == [0.0, 0.5, 1.0, 1.5]
    dec = rec.decoder('/v')
    assert [dec(m.data).data for _, m in sched] == [2.0, 3.0, 4.0, 5.0]
