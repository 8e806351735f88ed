"""
CSV traffic feeds: the file reader and the parser of records that arrive one at a time.

The format (columns, units, the lane rule) is described in :mod:`vbi_twin.io.traffic`.
"""

from __future__ import annotations

import csv
from typing import Dict, Iterator, List, Mapping, Optional, Sequence

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.records import KMH_MS, TrafficRecord
from vbi_twin.io.feed_lines import (BOM, data_lines, FeedStats, finish, lane_direction,
                                    MAX_LINE, parse_float, parse_float_list, parse_int,
                                    RecordError, Source, TimeOrder)

#: Required columns of the CSV format.
CSV_COLUMNS = ('time_s', 'lane', 'speed_kmh', 'class', 'axle_loads_kN', 'axle_spacings_m')

_REQUIRED = tuple(c.lower() for c in CSV_COLUMNS)


def csv_cells(line: str) -> List[str]:
    """
    Split one CSV line into its cells.

    Raises
    ------
    RecordError
        ``format`` if the line does not split (a line break inside the line).

    """
    try:
        return next(csv.reader([line]), [])
    except csv.Error as exc:
        raise RecordError('format', f'the line does not split into CSV cells ({exc})') from None


def header_problem(cells: Sequence[str]) -> Optional[str]:
    """
    Return what is wrong with a CSV header (None if nothing).

    The header must name every column of :data:`CSV_COLUMNS` (any order and case) and no
    column twice; blank names (e.g. from trailing commas) are ignored.
    """
    names = [c.strip().lower() for c in cells]
    missing = [c for c, low in zip(CSV_COLUMNS, _REQUIRED) if low not in names]
    if missing:
        return 'lacks the column(s) ' + ', '.join(missing)
    seen = set()
    for name in names:
        if name and name in seen:
            return f'names the column {name!r} {names.count(name)} times'
        seen.add(name)
    return None


def read_csv(source: Source, stats: Optional[FeedStats] = None,
             lane_directions: Optional[Mapping[int, int]] = None) -> Iterator[TrafficRecord]:
    """
    Yield the records of a CSV feed (format in :mod:`vbi_twin.io.traffic`).

    Parameters
    ----------
    source : path or iterable of str
        File name, or lines (e.g. an open file).
    stats : FeedStats, optional
        Counters to update.
    lane_directions : mapping of int to int, optional
        Direction of each lane; default odd lanes +1, even lanes -1.

    Raises
    ------
    ConfigError
        If the header (the first data line) lacks a required column or names one twice: the
        whole feed is unusable.

    """
    stats = FeedStats() if stats is None else stats
    order = TimeOrder()
    header: Optional[List[str]] = None
    for number, line in data_lines(source, stats):
        if header is None:
            header = _file_header(number, line)
            stats.skipped += 1
            continue
        try:
            rec = finish(_csv_record(_row(header, csv_cells(line)), number, lane_directions),
                         order)
        except RecordError as exc:
            stats.reject(number, exc.reason, exc.detail)
            continue
        order.accept(rec.time_s)
        stats.accepted += 1
        yield rec


def _file_header(number: int, line: str) -> List[str]:
    """Columns of the header line of a file, or the :class:`ConfigError` of a bad one."""
    shown = line.strip() if len(line) <= 200 else line.strip()[:200] + '...'
    try:
        cells = csv_cells(line)
    except RecordError:
        cells = []
    problem = header_problem(cells) if cells else 'does not split into CSV cells'
    if problem is None:
        return [c.strip().lower() for c in cells]
    hint = ''
    text = line.lstrip()
    if text.startswith('W|') or (text[:1] == 'W' and text[1:3].strip().isdigit()):
        hint = '; it looks like a TMG weight record: use --format tmg or tmg-pipe'
    raise ConfigError(f'feed header (line {number})', shown,
                      f'a CSV header naming each of the columns {", ".join(CSV_COLUMNS)} once'
                      f' (this one {problem}){hint}')


