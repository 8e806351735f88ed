"""
Faults of the recording commands: bad output paths, malformed and damaged recordings.

- An output path that is the input recording (same path, a relative path through ``..``, a
  symbolic or a hard link), a directory or a place that cannot be written is refused with
  exit code 2 and one line, before anything is read or written: the recording stays as it was.
- ``to-rrd`` skips and counts a malformed JointState and converts the rest; of a file with
  nothing readable it writes nothing.
- The configuration is stored when a recording opens, so that a recovered recording (one whose
  writer was killed) still has it.
- A damaged MCAP header does not hide the intact chunks behind it.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from vbi_twin import cli
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.io.config_files import dump_yaml, to_dict
from vbi_twin.io.mcap_rosbag2 import (
    McapWriteError, Recording, Rosbag2McapWriter, cdr_encoder, recover)
from vbi_twin.io.resimulate import CONFIG_KEY, METADATA_NAME, stored_config, write_twin_session

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault('AMENT_PREFIX_PATH', str(ROOT / '.venv'))

JS = 'sensor_msgs/msg/JointState'


def small():
    """Return the case study on a coarse mesh with a short free vibration."""
    return with_overrides(VbiConfig(), {'deck.n_elements': 10, 'slab.n_elements': 4,
                                        'solver.free_vibration': 0.2})


@pytest.fixture(scope='module')
def twin(tmp_path_factory):
    """Write a session in the nodes' topics, configuration stored; (path, cfg, messages)."""
    d = tmp_path_factory.mktemp('faults')
    cfg = small()
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    path = d / 'twin.mcap'
    counts = write_twin_session(path, model, res, log_start_ns=10**18,
                                custom_data={CONFIG_KEY: dump_yaml(cfg)})
    return path, cfg, sum(counts.values())


def _one_line(err):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert 'Traceback' not in err
    return lines[0]


def _copy(src, dst):
    dst.write_bytes(src.read_bytes())
    return dst


# --------------------------------------------------------------------------------------------
# 1, 2: output paths
# --------------------------------------------------------------------------------------------

def _aliases(path):
    """Other names of ``path``: itself, through ``..``, a symbolic link, a hard link."""
    d = path.parent
    sym = d / 'sym.mcap'
    sym.symlink_to(path.name)
    hard = d / 'hard.mcap'
    os.link(path, hard)
    return {'same': str(path), 'dotdot': f'{d}/../{d.name}/{path.name}', 'symlink': str(sym),
            'hardlink': str(hard)}


