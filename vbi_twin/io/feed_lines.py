"""
Lines, counters and field parsing shared by the traffic feed readers.

The readers (:mod:`vbi_twin.io.feed_csv`, :mod:`vbi_twin.io.feed_tmg`, gathered in
:mod:`vbi_twin.io.traffic`) read their input through :func:`read_lines`, which bounds the memory
a line can take (:data:`MAX_LINE`), drops a UTF-8 byte order mark and never fails on bytes
that are not UTF-8; every line then ends as exactly one of: a record (``accepted``), a counted
rejection with its reason (``rejected``), or a blank, comment, header or marker line
(``skipped``), so that ``lines == accepted + total_rejected + skipped`` at any time.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import logging
import os
from typing import Any, Dict, Iterable, Iterator, Mapping, Optional, Tuple, Union

from vbi_twin.core.errors import VbiError
from vbi_twin.core.records import check_record, TrafficRecord

# every reader logs as the feed module, whichever file holds its code
_LOG = logging.getLogger('vbi_twin.io.traffic')

#: Rejection reasons (meaning in :mod:`vbi_twin.io.traffic`).
REASONS = ('missing', 'format', 'size', 'range', 'axles', 'gross', 'time', 'lane')

#: Longest line (characters, without the line end) a reader parses; a longer one is rejected
#: (``size``) after reading at most this many characters of it.  The longest legitimate record
#: is far shorter: a 13-axle TMG weight record has 147 characters, a 20-axle CSV record with
#: loads and spacings to 0.001 and a 100-character id under 600.
MAX_LINE = 4096

#: Byte order mark (U+FEFF) that spreadsheet programs put in front of "CSV UTF-8" files.
BOM = '\ufeff'

Source = Union[str, os.PathLike, Iterable[str]]


class RecordError(VbiError, ValueError):
    """A record that cannot be used; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f'{reason}: {detail}')


@dataclass
class FeedStats:
    """
    Counters of a feed, updated while the reader runs.

    Attributes
    ----------
    lines : int
        Lines read.
    accepted : int
        Records yielded.
    skipped : int
        Blank, comment and header lines, and TMG dummy-class marker records.
    rejected : Counter
        Rejected records by reason (:data:`REASONS`).
    last_rejection : str
        ``'line N: reason: detail'`` of the latest rejection ('' if none).
    origin : str
        ISO time of t = 0 for TMG feeds (the hour of the first accepted record); '' for CSV.

    """

    lines: int = 0
    accepted: int = 0
    skipped: int = 0
    rejected: Counter = field(default_factory=Counter)
    last_rejection: str = ''
    origin: str = ''

    @property
    def total_rejected(self) -> int:
        """Number of rejected records."""
        return int(sum(self.rejected.values()))

    def reject(self, line: int, reason: str, detail: str) -> None:
        """Count a rejected record and log it with its line number."""
        self.rejected[reason] += 1
        self.last_rejection = f'line {line}: {reason}: {detail}'
        _LOG.warning('feed line %d skipped (%s): %s', line, reason, detail)

    def reasons_text(self) -> str:
        """``'range 3, time 1'``: the rejections by reason ('' if none)."""
        return ', '.join(f'{r} {self.rejected[r]}' for r in REASONS if self.rejected.get(r))

    def as_dict(self) -> Dict[str, Any]:
        """Plain mapping (JSON-able) of the counters."""
        return {'lines': self.lines, 'accepted': self.accepted, 'skipped': self.skipped,
                'rejected': self.total_rejected,
                'rejected_by_reason': {r: int(self.rejected.get(r, 0)) for r in REASONS},
                'last_rejection': self.last_rejection, 'origin': self.origin}


class TimeOrder:
    """Accept records whose times never decrease (equal times are allowed)."""

    def __init__(self) -> None:
        self.last: Optional[float] = None

    def check(self, t: float) -> Optional[str]:
        """Return a rejection detail if ``t`` (s) is earlier than the last accepted time."""
        if self.last is not None and t < self.last:
            return f'time {t:.6g} s is before the previous record ({self.last:.6g} s)'
        return None

    def accept(self, t: float) -> None:
        """Record ``t`` as the latest accepted time."""
        self.last = t


