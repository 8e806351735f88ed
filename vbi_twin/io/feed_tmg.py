"""
FHWA TMG weight-record feeds ("W" records), fixed width and pipe-delimited.

The field table, the units and the assumptions (speed, time within the hour, direction) are
described in :mod:`vbi_twin.io.traffic`.  Every message of this reader names the TMG fields
(and, for the fixed-width record, their 1-based columns).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
import math
from typing import Iterator, Mapping, Optional, Tuple

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.records import FT_M, LBF_N, MPH_MS, TrafficRecord
from vbi_twin.io.feed_lines import (data_lines, FeedStats, finish, parse_float, parse_int,
                                    RecordError, Source, TimeOrder)

#: Default TMG direction-of-travel codes to corridor direction.
TMG_DIRECTIONS = {1: 1, 2: 1, 3: 1, 4: 1, 5: -1, 6: -1, 7: -1, 8: -1}

#: Default time (s) between consecutive TMG records of one hour.
TMG_HEADWAY = 3.6


@dataclass(frozen=True)
class TmgFields:
    """The raw text fields of one TMG weight record (before unit conversion)."""

    record_type: str
    state: str
    station: str
    direction: str
    lane: str
    year: str
    month: str
    day: str
    hour: str
    vehicle_class: str
    open: str
    gross: str
    n_axles: str
    weights: Tuple[str, ...]
    spacings: Tuple[str, ...]


def _record_type(first: str) -> None:
    if first != 'W':
        raise RecordError('format', f'TMG record type (field 1) is {first[:10]!r}, expected W '
                                    '(a weight record)')


def tmg_fixed_fields(line: str) -> TmgFields:
    """
    Split a fixed-width TMG weight record into its fields (column table in the module doc).

    Raises
    ------
    RecordError
        If the record is not a W record, is too short for its axles or has data after them.

    """
    _record_type(line[:1])
    if '|' in line:
        raise RecordError('format', 'a pipe-delimited TMG record in a fixed-width feed '
                                    '(use the tmg-pipe format)')
    if len(line) < 34:
        raise RecordError('missing', f'TMG record has {len(line)} characters, the fields up '
                                     'to the number of axles (columns 33-34) need 34')
    n = parse_int(line[32:34], 'TMG number of axles (columns 33-34)')
    if not 1 <= n <= 13:
        raise RecordError('range', f'TMG number of axles {n} (allowed 1..13)')
    need = 30 + 9 * n
    body = line.rstrip()
    if len(body) < need:
        raise RecordError('missing', f'{n} axles need a TMG record of {need} characters, this '
                                     f'one has {len(body)}')
    if body[need:].strip():
        raise RecordError('axles', f'data after the {n} declared axles (column {need + 1} on)')
    weights = tuple(line[34 + 9 * i:39 + 9 * i] for i in range(n))
    spacings = tuple(line[39 + 9 * i:43 + 9 * i] for i in range(n - 1))
    return TmgFields(line[0], line[1:3], line[3:9], line[9:10], line[10:11], line[11:15],
                     line[15:17], line[17:19], line[19:21], line[21:23], line[23:26],
                     line[26:32], line[32:34], weights, spacings)


def tmg_pipe_fields(line: str) -> TmgFields:
    """
    Split a pipe-delimited TMG weight record into its fields.

    Raises
    ------
    RecordError
        If the record is not a W record or its axle fields do not match its axle count.

    """
    parts = [p.strip() for p in line.split('|')]
    _record_type(parts[0])
    if len(parts) < 13:
        raise RecordError('missing', f'TMG record has {len(parts)} fields, the fields up to the'
                                     ' number of axles (field 13) need 13')
    n = parse_int(parts[12], 'TMG number of axles (field 13)')
    if not 1 <= n <= 13:
        raise RecordError('range', f'TMG number of axles {n} (allowed 1..13)')
    need = 12 + 2 * n
    if len(parts) < need:
        raise RecordError('missing', f'{n} axles need {need} TMG fields, the record has '
                                     f'{len(parts)}')
    if any(parts[need:]):
        raise RecordError('axles', f'data after the {n} declared axles (field {need + 1} on)')
    axle = parts[13:need]
    return TmgFields(*parts[:13], tuple(axle[0::2]), tuple(axle[1::2]))


class _TmgClock:
    """Times of TMG records: hour of the record plus ``k * headway`` within the hour."""

    def __init__(self, headway: float, stats: FeedStats) -> None:
        self.headway = headway
        self.stats = stats
        self.origin: Optional[datetime] = None
        self.hour: Optional[datetime] = None
        self.k = 0

    def time(self, hour: datetime) -> Tuple[float, int]:
        """Return ``(time_s, k)`` for the next record of ``hour`` (not yet committed)."""
        origin = self.origin if self.origin is not None else hour
        if self.hour is not None and hour < self.hour:
            raise RecordError('time', f'hour {hour.isoformat()} is before the previous record'
                                      f' ({self.hour.isoformat()})')
        k = self.k if hour == self.hour else 0
        if k * self.headway >= 3600.0:
            raise RecordError('range', f'record {k + 1} of hour {hour.isoformat()} falls past the'
                                       f' hour at a headway of {self.headway:g} s')
        return (hour - origin).total_seconds() + k * self.headway, k

    def commit(self, hour: datetime, k: int) -> None:
        if self.origin is None:
            self.origin = hour
            self.stats.origin = hour.isoformat()
        self.hour = hour
        self.k = k + 1


def read_tmg(source: Source, stats: Optional[FeedStats] = None, *, pipe: bool = False,
             headway: float = TMG_HEADWAY, default_speed: Optional[float] = None,
             speed_field: Optional[str] = 'open_mph',
             direction_codes: Optional[Mapping[int, int]] = None) -> Iterator[TrafficRecord]:
    """
    Yield the records of an FHWA TMG weight-record feed (format in :mod:`vbi_twin.io.traffic`).

    Parameters
    ----------
    source : path or iterable of str
        File name, or lines.
    stats : FeedStats, optional
        Counters to update.
    pipe : bool
        Pipe-delimited records instead of fixed width.
    headway : float
        Time (s) between consecutive records of one hour.
    default_speed : float, optional
        Speed (m/s) of records without one.
    speed_field : str or None
        ``'open_mph'``: speed in mph from the open field; None: always ``default_speed``.
    direction_codes : mapping of int to int, optional
        Corridor direction of each direction-of-travel code; default :data:`TMG_DIRECTIONS`.

    Raises
    ------
    ConfigError
        For unusable options.

    """
    if not (math.isfinite(headway) and 0.0 < headway <= 3600.0):
        raise ConfigError('headway', headway, 'a time in (0, 3600] s')
    if speed_field not in ('open_mph', None):
        raise ConfigError('speed_field', speed_field, "'open_mph' or None")
    if default_speed is not None and not (math.isfinite(default_speed) and default_speed > 0):
        raise ConfigError('default_speed', default_speed, 'a speed > 0 m/s')
    if speed_field is None and default_speed is None:
        raise ConfigError('default_speed', None, 'a speed when speed_field is None')
    stats = FeedStats() if stats is None else stats
    codes = TMG_DIRECTIONS if direction_codes is None else direction_codes
    clock = _TmgClock(headway, stats)
    order = TimeOrder()
    split = tmg_pipe_fields if pipe else tmg_fixed_fields
    for number, line in data_lines(source, stats):
        cls = (line.split('|')[9:10] or [''])[0] if pipe else line[21:23]
        if line[:1] == 'W' and cls.strip().lower() in ('m', 'd'):
            stats.skipped += 1  # dummy class: an hour with missing / no weight data
            continue
        try:
            f = split(line)
            rec, hour, k = _tmg_record(f, number, clock, codes, default_speed, speed_field)
            rec = finish(rec, order)
        except RecordError as exc:
            stats.reject(number, exc.reason, exc.detail)
            continue
        clock.commit(hour, k)
        order.accept(rec.time_s)
        stats.accepted += 1
        yield rec


def _tmg_record(f: TmgFields, number: int, clock: _TmgClock, codes: Mapping[int, int],
                default_speed: Optional[float], speed_field: Optional[str]
                ) -> Tuple[TrafficRecord, datetime, int]:
    code = parse_int(f.direction, 'TMG direction of travel code')
    direction = codes.get(code)
    if direction not in (1, -1):
        raise RecordError('lane', f'TMG direction of travel code {code} has no corridor '
                                  'direction')
    lane = parse_int(f.lane, 'TMG lane of travel')
    try:
        hour = datetime(parse_int(f.year, 'TMG year'), parse_int(f.month, 'TMG month'),
                        parse_int(f.day, 'TMG day'), parse_int(f.hour, 'TMG hour'))
    except (ValueError, OverflowError) as exc:
        if isinstance(exc, RecordError):
            raise
        raise RecordError('range', f'TMG date {f.year[:10]}-{f.month[:10]}-{f.day[:10]} hour '
                                   f'{f.hour[:10]}: {exc}') from None
    vclass = parse_int(f.vehicle_class, 'TMG vehicle class')
    if speed_field == 'open_mph' and f.open.strip():
        speed = parse_float(f.open, 'TMG open field (speed, mph)') * MPH_MS
    elif default_speed is not None:
        speed = default_speed
    else:
        raise RecordError('missing', 'no speed (TMG open field blank and no default speed)')
    gross = parse_int(f.gross, 'TMG total weight of vehicle')
    weights = [parse_int(w, f'TMG axle {i + 1} weight') for i, w in enumerate(f.weights)]
    spacings = [parse_int(s, f'TMG axle {i + 1}-{i + 2} spacing')
                for i, s in enumerate(f.spacings)]
    n = len(weights)
    if abs(sum(weights) - gross) > n:
        raise RecordError('gross', f'TMG total weight {gross} lb but the axle weights sum to '
                                   f'{sum(weights)} lb')
    t, k = clock.time(hour)
    rec = TrafficRecord(t, lane, speed, direction, tuple(0.1 * FT_M * s for s in spacings),
                        tuple(LBF_N * w for w in weights), vclass, number)
    return rec, hour, k
