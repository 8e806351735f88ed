"""
Bad traffic input ends cleanly.

Oversized lines, byte order marks, duplicate CSV columns, physical limits of a record, bad
options and outputs of ``vbi-twin traffic``, empty results, results that stream, and a live
record source that survives whatever a record holds.
"""

import gc
import json
from pathlib import Path
import tracemalloc
from types import SimpleNamespace
import weakref

import pytest

from vbi_twin import cli
from vbi_twin.commands import traffic as cmd
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.stream import StreamStats
from vbi_twin.core.traffic import check_record, LBF_N, TrafficRecord
from vbi_twin.io import traffic as tio

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / 'config' / 'traffic'
HEAD = 'time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m'
SMALL = ['--config', str(ROOT / 'config' / 'yang2004.yaml'), '--set',
         'solver.free_vibration=0.2', '--set', 'slab.length=3.0']
# fixed-width W record of a class-5 truck: 9000 lb + 12000 lb, 15.0 ft apart, 55 mph, east
HEAD_W = 'W' + '51' + '000123' + '3' + '2' + '2023' + '07' + '14' + '08'   # columns 1-21
TMG5 = HEAD_W + '05' + ' 55' + '021000' + '02' + ' 9000' + ' 150' + '12000'
PIPE5 = 'W|51|000123|3|2|2023|07|14|08|05|55|021000|02|9000|150|12000'


def _counts_add_up(st):
    return st.lines == st.accepted + st.total_rejected + st.skipped


# 1. one oversized record -------------------------------------------------------------------

def test_a_megabyte_csv_line_is_rejected_as_size_in_a_file_and_in_lines(tmp_path):
    big = '1.0,1,80,9,' + ';'.join(['50'] * 200_000) + ',4.0'
    lines = [HEAD, '0.0,1,80,9,50;70,4.0', big, '2.0,1,80,9,50;70,4.0']
    path = tmp_path / 'feed.csv'
    path.write_text('\n'.join(lines) + '\n')
    for source in (path, lines):
        stats = tio.FeedStats()
        recs = list(tio.read_csv(source, stats))
        assert [r.line for r in recs] == [2, 4]
        assert stats.rejected == {'size': 1} and _counts_add_up(stats)
        assert stats.last_rejection.startswith('line 3: size')


def test_a_long_line_does_not_fill_the_memory(tmp_path):
    path = tmp_path / 'one_line.csv'
    with open(path, 'w') as fh:
        fh.write(HEAD + '\n')
        for _ in range(200):                                # 20 MB without a line end
            fh.write('9' * 100_000)
        fh.write('\n0.0,1,80,9,50;70,4.0\n')
    stats = tio.FeedStats()
    tracemalloc.start()
    try:
        recs = list(tio.read_feed(path, 'auto', stats))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(recs) == 1 and stats.rejected == {'size': 1} and stats.lines == 3
    assert peak < 2e6


@pytest.mark.parametrize('fmt, good', [('tmg', TMG5), ('tmg-pipe', PIPE5)])
def test_a_megabyte_tmg_line_is_rejected_as_size(fmt, good):
    stats = tio.FeedStats()
    big = good + ' ' * 10 + 'x' * 1_000_000
    recs = list(tio.read_feed([good, big, good], fmt, stats))
    assert [r.line for r in recs] == [1, 3] and stats.rejected == {'size': 1}


def test_live_parser_rejects_a_megabyte_record_and_goes_on():
    live = tio.LiveCsvRecords()
    big = '1.0,1,80,9,50;70,' + '4' * 1_000_000
    assert live.parse(big) is None
    assert live.parse('2.0,1,80,9,50;70,4.0').line == 2
    assert live.parse('3.0,1,80,9,50;70,4.0\n4.0,1,80,9,50;70,4.0') is None  # two lines
    assert live.parse('5.0,1,80,9,' + '5' * 3000 + ',4.0') is None            # huge number
    assert live.stats.rejected == {'size': 1, 'format': 2}
    assert _counts_add_up(live.stats)


def test_cli_survives_a_megabyte_line(tmp_path, capsys):
    path = tmp_path / 'feed.csv'
    path.write_text(f'{HEAD}\n0.0,1,90,5,30;55,4.5\n1.0,1,90,5,{"3" * 1_000_000},4.5\n')
    assert cli.main(['traffic', str(path)] + SMALL) == 0
    out = capsys.readouterr().out
    assert '1 records accepted, 1 rejected (size 1)' in out


