"""Rewriting what is readable of a broken recording as a finished file."""

from __future__ import annotations

from dataclasses import dataclass
import logging
from pathlib import Path
from typing import Dict

from vbi_twin.io.mcap_rosbag2.definitions import DEFAULT_CHUNK_SIZE, McapWriteError, PathLike
from vbi_twin.io.mcap_rosbag2.reader import Recording
from vbi_twin.io.mcap_rosbag2.scan import ScanReport
from vbi_twin.io.mcap_rosbag2.writer import Rosbag2McapWriter

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class RecoveryReport:
    """Outcome of :func:`recover`."""

    source: ScanReport
    output: str
    messages: int
    topics: Dict[str, int]

    def describe(self) -> str:
        """Summary line for users."""
        return (f'{self.source.describe()}\nwrote {self.messages} messages on '
                f'{len(self.topics)} topics to {self.output}')


def recover(broken: PathLike, fixed: PathLike, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
            compression: str = 'zstd') -> RecoveryReport:
    """
    Rewrite every readable message of a (truncated, damaged or finished) MCAP file.

    The output is a finished file in rosbag2's layout with the original schemas, channel
    metadata, times and bytes, in log-time order, the source's metadata records (other than
    ``rosbag2``) and a ``rosbag2`` metadata record for what was recovered.  A topic whose
    schema is lost (no readable schema record) is left out, with a warning.

    Raises
    ------
    NotMcapError
        ``broken`` is not an MCAP file.
    McapWriteError
        ``fixed`` is the same file as ``broken`` (``cannot write FIXED: it is the input file
        BROKEN``), or writing it fails (``cannot write FIXED: REASON``).

    """
    from vbi_twin.io.outputs import same_file
    src, dst = Path(broken), Path(fixed)
    if same_file(src, dst):
        raise McapWriteError(f'cannot write {dst}: it is the input file {src}')
    rec = Recording(src)
    try:
        return _rewrite(rec, src, dst, chunk_size, compression)
    except OSError as exc:
        raise McapWriteError(f'cannot write {dst}: {exc.strerror or exc}') from None


def _rewrite(rec: 'Recording', src: Path, dst: Path, chunk_size: int,
             compression: str) -> 'RecoveryReport':
    distro = 'jazzy'
    custom: Dict[str, str] = {}
    meta = rec.rosbag2_metadata()
    if isinstance(meta, dict):
        distro = str(meta.get('ros_distro') or distro)
        custom = {str(k): str(v) for k, v in (meta.get('custom_data') or {}).items()}
    custom['recovered_from'] = src.name
    records = {name: rec_md for name, rec_md in rec.report.metadata.items()
               if name != 'rosbag2'}
    with Rosbag2McapWriter(dst, chunk_size=chunk_size, compression=compression,
                           flush_thread=False, flush_interval_s=3600.0, ros_distro=distro,
                           custom_data=custom, metadata=records) as out:
        for info in rec.topics.values():
            try:
                out.add_topic(info.name, info.type, info.offered_qos_profiles,
                              definition=info.definition, type_hash=info.type_hash,
                              schema_encoding=info.schema_encoding or 'ros2msg')
            except McapWriteError as exc:   # a channel whose schema was lost
                _LOG.warning('%s: %s is not recovered: %s', src, info.name, exc)
        n = 0
        kept = out.topics
        for m in rec.messages():
            if m.topic in kept:
                out.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
                n += 1
        counts = {name: t.message_count for name, t in out.topics.items()}
    return RecoveryReport(rec.report, str(dst), n, counts)