def lane_direction(lane: int, lane_directions: Optional[Mapping[int, int]] = None
                   ) -> Optional[int]:
    """Corridor direction (+1/-1) of a lane: odd +1, even -1, or from the mapping."""
    if lane_directions is not None:
        d = lane_directions.get(lane)
        return d if d in (1, -1) else None
    return 1 if lane % 2 else -1


def _file_lines(path: Union[str, os.PathLike]) -> Iterator[str]:
    """Lines of a file, each cut to ``MAX_LINE + 2`` characters (the rest is read and dropped)."""
    with open(path, encoding='utf-8-sig', errors='replace', newline='') as fh:
        while True:
            line = fh.readline(MAX_LINE + 2)
            if not line:
                return
            if len(line) == MAX_LINE + 2 and not line.endswith(('\n', '\r')):
                rest = line
                while rest and not rest.endswith(('\n', '\r')):
                    rest = fh.readline(65536)
            yield line


def read_lines(source: Source) -> Iterator[str]:
    """
    Yield the lines of a file (by name) or of an iterable of lines.

    A file is read as UTF-8 (a leading byte order mark is dropped, bytes that are not UTF-8
    become U+FFFD) in pieces of at most ``MAX_LINE + 2`` characters, so that a line longer than
    :data:`MAX_LINE` never fills the memory: it is yielded cut (still too long, for the reader
    to reject).  Items of an iterable pass unchanged, except that ``bytes`` are decoded the
    same way and a byte order mark in front of the first item is dropped.
    """
    lines = _file_lines(source) if isinstance(source, (str, os.PathLike)) else iter(source)
    first = True
    for raw in lines:
        if isinstance(raw, (bytes, bytearray)):
            raw = bytes(raw).decode('utf-8', errors='replace')
        elif not isinstance(raw, str):
            raw = str(raw)
        if first:
            raw = raw[1:] if raw.startswith(BOM) else raw
            first = False
        yield raw


def data_lines(source: Source, stats: FeedStats) -> Iterator[Tuple[int, str]]:
    """
    Yield ``(line number, line)`` of the data lines, counting the others.

    Blank and comment lines are counted as skipped; a line longer than :data:`MAX_LINE` is
    rejected (``size``).  The line end is removed.
    """
    for number, raw in enumerate(read_lines(source), 1):
        stats.lines += 1
        line = raw.rstrip('\r\n')
        if len(line) > MAX_LINE:
            stats.reject(number, 'size', f'line longer than {MAX_LINE} characters')
            continue
        if not line.strip() or line.lstrip().startswith('#'):
            stats.skipped += 1
            continue
        yield number, line


#: Longest number field (characters); a longer one is no number a record needs (``format``).
MAX_NUMBER = 30


def _parse_number(text: str, name: str, conv: type, what: str) -> float:
    """Parse a field with ``conv`` (blank: ``missing``, not ``what``: ``format``)."""
    text = text.strip()
    if not text:
        raise RecordError('missing', f'{name} is blank')
    if len(text) > MAX_NUMBER:
        raise RecordError('format', f'{name} = {_short(text)} is not {what} of at most '
                                    f'{MAX_NUMBER} characters')
    try:
        return conv(text)
    except ValueError:
        raise RecordError('format', f'{name} = {_short(text)} is not {what}') from None


def parse_float(text: str, name: str) -> float:
    """Parse a number field (blank: ``missing``, not a number: ``format``)."""
    return _parse_number(text, name, float, 'a number')


def parse_int(text: str, name: str) -> int:
    """Parse an integer field (blank: ``missing``, not an integer: ``format``)."""
    return _parse_number(text, name, int, 'an integer')


def parse_float_list(text: str, name: str) -> Tuple[float, ...]:
    """Parse a ``;``-separated list of numbers (blank: empty)."""
    text = text.strip()
    if not text:
        return ()
    return tuple(parse_float(p, name) for p in text.split(';'))


def _short(text: str, n: int = 40) -> str:
    """``repr`` of a field, cut to about ``n`` characters for the log."""
    return repr(text) if len(text) <= n else repr(text[:n]) + f'... ({len(text)} characters)'


def finish(rec: TrafficRecord, order: TimeOrder) -> TrafficRecord:
    """Check a parsed record's values and time order; raise :class:`RecordError` if bad."""
    bad = check_record(rec)
    if bad is not None:
        raise RecordError(*bad)
    late = order.check(rec.time_s)
    if late is not None:
        raise RecordError('time', late)
    return rec