class _Node:
    """The few node members a TrafficSource uses, without ROS."""

    def __init__(self):
        self.k = 0
        self.warnings = []
        self.callbacks = []

    def create_publisher(self, *args):
        return SimpleNamespace(publish=lambda msg: None)

    def create_subscription(self, msg_type, topic, callback, qos):
        self.callbacks.append(callback)

    def get_logger(self):
        return SimpleNamespace(warning=self.warnings.append, info=lambda *a: None,
                               error=self.warnings.append, debug=lambda *a: None)


@pytest.fixture
def live_source():
    from vbi_twin.core.config import VbiConfig
    from vbi_twin.core.model import build_model
    from vbi_twin.core.slots import slot_vehicles
    from vbi_twin.io.config_files import load_config
    from vbi_twin.nodes.traffic_source import TrafficSource
    base = load_config(str(ROOT / 'config' / 'yang2004.yaml'))
    cfg = VbiConfig(deck=base.deck, slab=base.slab, soil=base.soil, profile=base.profile,
                    solver=base.solver, vehicles=slot_vehicles(2, 5))
    node = _Node()
    src = TrafficSource(node, build_model(cfg), {
        'traffic_start_gap': 5.0, 'traffic_file': '', 'traffic_format': 'auto',
        'traffic_topic': '/vbi/traffic/records'}, 1, lambda: node.k)
    return node, src


def test_live_source_survives_anything_parse_or_the_rule_raises(live_source, monkeypatch):
    from vbi_twin.protocol import traffic_feed
    node, src = live_source
    (callback,) = node.callbacks
    callback(SimpleNamespace(data='1.0,1,80,9,' + '5' * 1_000_000 + ',4.0'))   # 1 MB
    callback(SimpleNamespace(data='2.0,1,80,5,30;55,4.5'))                    # good
    assert src.feed.stats.rejected == {'size': 1} and src.feed.stats.accepted == 1

    def broken_rule(*args, **kw):
        raise RuntimeError('rule failed')
    monkeypatch.setattr(traffic_feed, 'record_to_vehicle', broken_rule)
    callback(SimpleNamespace(data='3.0,1,80,5,30;55,4.5'))
    assert src.feed.unusable == 1 and 'record 3' in node.warnings[-1]

    def broken_parse(line):
        src.feed.live.number += 1
        src.feed.live.stats.lines += 1
        raise MemoryError('parse failed')
    monkeypatch.setattr(src.feed.live, 'parse', broken_parse)
    callback(SimpleNamespace(data='4.0,1,80,5,30;55,4.5'))
    assert src.feed.stats.rejected == {'size': 1, 'format': 1}
    assert 'record 4' in node.warnings[-1] and 'parse failed' in node.warnings[-1]
    assert src.rejected == 3 and _counts_add_up(src.feed.stats)


# 2. byte order mark ------------------------------------------------------------------------

@pytest.mark.parametrize('name, fmt', [('sample_wim.csv', 'csv'), ('sample_tmg_w.txt', 'tmg'),
                                       ('sample_tmg_w_pipe.txt', 'tmg-pipe')])
def test_a_byte_order_mark_is_read(tmp_path, name, fmt):
    path = tmp_path / name
    path.write_bytes(b'\xef\xbb\xbf' + (SAMPLES / name).read_bytes())
    assert tio.detect_file_format(path) == fmt
    plain, bom = tio.FeedStats(), tio.FeedStats()
    assert list(tio.read_feed(path, 'auto', bom)) == list(tio.read_feed(SAMPLES / name,
                                                                        'auto', plain))
    assert bom.as_dict() == plain.as_dict() and bom.accepted == 30
    lines = (SAMPLES / name).read_text().splitlines()
    assert tio.detect_format(['\ufeff' + lines[0]] + lines[1:]) == fmt


def test_a_bom_first_data_line_and_a_tmg_feed_read_as_csv():
    assert next(tio.read_csv(['\ufeff' + HEAD, '0,1,80,9,50;70,4'])).line == 2
    assert next(tio.read_tmg(['\ufeff' + TMG5])).vehicle_class == 5
    with pytest.raises(ConfigError, match='looks like a TMG weight record'):
        list(tio.read_csv([TMG5]))
    stats = tio.FeedStats()
    list(tio.read_tmg([HEAD, '0,1,80,9,50;70,4', PIPE5, TMG5 + '|'], stats))
    assert stats.total_rejected == 4 and 'TMG' in stats.last_rejection
    assert 'CSV' not in stats.last_rejection and 'column' not in stats.last_rejection


def test_cli_reads_a_tmg_feed_with_a_bom(tmp_path, capsys):
    path = tmp_path / 'feed.txt'
    path.write_bytes(b'\xef\xbb\xbf' + (TMG5 + '\n').encode())
    assert cli.main(['traffic', str(path)] + SMALL) == 0
    assert 'feed.txt (tmg): 1 records accepted, 0 rejected' in capsys.readouterr().out


