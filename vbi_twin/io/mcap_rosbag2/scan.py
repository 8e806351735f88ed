"""A sequential, tolerant scan of the records of an MCAP file (truncated or damaged)."""

from __future__ import annotations

from dataclasses import dataclass, field
import logging
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple
import zlib

from vbi_twin.io.mcap_rosbag2.definitions import MCAP_MAGIC, NotMcapError, PathLike

_LOG = logging.getLogger(__name__)


@dataclass
class ScanReport:
    """
    What a tolerant read of an MCAP file found.

    ``complete`` is True for a finished file whose every record and chunk was read; otherwise
    ``problem`` says what stopped the read or was skipped and ``readable_bytes`` how far the
    data was good.
    """

    path: str
    size_bytes: int
    readable_bytes: int = 0
    complete: bool = False
    finished: bool = False
    chunks: int = 0
    bad_chunks: int = 0
    messages: int = 0
    problem: Optional[str] = None
    profile: str = ''
    library: str = ''
    metadata: Dict[str, Dict[str, str]] = field(default_factory=dict)
    t_first_ns: Optional[int] = None
    t_last_ns: Optional[int] = None

    def describe(self) -> str:
        """One paragraph for users: what is readable and what is not."""
        span = ''
        if self.t_first_ns is not None:
            span = (f', log time {self.t_first_ns / 1e9:.3f} .. {self.t_last_ns / 1e9:.3f} s '
                    f'({(self.t_last_ns - self.t_first_ns) / 1e9:.3f} s)')
        head = (f'{self.path}: {self.messages} messages in {self.chunks} chunks readable{span}')
        if self.complete:
            return head + '; the file is complete'
        return (head + f'; NOT complete: {self.problem}; good data ends at byte '
                f'{self.readable_bytes} of {self.size_bytes}'
                + (f'; {self.bad_chunks} damaged chunks skipped' if self.bad_chunks else ''))


def check_mcap(path: PathLike) -> None:
    """
    Raise :class:`NotMcapError` unless ``path`` starts with the MCAP magic.

    Raises
    ------
    NotMcapError
        Not an MCAP file (or too short to be one).
    FileNotFoundError
        No such file.

    """
    with open(path, 'rb') as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise NotMcapError(f'{path} is not an MCAP file (it does not start with the MCAP magic '
                           f'bytes; first bytes {head[:8]!r})')