def _row(header: Sequence[str], cells: List[str]) -> Dict[str, str]:
    if len(cells) < len(header):
        cells = cells + [''] * (len(header) - len(cells))
    return dict(zip(header, cells))


def _csv_record(row: Dict[str, str], number: int,
                lane_directions: Optional[Mapping[int, int]]) -> TrafficRecord:
    t = parse_float(row['time_s'], 'time_s')
    lane = parse_int(row['lane'], 'lane')
    speed = parse_float(row['speed_kmh'], 'speed_kmh') * KMH_MS
    vclass = parse_int(row['class'], 'class')
    loads = tuple(w * 1e3 for w in parse_float_list(row['axle_loads_kn'], 'axle_loads_kN'))
    if not loads:
        raise RecordError('missing', 'axle_loads_kN is blank')
    spacings = parse_float_list(row['axle_spacings_m'], 'axle_spacings_m')
    text = row.get('direction', '').strip()
    if text:
        direction = parse_int(text, 'direction')
        if direction not in (1, -1):
            raise RecordError('range', f'direction {direction} (allowed +1 or -1)')
    else:
        d = lane_direction(lane, lane_directions)
        if d is None:
            raise RecordError('lane', f'no direction for lane {lane}')
        direction = d
    return TrafficRecord(t, lane, speed, direction, spacings, loads, vclass, number,
                         row.get('id', '').strip())


class LiveCsvRecords:
    """
    Parse vehicle records that arrive one at a time (a live source, e.g. a ROS 2 topic).

    Each record is one CSV line of the feed format with the columns of ``header`` (default
    :data:`CSV_COLUMNS` in that order, then the optional ``direction`` and ``id``); a line
    that names ``time_s`` is a header and replaces the column order (a header that lacks a
    column or names one twice is rejected, and the order stays).  Records are numbered in
    order of arrival (the "line number" of the log and the counters); bad ones, whatever they
    hold, are counted in ``stats`` and give None, as in :func:`read_csv`: :meth:`parse` does
    not raise.  A leading byte order mark is dropped; a record longer than :data:`MAX_LINE`
    characters is rejected (``size``) without being parsed.
    """

    def __init__(self, stats: Optional[FeedStats] = None,
                 header: Sequence[str] = CSV_COLUMNS + ('direction', 'id'),
                 lane_directions: Optional[Mapping[int, int]] = None) -> None:
        self.stats = FeedStats() if stats is None else stats
        self.header = [c.strip().lower() for c in header]
        self.lane_directions = lane_directions
        self.order = TimeOrder()
        self.number = 0

    def parse(self, line: str) -> Optional[TrafficRecord]:
        """Return the record of one line (None: a header, blank or rejected line)."""
        self.number += 1
        self.stats.lines += 1
        if not isinstance(line, str):
            self.stats.reject(self.number, 'format', f'a {type(line).__name__}, not text')
            return None
        if len(line) > MAX_LINE + 2:
            self.stats.reject(self.number, 'size', f'record of {len(line)} characters (limit '
                                                   f'{MAX_LINE})')
            return None
        line = line.lstrip(BOM).strip()
        if len(line) > MAX_LINE:
            self.stats.reject(self.number, 'size', f'record of {len(line)} characters (limit '
                                                   f'{MAX_LINE})')
            return None
        if not line or line.startswith('#'):
            self.stats.skipped += 1
            return None
        try:
            cells = [c.strip() for c in csv_cells(line)]
            if 'time_s' in (c.lower() for c in cells):
                problem = header_problem(cells)
                if problem is not None:
                    raise RecordError('missing' if 'lacks' in problem else 'format',
                                      f'header {problem}')
                self.header = [c.lower() for c in cells]
                self.stats.skipped += 1
                return None
            row = _row(self.header, cells)
            if any(c not in row for c in _REQUIRED):
                raise RecordError('missing', 'the header lacks a required column')
            rec = finish(_csv_record(row, self.number, self.lane_directions), self.order)
        except RecordError as exc:
            self.stats.reject(self.number, exc.reason, exc.detail)
            return None
        self.order.accept(rec.time_s)
        self.stats.accepted += 1
        return rec