@pytest.mark.parametrize('alias', ['same', 'dotdot', 'symlink', 'hardlink'])
def test_to_rrd_refuses_its_input_as_output(twin, tmp_path, capsys, alias):
    src = _copy(twin[0], tmp_path / 'run.mcap')
    before = src.read_bytes()
    out = _aliases(src)[alias]
    assert cli.main(['to-rrd', str(src), out]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith('vbi-twin: cannot write') and 'is the input file' in line
    assert src.read_bytes() == before


@pytest.mark.parametrize('alias', ['same', 'symlink'])
def test_replay_record_refuses_its_input_as_output(twin, tmp_path, capsys, alias):
    src = _copy(twin[0], tmp_path / 'run.mcap')
    before = src.read_bytes()
    out = _aliases(src)[alias]
    assert cli.main(['replay', str(src), '--resimulate', '--record', out]) == 2
    line = _one_line(capsys.readouterr().err)
    assert 'cannot write' in line and 'is the input file' in line
    assert src.read_bytes() == before


def test_recover_refuses_its_input_as_output(twin, tmp_path, capsys):
    src = _copy(twin[0], tmp_path / 'run.mcap')
    before = src.read_bytes()
    sym = _aliases(src)['symlink']
    assert cli.main(['recover', str(src), sym]) == 2
    assert 'is the input file' in _one_line(capsys.readouterr().err)
    with pytest.raises(McapWriteError, match='is the input file'):
        recover(src, sym)
    assert src.read_bytes() == before


def _bad_outputs(tmp_path):
    d = tmp_path / 'a_dir'
    d.mkdir()
    f = tmp_path / 'a_file'
    f.write_text('x')
    return {'directory': (str(d), 'it is a directory'),
            'under_a_file': (str(f / 'out.x'), 'is not a directory'),
            'proc': ('/proc/vbi_twin_test/out.x', 'cannot write')}


@pytest.mark.parametrize('where', ['directory', 'under_a_file', 'proc'])
def test_outputs_that_cannot_be_written_are_refused_first(twin, tmp_path, capsys, where,
                                                          monkeypatch):
    out, why = _bad_outputs(tmp_path)[where]
    src = str(twin[0])
    # nothing may run before the check: the in-process run and the recording are not touched
    import vbi_twin.core.simulate as sim

    def boom(*a, **k):
        raise AssertionError('work started before the output was checked')

    monkeypatch.setattr(sim, 'simulate', boom)
    monkeypatch.setattr('vbi_twin.io.mcap_rosbag2.Recording.__init__', boom)
    for argv in (['to-rrd', src, out], ['view', '--rrd', out],
                 ['replay', src, '--resimulate', '--record', out]):
        assert cli.main(argv) == 2, argv
        line = _one_line(capsys.readouterr().err)
        assert line.startswith('vbi-twin: cannot write') and why in line, (argv, line)


def test_recover_to_an_unwritable_place_says_cannot_write(twin, capsys):
    out = '/proc/vbi_twin_test.mcap'
    assert cli.main(['recover', str(twin[0]), out]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f'vbi-twin: cannot write {out}: ') and 'cannot read' not in line
    with pytest.raises(McapWriteError, match='cannot write'):
        recover(twin[0], out)


# --------------------------------------------------------------------------------------------
# 3, 4: to-rrd of malformed and unreadable recordings
# --------------------------------------------------------------------------------------------

def _axles_file(path, n=50, bad=(20,)):
    """``/vbi/axles`` at 1 kHz, two axles; the messages ``bad`` carry 3 positions, 2 names."""
    enc = cdr_encoder(JS)
    with Rosbag2McapWriter(path, flush_thread=False) as w:
        w.add_topic('/vbi/axles', JS)
        for k in range(n):
            ns = 10**9 + k * 10**6
            pos = [0.01 * k, 0.01 * k - 4.3] + ([7.0] if k in bad else [])
            w.write('/vbi/axles', enc({
                'header': {'stamp': {'sec': ns // 10**9, 'nanosec': ns % 10**9},
                           'frame_id': 'road'},
                'name': ['hl93/0', 'hl93/1'], 'position': pos, 'velocity': [],
                'effort': [1e5, 2e5]}), ns)
    return path


def test_to_rrd_skips_and_counts_a_malformed_joint_state(tmp_path, capsys):
    from rrd_helpers import read_rrd
    src = _axles_file(tmp_path / 'bad_js.mcap', n=50, bad=(20,))
    out = tmp_path / 'bad_js.rrd'
    rc = cli.main(['to-rrd', str(src), str(out), '--json', '--points-rate', '0'])
    cap = capsys.readouterr()
    assert rc == 0 and 'Traceback' not in cap.err
    info = json.loads(cap.out)
    assert info['malformed'] == 1 and info['decode_errors'] == 0
    assert info['rows']['shapes/axles'] == 49
    assert info['rows']['contact_force/hl93/0'] == 49
    assert '1 malformed messages skipped' in cap.err and '3 positions for 2 names' in cap.err
    d = read_rrd(out)
    assert len(d['/shapes/axles']['t']) == 49
    assert not np.any(np.isclose(d['/shapes/axles']['t'], 0.020, atol=1e-9))


def test_to_rrd_of_an_unreadable_mcap_writes_nothing(tmp_path, capsys):
    rng = np.random.default_rng(7)
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'\x89MCAP0\r\n' + rng.bytes(3000))
    out = tmp_path / 'junk.rrd'
    assert cli.main(['to-rrd', str(junk), str(out)]) == 1
    err = capsys.readouterr().err
    assert 'nothing readable in' in err and 'nothing written' in err
    assert not out.exists()
    text = tmp_path / 'text.mcap'
    text.write_text('not a recording\n')
    assert cli.main(['to-rrd', str(text), str(out)]) == 2
    assert 'not an MCAP file' in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_to_rrd_without_twin_topics_writes_nothing(tmp_path, capsys):
    src = tmp_path / 'other.mcap'
    enc = cdr_encoder('std_msgs/msg/String')
    with Rosbag2McapWriter(src, flush_thread=False) as w:
        w.add_topic('/other', 'std_msgs/msg/String')
        w.write('/other', enc({'data': 'x'}), 10**9)
    out = tmp_path / 'other.rrd'
    assert cli.main(['to-rrd', str(src), str(out)]) == 1
    assert 'none of the topics is a twin topic; nothing written' in capsys.readouterr().err
    assert not out.exists()


# --------------------------------------------------------------------------------------------
# 5: the configuration survives a killed recorder
# --------------------------------------------------------------------------------------------

def test_config_is_written_when_the_recording_opens(twin, tmp_path, capsys):
    path, cfg, _ = twin
    rec = Recording(path)
    assert rec.report.metadata[METADATA_NAME]['config'] == dump_yaml(cfg)
    # a recorder killed after its second chunk: the rosbag2 metadata (at close) is lost
    data = path.read_bytes()
    cut = tmp_path / 'killed.mcap'
    cut.write_bytes(data[: int(len(data) * 0.7)])
    assert Recording(cut).rosbag2_metadata() is None
    fixed = tmp_path / 'recovered.mcap'
    assert cli.main(['recover', str(cut), str(fixed)]) == 0
    got, where = stored_config(Recording(fixed))
    assert got is not None and to_dict(got) == to_dict(cfg)
    capsys.readouterr()
    assert cli.main(['replay', str(fixed), '--resimulate', '--json']) == 0
    cap = capsys.readouterr()
    rep = json.loads(cap.out)
    assert rep['config_stored'] and 'built-in case study' not in cap.err
    assert rep['config_source'].startswith('stored in the recording')


class _FakeNode:
    """What :func:`mcap_sink` uses of a node: its configuration and an empty graph."""

    def __init__(self, cfg):
        self.cfg = cfg

    def get_topic_names_and_types(self):
        return []

    def create_timer(self, *a, **k):
        return object()

    def destroy_timer(self, timer):
        pass


def test_mcap_sink_stores_the_config_at_open(tmp_path):
    from vbi_twin.io.ros_record import mcap_sink
    cfg = small()
    path = tmp_path / 'live.mcap'
    sink = mcap_sink(_FakeNode(cfg), str(path))
    try:
        # the recorder is still running (as if killed now): the record is on disk already
        rec = Recording(path)
        assert not rec.complete
        got, where = stored_config(rec)
        assert got is not None and METADATA_NAME in where
        assert to_dict(got) == to_dict(cfg)
    finally:
        sink.close()
    got, where = stored_config(Recording(path))
    assert got is not None and CONFIG_KEY in where


def test_mcap_sink_refuses_a_directory(tmp_path):
    from vbi_twin.core.errors import ConfigError
    from vbi_twin.io.ros_record import mcap_sink
    from vbi_twin.io.ros_record import rerun_sink
    with pytest.raises(ConfigError, match='it is a directory'):
        mcap_sink(_FakeNode(small()), str(tmp_path))
    (tmp_path / 'd.rrd').mkdir()
    with pytest.raises(ConfigError, match='it is a directory'):
        rerun_sink(_FakeNode(small()), str(tmp_path / 'd.rrd'))


# --------------------------------------------------------------------------------------------
# 6: a damaged header
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize('fill', ['ff', 'zero', 'random'])
def test_damaged_header_hides_no_chunk(twin, tmp_path, capsys, fill):
    path, cfg, n = twin
    data = bytearray(path.read_bytes())
    damage = {'ff': b'\xff' * 32, 'zero': bytes(32),
              'random': np.random.default_rng(3).bytes(32)}[fill]
    data[8:40] = damage
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(bytes(data))
    rec = Recording(broken)
    assert not rec.complete and rec.report.damaged_bytes > 0
    assert rec.report.messages == n
    fixed = tmp_path / 'fixed.mcap'
    assert cli.main(['recover', str(broken), str(fixed), '--json']) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep['messages'] == n and rep['damaged_bytes'] > 0 and rep['problems']
    again = Recording(fixed)
    assert again.complete and again.report.messages == n
    assert stored_config(again)[0] is not None   # the metadata record after the header


def test_damage_between_chunks_is_skipped_and_counted(twin, tmp_path):
    path, cfg, n = twin
    rec = Recording(path)
    data = bytearray(path.read_bytes())
    # the second chunk (the first holds the schemas and channels): find it the way the scan
    # does, then break its length field
    from vbi_twin.io.mcap_rosbag2.scan import _resync
    chunks, pos = [], 8
    while len(chunks) < 2:
        pos = _resync(data, pos + 1, len(data))
        assert pos is not None
        if data[pos] == 0x06:
            chunks.append(pos)
    second = chunks[1]
    data[second + 1:second + 9] = b'\xee' * 8
    broken = tmp_path / 'hole.mcap'
    broken.write_bytes(bytes(data))
    got = Recording(broken)
    assert 0 < got.report.messages < rec.report.messages
    assert got.report.chunks == rec.report.chunks - 1
    assert got.report.damaged_bytes > 0 and 'skipped' in got.report.problem


def test_a_damaged_first_chunk_hides_no_channel_of_the_later_ones(twin, tmp_path):
    path, cfg, n = twin
    rec = Recording(path)
    data = bytearray(path.read_bytes())
    from vbi_twin.io.mcap_rosbag2.scan import _resync
    pos = 8
    while data[pos] != 0x06:
        pos = _resync(data, pos + 1, len(data))
    data[pos + 60:pos + 70] = bytes(10)   # compressed records of the first chunk
    broken = tmp_path / 'first.mcap'
    broken.write_bytes(bytes(data))
    got = Recording(broken)
    assert got.report.bad_chunks == 1 and not got.complete
    assert set(got.topics) == set(rec.topics)
    first_chunk = {m.log_time_ns for m in rec.messages()} - {
        m.log_time_ns for m in got.messages()}
    assert first_chunk and 0 < got.report.messages < rec.report.messages
    fixed = tmp_path / 'first_fixed.mcap'
    assert recover(broken, fixed).messages == got.report.messages