def _records(path: Path, rep: ScanReport) -> Iterator[Tuple[str, Any]]:
    """
    Read an MCAP file sequentially and tolerantly; yield its schemas, channels and messages.

    Yields ``('schema', Schema)``, ``('channel', Channel)`` and ``('message', (channel_id,
    sequence, log_time, publish_time, data))`` in file order; fills ``rep`` (problem, chunks,
    damaged chunks, readable bytes, header, metadata records, complete).
    """
    from io import BytesIO
    import struct

    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, DataEnd, Header, Message, Metadata, Schema

    size = rep.size_bytes
    with open(path, 'rb') as f:
        f.seek(len(MCAP_MAGIC))
        pos = len(MCAP_MAGIC)
        rep.readable_bytes = pos
        while True:
            head = f.read(9)
            if len(head) < 9:
                rep.problem = ('the file ends before its footer' if not head else
                               f'the file ends inside a record header at byte {pos}')
                break
            opcode, length = struct.unpack('<BQ', head)
            if length > size - pos - 9:
                rep.problem = (f'the file ends inside a record at byte {pos} '
                               f'({size - pos - 9} of {length} bytes present)')
                break
            body = f.read(length)
            stream = ReadDataStream(BytesIO(body))
            out: List[Tuple[str, Any]] = []
            try:
                if opcode == Opcode.CHUNK:
                    try:
                        inner = _chunk_records(body)
                    except Exception as exc:  # noqa: BLE001 - any damage in one chunk
                        rep.bad_chunks += 1
                        rep.problem = f'a damaged chunk at byte {pos} was skipped ({exc})'
                        _LOG.warning('%s: skipping the damaged chunk at byte %d: %s', path,
                                     pos, exc)
                        inner = []
                    else:
                        rep.chunks += 1
                    kinds = {Opcode.MESSAGE: 'message', Opcode.SCHEMA: 'schema',
                             Opcode.CHANNEL: 'channel'}
                    out = [(kinds[k], r) for k, r in inner]
                elif opcode == Opcode.MESSAGE:
                    m = Message.read(stream, length)
                    out = [('message', (m.channel_id, m.sequence, m.log_time, m.publish_time,
                                        m.data))]
                elif opcode == Opcode.SCHEMA:
                    out = [('schema', Schema.read(stream))]
                elif opcode == Opcode.CHANNEL:
                    out = [('channel', Channel.read(stream))]
                elif opcode == Opcode.HEADER:
                    h = Header.read(stream)
                    rep.profile, rep.library = h.profile, h.library
                elif opcode == Opcode.METADATA:
                    md = Metadata.read(stream)
                    rep.metadata[md.name] = dict(md.metadata)
                elif opcode == Opcode.DATA_END:
                    DataEnd.read(stream)
                    rep.finished = True
            except (ValueError, struct.error, UnicodeDecodeError, EOFError) as exc:
                rep.problem = f'a corrupt record (opcode {opcode}) at byte {pos} ({exc})'
                break
            except Exception as exc:  # noqa: BLE001 - mcap's EndOfFile inside a record
                rep.problem = f'a corrupt record (opcode {opcode}) at byte {pos} ({exc})'
                break
            yield from out
            pos += 9 + length
            rep.readable_bytes = pos
            if opcode == Opcode.FOOTER:
                if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    rep.problem = 'the closing magic after the footer is missing'
                else:
                    rep.readable_bytes = size
                break
    if rep.problem is None and not rep.finished:
        rep.problem = 'no data-end record: the writer did not finish the file'
    rep.complete = rep.problem is None and rep.finished


def _chunk_records(body: bytes) -> List[Tuple[int, Any]]:
    """
    Decompress one Chunk record body and split it into its inner records.

    Returns ``(opcode, record)``: messages as ``(channel_id, sequence, log_time, publish_time,
    data)`` tuples, schemas and channels as ``mcap.records`` objects.  Raises ValueError (or the
    decompressor's error) for a chunk that is cut, fails its CRC or does not decompress.
    """
    import struct
    from io import BytesIO

    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, Schema

    _, _, usize, crc, clen = struct.unpack_from('<QQQII', body, 0)
    off = 32 + clen
    comp = body[32:off].decode('utf-8')
    (rlen,) = struct.unpack_from('<Q', body, off)
    off += 8
    recs = body[off:off + rlen]
    if len(recs) != rlen:
        raise ValueError(f'chunk records cut ({len(recs)} of {rlen} bytes)')
    if comp == 'zstd':
        import zstandard
        data = zstandard.ZstdDecompressor().decompress(recs, max_output_size=usize)
    elif comp == 'lz4':
        import lz4.frame
        data = lz4.frame.decompress(recs)
    elif comp == '':
        data = recs
    else:
        raise ValueError(f'unsupported chunk compression {comp!r}')
    if len(data) != usize:
        raise ValueError(f'chunk decompressed to {len(data)} bytes, not {usize}')
    if crc and (zlib.crc32(data) & 0xFFFFFFFF) != crc:
        raise ValueError('chunk CRC mismatch')
    out: List[Tuple[int, Any]] = []
    pos, n = 0, len(data)
    unpack = struct.unpack_from
    while pos < n:
        op, ln = unpack('<BQ', data, pos)
        start = pos + 9
        end = start + ln
        if end > n:
            raise ValueError('a record overruns its chunk')
        if op == Opcode.MESSAGE:
            cid, seq, lt, pt = unpack('<HIQQ', data, start)
            out.append((op, (cid, seq, lt, pt, data[start + 22:end])))
        elif op == Opcode.SCHEMA:
            out.append((op, Schema.read(ReadDataStream(BytesIO(data[start:end])))))
        elif op == Opcode.CHANNEL:
            out.append((op, Channel.read(ReadDataStream(BytesIO(data[start:end])))))
        pos = end
    return out
