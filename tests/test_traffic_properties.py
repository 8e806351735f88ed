"""
Property tests of the traffic feed readers: any input ends as records or counted rejections.

Random lines and files (text, bytes that are not UTF-8, huge fields, byte order marks, random
columns, records built field by field and then damaged) go through ``read_csv``, ``read_tmg``
(fixed width and pipe-delimited), ``LiveCsvRecords.parse`` and ``read_feed``.  The readers may
raise only the documented :class:`ConfigError` of a file-level problem (a CSV header without a
required column or with one twice); every line read is counted exactly once, as accepted,
rejected (with one of the documented reasons) or skipped, and every record yielded passes the
physical limits.
"""

from hypothesis import given, HealthCheck, settings, strategies as st
import pytest

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.traffic import check_record, LIMITS, record_to_vehicle, TrafficRecord
from vbi_twin.io import traffic as tio

HEAD = 'time_s,lane,speed_kmh,class,axle_loads_kN,axle_spacings_m'
# Each example is a whole feed (up to 15 lines, each built from fields of which some are
# damaged) or a whole record: 60 of them read ~500 lines per test, drawn afresh every run.
SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# pieces that make the readers' branches: numbers, separators, line ends, BOMs, marks
PIECES = st.sampled_from([
    '0', '1', '9', '-1', '12.5', '1e999', 'nan', 'inf', '-0', '1_0', '١٢', 'x', ' ', ',', ';',
    '|', '"', '#', 'W', 'W|', '\ufeff', '\r', '\n', '\r\n', '\x00', '\ufffd', 'time_s', 'lane',
    'class', 'speed_kmh', 'axle_loads_kN', 'axle_spacings_m', 'direction', 'id', 'm', 'd',
    '9' * 40, 'W99SYN00151202405140803', '2024', '05', '14', '08'])
TEXT = st.one_of(st.text(max_size=60),
                 st.lists(PIECES, max_size=30).map(''.join),
                 st.builds(lambda a, n: a * n, st.sampled_from(['9', ';', ',', 'x', '|']),
                           st.integers(0, 10_000)))
LINES = st.lists(TEXT, max_size=12)


def _field(draw_ok, bad):
    """Draw a valid field mostly, a damaged one sometimes."""
    return st.one_of(draw_ok, draw_ok, draw_ok, bad)


@st.composite
def csv_record(draw):
    """Build a CSV record column by column, some columns damaged."""
    n = draw(st.integers(1, 22))
    num = st.floats(allow_nan=True, allow_infinity=True, width=32).map(repr)
    loads = ';'.join(draw(st.lists(_field(st.sampled_from(['50', '70.5', '0.9', '4']), TEXT),
                                   min_size=n, max_size=n)))
    spacings = ';'.join(draw(st.lists(_field(st.sampled_from(['1.3', '4.0', '0.3', '31']),
                                             TEXT), min_size=n - 1, max_size=n)))
    cells = [draw(_field(st.sampled_from(['0', '1.5', '20']), num)),
             draw(_field(st.sampled_from(['1', '2', '3']), TEXT)),
             draw(_field(st.sampled_from(['80', '90', '1', '200']), num)),
             draw(_field(st.sampled_from(['2', '5', '9', '13']), TEXT)),
             loads, spacings]
    if draw(st.booleans()):
        cells.append(draw(_field(st.sampled_from(['1', '-1', '']), TEXT)))
    return ','.join(cells)


@st.composite
def tmg_record(draw):
    """Build a TMG weight record (fixed width and pipe) field by field, some fields damaged."""
    n = draw(st.integers(1, 13))
    weights = draw(st.lists(st.integers(0, 99999), min_size=n, max_size=n))
    spacings = draw(st.lists(st.integers(0, 9999), min_size=n - 1, max_size=n - 1))
    gross = sum(weights) + draw(st.sampled_from([0, 0, 1, 1000]))
    head = ['W', '99', 'SYN001', draw(st.sampled_from('135790')), draw(st.sampled_from('12x')),
            '2024', draw(st.sampled_from(['05', '13', '00'])), '14',
            draw(st.sampled_from(['08', '09', '24'])),
            draw(st.sampled_from(['09', '03', '14', ' d', 'xx'])),
            draw(st.sampled_from([' 55', '   ', '  1', '999']))]
    fixed = ''.join(head) + f'{min(gross, 999999):06d}{n:02d}'
    pipe = '|'.join(head[:10] + [head[10].strip(), str(gross), str(n)])
    for i, w in enumerate(weights):
        fixed += f'{w:5d}' + (f'{spacings[i]:4d}' if i < n - 1 else '')
        pipe += f'|{w}' + (f'|{spacings[i]}' if i < n - 1 else '')
    cut = draw(st.integers(0, len(fixed)))
    damage = draw(st.sampled_from(['', '', 'cut', 'insert', 'bom']))
    if damage == 'cut':
        fixed, pipe = fixed[:cut], pipe[:cut]
    elif damage == 'insert':
        extra = draw(TEXT)
        fixed, pipe = fixed[:cut] + extra + fixed[cut:], pipe[:cut] + extra + pipe[cut:]
    elif damage == 'bom':
        fixed, pipe = '\ufeff' + fixed, '\ufeff' + pipe
    return fixed, pipe