# 3. duplicate CSV column -------------------------------------------------------------------

def test_a_duplicate_csv_column_is_an_error(tmp_path, capsys):
    with pytest.raises(ConfigError, match="'lane' 2 times"):
        list(tio.read_csv([HEAD + ',Lane', '0,1,80,9,50;70,4,2']))
    assert len(list(tio.read_csv([HEAD + ',,', '0,1,80,9,50;70,4,,']))) == 1  # blank names
    live = tio.LiveCsvRecords()
    assert live.parse(HEAD + ',class') is None and live.stats.rejected == {'format': 1}
    path = tmp_path / 'dup.csv'
    path.write_text(HEAD + ',speed_kmh\n0,1,80,9,50;70,4,90\n')
    assert cli.main(['traffic', str(path)] + SMALL) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and "'speed_kmh' 2 times" in err


# 4. options of vbi-twin traffic ------------------------------------------------------------

@pytest.mark.parametrize('option, value', [
    ('--start-gap', '-10'), ('--start-gap', 'nan'), ('--start-gap', 'inf'),
    ('--limit', '0'), ('--limit', '-3'), ('--flag-above', 'nan'), ('--flag-above', '-1'),
    ('--flag-above', 'inf'), ('--headway', '0'), ('--headway', 'nan'), ('--headway', '4000'),
    ('--default-speed-kmh', '0'), ('--default-speed-kmh', 'nan'),
    ('--default-speed-kmh', '500')])
def test_bad_option_values_exit_2_before_the_run(option, value, capsys, monkeypatch):
    monkeypatch.setattr(cmd, 'TrafficStream', None)   # the run would fail if it started
    code = cli.main(['traffic', str(SAMPLES / 'sample_wim.csv'), option, value] + SMALL)
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and option in err


# 5. physical limits of a record ------------------------------------------------------------

def _rec(loads, spacings, vclass=9, speed=25.0):
    return TrafficRecord(0.0, 1, speed, 1, spacings, loads, vclass, 1)


@pytest.mark.parametrize('loads, spacings, vclass', [
    ((0.9e3, 1.2e3), (1.4,), 1),                 # motorcycle with rider, 2 axles
    ((5.0e3, 4.5e3), (2.7,), 2),                 # passenger car
    ((7.0e3, 9.0e3), (3.6,), 3),                 # pickup
    ((53e3, 76e3, 76e3, 76e3, 76e3), (5.2, 1.3, 9.6, 1.2), 9),   # legal class 9 (80 kips)
    ((60e3,) + (200e3,) * 6, (4.0, 1.4, 1.4, 6.0, 1.4, 1.4), 13),  # heavy permit load
])
def test_real_vehicles_of_every_kind_pass_the_limits(loads, spacings, vclass):
    assert check_record(_rec(loads, spacings, vclass)) is None


@pytest.mark.parametrize('loads, spacings, what', [
    ((1 * LBF_N, 2 * LBF_N, 3 * LBF_N), (1.2, 1.2), 'axle 1 load'),
    ((0.4e3, 0.4e3), (1.4,), 'axle 1 load'),
    ((50e3, 350e3), (4.0,), 'axle 2 load'),
    ((290e3,) * 7, (1.5,) * 6, 'gross weight'),
    ((0.6e3,), (), 'gross weight'),
    ((50e3, 70e3), (0.4,), 'spacing 1-2'),
    ((50e3, 70e3), (31.0,), 'spacing 1-2'),
    ((20e3,) * 4, (25.0, 25.0, 25.0), 'wheelbase'),
])
def test_impossible_records_are_range(loads, spacings, what):
    reason, detail = check_record(_rec(loads, spacings))
    assert reason == 'range' and detail.startswith(what) and 'allowed' in detail


def test_tmg_axles_of_a_few_pounds_are_rejected():
    light = HEAD_W + '02' + ' 55' + '000006' + '03' + '    1' + '  40' + '    2' + '  40' + \
        '    3'
    stats = tio.FeedStats()
    assert list(tio.read_tmg([light, TMG5], stats))[0].line == 2
    assert stats.rejected == {'range': 1} and 'axle 1 load' in stats.last_rejection


# 6.-8. outputs, streaming and exit codes of vbi-twin traffic ------------------------------

class _Row(dict):
    """A result row that can be watched with a weak reference."""


class _FakeStream:
    """Stand-in for TrafficStream: ``n`` crossings; watches what the command keeps and prints."""

    made = []

    def __init__(self, cfg, vehicles, engine, limit, capsys, n=5):
        self.vehicles, self.n, self.capsys = vehicles, n, capsys
        self.stats = StreamStats()
        self.bridge = SimpleNamespace(t=1.0)
        self.warnings = []
        self.kept, self.printed, self.chunks, self.refs = [], [], [], []
        _FakeStream.made.append(self)

    def __iter__(self):
        for _ in self.vehicles:          # consume the feed as the real stream does
            self.stats.admitted += 1
        for i in range(self.n):
            gc.collect()
            # rows older than the last one, still referenced by someone
            self.kept.append(sum(r() is not None for r in self.refs[:-1]))
            self.chunks.append(self.capsys.readouterr().out)
            self.printed.append(''.join(self.chunks).count('"index"')
                                + ''.join(self.chunks).count('crossing '))
            row = _Row(index=i, impact_factor=1.1 + i, vehicles='a')
            self.refs.append(weakref.ref(row))
            yield SimpleNamespace(index=i, t_start=0.0, t_end=1.0, impact_factor=1.1,
                                  impact_factor_moment=1.1, deck_midspan_min_m=-1e-3,
                                  vehicles=['a'], exceeds_limit=False,
                                  exceeds_limit_moment=False, as_row=lambda r=row: r)
            del row
            self.stats.crossings += 1


@pytest.mark.parametrize('json_out', [False, True])
def test_results_stream_and_are_not_kept(json_out, capsys, monkeypatch):
    _FakeStream.made.clear()
    monkeypatch.setattr(cmd, 'TrafficStream',
                        lambda *a, **kw: _FakeStream(*a, **kw, capsys=capsys))
    args = ['traffic', str(SAMPLES / 'sample_wim.csv')] + SMALL
    args += ['--json'] if json_out else []
    assert cli.main(args) == 0
    (stream,) = _FakeStream.made
    assert stream.kept == [0, 0, 0, 0, 0]           # the command holds no earlier row
    assert stream.printed == [0, 1, 2, 3, 4]        # each row printed before the next comes
    out = ''.join(stream.chunks) + capsys.readouterr().out
    if json_out:
        doc = json.loads(out)
        assert [r['index'] for r in doc['results']] == [0, 1, 2, 3, 4]
        assert doc['crossings'] == 5 and doc['feed_stats']['accepted'] == 30
    else:
        assert out.count('crossing ') == 5 and '5 crossings of 30 vehicles' in out


@pytest.mark.parametrize('where', ['file', 'under_file', 'proc'])
def test_out_that_cannot_be_written_exits_2_before_the_run(tmp_path, where, capsys,
                                                           monkeypatch):
    (tmp_path / 'f').write_text('x')
    out = {'file': tmp_path / 'f', 'under_file': tmp_path / 'f' / 'sub',
           'proc': Path('/proc/vbi_twin_out')}[where]
    monkeypatch.setattr(cmd, 'TrafficStream', None)
    code = cli.main(['traffic', str(SAMPLES / 'sample_wim.csv'), '--out', str(out)] + SMALL)
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and str(out) in err


def test_out_with_a_directory_where_a_file_goes_exits_2(tmp_path, capsys, monkeypatch):
    (tmp_path / 'traffic_stats.json').mkdir()
    monkeypatch.setattr(cmd, 'TrafficStream', None)
    code = cli.main(['traffic', str(SAMPLES / 'sample_wim.csv'), '--out', str(tmp_path)]
                    + SMALL)
    assert code == 2 and 'traffic_stats.json' in capsys.readouterr().err


def test_every_record_rejected_is_exit_1_with_the_reason(tmp_path, capsys):
    path = tmp_path / 'light.csv'
    path.write_text(HEAD + '\n' + ''.join(f'{i},1,80,2,0.004;0.009,2.7\n' for i in range(12)))
    assert cli.main(['traffic', str(path)] + SMALL) == 1
    cap = capsys.readouterr()
    assert 'no usable vehicle in the feed: 12 records rejected (range 12;' in cap.err
    assert cap.err.count('\n') == 1 and '0 crossings' in cap.out
    assert cli.main(['traffic', str(path), '--start-gap', '20000'] + SMALL) == 2


def test_a_feed_without_records_exits_2(tmp_path, capsys):
    empty = tmp_path / 'empty.csv'
    empty.write_text('# nothing\n' + HEAD + '\n\n')
    assert cli.main(['traffic', str(empty)] + SMALL) == 2
    err = capsys.readouterr().err
    assert 'at least one record' in err and err.count('\n') == 1


def test_no_traceback_reaches_the_shell_for_a_binary_feed(tmp_path, capsys):
    path = tmp_path / 'noise.bin'
    path.write_bytes(bytes(range(256)) * 50 + b'\n' + b'\xff\xfe' * 4000)
    code = cli.main(['traffic', str(path)] + SMALL)
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and 'feed header' in err