def _check_stats(stats, recs):
    assert stats.lines == stats.accepted + stats.total_rejected + stats.skipped
    assert stats.accepted == len(recs)
    assert set(stats.rejected) <= set(tio.REASONS)
    for rec in recs:
        assert check_record(rec) is None
    times = [r.time_s for r in recs]
    assert times == sorted(times)


def _read(reader, lines, **kw):
    stats = tio.FeedStats()
    try:
        recs = list(reader(lines, stats, **kw))
    except ConfigError as exc:
        assert 'feed header' in str(exc)   # the only file-level problem of these readers
        return None
    _check_stats(stats, recs)
    return recs


@SETTINGS
@given(LINES, st.booleans())
def test_csv_reader_never_raises_on_any_lines(lines, with_header):
    _read(tio.read_csv, ([HEAD] if with_header else []) + lines)


@SETTINGS
@given(st.lists(st.one_of(csv_record(), TEXT), max_size=15))
def test_csv_records_with_damaged_columns(lines):
    recs = _read(tio.read_csv, [HEAD + ',direction'] + lines)
    assert recs is not None


@st.composite
def csv_header(draw):
    """Draw the required columns in any order and case, one perhaps dropped, extras added."""
    cols = list(draw(st.permutations(tio.CSV_COLUMNS)))
    if draw(st.booleans()):
        cols.pop(draw(st.integers(0, len(cols) - 1)))
    for extra in draw(st.lists(st.sampled_from(tio.CSV_COLUMNS + ('direction', 'id', 'x', '',
                                                                  ' LANE ')), max_size=3)):
        cols.insert(draw(st.integers(0, len(cols))), extra)
    return [c.upper() if draw(st.booleans()) else c for c in cols]


@SETTINGS
@given(csv_header(), st.lists(csv_record(), max_size=5))
def test_csv_header_is_an_error_or_a_feed(columns, lines):
    names = [c.strip().lower() for c in columns]
    complete = all(c.lower() in names for c in tio.CSV_COLUMNS)
    twice = any(names.count(c) > 1 for c in names if c)
    recs = _read(tio.read_csv, [','.join(columns)] + lines)
    assert (recs is None) == (not complete or twice)


@SETTINGS
@given(st.lists(st.one_of(tmg_record(), st.tuples(TEXT, TEXT)), max_size=15))
def test_tmg_readers_never_raise(pairs):
    fixed = _read(tio.read_tmg, [p[0] for p in pairs], default_speed=20.0)
    pipe = _read(tio.read_tmg, [p[1] for p in pairs], pipe=True)
    assert fixed is not None and pipe is not None


@SETTINGS
@given(st.lists(st.one_of(csv_record(), TEXT, st.just(HEAD), st.just(HEAD + ',lane')),
                max_size=15))
def test_live_parser_never_raises(lines):
    live = tio.LiveCsvRecords()
    recs = [r for r in (live.parse(line) for line in lines) if r is not None]
    assert live.number == len(lines)
    _check_stats(live.stats, recs)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=3000), st.sampled_from(['auto', 'csv', 'tmg', 'tmg-pipe']),
       st.sampled_from([b'', b'\xef\xbb\xbf', HEAD.encode() + b'\n']),
       st.integers(0, 6000))
def test_read_feed_of_any_file(tmp_path_factory, data, fmt, prefix, long_line):
    path = tmp_path_factory.mktemp('feed') / 'feed.txt'
    path.write_bytes(prefix + data + b'\n' + b'7' * long_line + b'\n' + data[::-1])
    stats = tio.FeedStats()
    try:
        recs = list(tio.read_feed(path, fmt, stats))
    except ConfigError as exc:
        assert 'feed header' in str(exc)
        return
    _check_stats(stats, recs)
    if long_line > 4096:        # the documented line limit
        assert stats.rejected['size'] >= 1


@st.composite
def plausible_record(draw):
    """Draw a record anywhere inside the physical limits (bounds included)."""
    def within(name):
        lo, hi = LIMITS[name]
        return st.one_of(st.sampled_from([lo, hi]), st.floats(lo, hi))
    n = draw(st.integers(1, 20))
    return TrafficRecord(draw(within('time')), draw(st.integers(1, 9)), draw(within('speed')),
                         draw(st.sampled_from([1, -1])),
                         draw(st.lists(within('axle_spacing'), min_size=n - 1, max_size=n - 1)),
                         draw(st.lists(within('axle_load'), min_size=n, max_size=n)),
                         draw(st.integers(1, 13)), 1)


@SETTINGS
@given(plausible_record(), st.floats(0.0, 1e4))
def test_every_record_within_the_limits_becomes_a_vehicle(rec, start_gap):
    if check_record(rec) is not None:     # the gross weight or the wheelbase is over
        return
    v = record_to_vehicle(rec, start_gap=start_gap)
    assert len(v.axles) == rec.n_axles
    assert sum(a.mass for a in v.axles) * 9.81 == pytest.approx(rec.gross, rel=1e-9)
