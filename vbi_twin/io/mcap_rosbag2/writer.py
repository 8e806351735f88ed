"""The crash-safe writer of MCAP files in rosbag2's layout (see the package notes)."""

from __future__ import annotations

import logging
import os
from pathlib import Path
import threading
import time
from typing import Any, Callable, Dict, Mapping, Optional, Tuple

from vbi_twin.io.mcap_rosbag2.definitions import (
    DEFAULT_CHUNK_SIZE, ROSBAG2_METADATA_VERSION, DefinitionResolver, McapWriteError, PathLike,
    default_resolver, full_type_name, TopicInfo)
from vbi_twin.io.mcap_rosbag2.qos import QosLike, _qos_from_yaml, _yaml, qos_profiles_yaml

_LOG = logging.getLogger(__name__)

#: Fraction of ``flush_interval_s`` after which the open chunk is closed.
_CHUNK_AGE_FRACTION = 0.8
#: Period of the background flush check, as a fraction of ``flush_interval_s``.
_POLL_FRACTION = 0.1


def _library_id() -> str:
    try:
        from importlib.metadata import version
        return f'vbi_twin {version("vbi_twin")}; mcap {version("mcap")}'
    except Exception:  # noqa: BLE001 - a version lookup must never stop a recording
        return 'vbi_twin'


class Rosbag2McapWriter:
    """
    Writes one MCAP file in rosbag2's layout, safe against a killed process.

    Parameters
    ----------
    path : path
        Output file (created or truncated; parent directories are made).
    chunk_size : int
        Uncompressed chunk size (bytes) at which a chunk is closed.
    compression : {'zstd', 'lz4', 'none'}
        Chunk compression (default zstd).
    flush_interval_s : float
        Upper bound (s, log time and wall time) of the data at risk if the process is killed;
        see the module notes.  ``0`` closes a chunk after every message.
    flush_thread : bool
        Run the background thread that closes an old chunk when no message comes.
    fsync : bool
        ``os.fsync`` after every closed chunk (power-loss safety; slower).
    resolver : DefinitionResolver, optional
        Source of ``.msg`` definitions and type hashes.
    ros_distro : str
        ``ros_distro`` in the rosbag2 metadata.
    custom_data : mapping, optional
        ``custom_data`` of the rosbag2 metadata (str to str), written when the file is
        finished.
    metadata : mapping, optional
        MCAP metadata records written (and handed to the operating system) when the file
        opens, ``{name: {key: value}}`` (str to str): what must survive a killed recorder,
        since :func:`recover` keeps them.

    Examples
    --------
    >>> with Rosbag2McapWriter('run.mcap') as w:            # doctest: +SKIP
    ...     w.add_topic('/vbi/axles', 'sensor_msgs/msg/JointState')
    ...     w.write('/vbi/axles', cdr_bytes, log_time_ns=t_ns)

    """

    def __init__(self, path: PathLike, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = 'zstd', flush_interval_s: float = 1.0,
                 flush_thread: bool = True, fsync: bool = False,
                 resolver: Optional[DefinitionResolver] = None, ros_distro: str = 'jazzy',
                 custom_data: Optional[Mapping[str, str]] = None,
                 metadata: Optional[Mapping[str, Mapping[str, str]]] = None) -> None:
        from mcap.writer import CompressionType, Writer
        comp = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE, '': CompressionType.NONE}
        if compression not in comp:
            raise McapWriteError(f'compression {compression!r}: expected zstd, lz4 or none')
        if not (flush_interval_s >= 0.0):
            raise McapWriteError(f'flush_interval_s {flush_interval_s!r}: expected >= 0')
        if int(chunk_size) <= 0:
            raise McapWriteError(f'chunk_size {chunk_size!r}: expected > 0')
        records = {str(name): {str(k): str(v) for k, v in dict(rec).items()}
                   for name, rec in (metadata or {}).items()}
        if 'rosbag2' in records:
            raise McapWriteError("metadata record 'rosbag2' is written at close "
                                 '(give custom_data)')
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_interval_s = float(flush_interval_s)
        self.compression = 'none' if compression == '' else compression
        self.ros_distro = ros_distro
        self.custom_data = dict(custom_data or {})
        self.resolver = resolver or default_resolver()
        self._fsync = bool(fsync)
        self._lock = threading.RLock()
        self._busy = False                  # inside write() (for close_on_signals)
        self._deferred: Optional[Callable[[], None]] = None
        self._stream = open(self.path, 'wb')
        self._writer = Writer(self._stream, chunk_size=int(chunk_size),
                              compression=comp[compression], enable_data_crcs=True)
        self._writer.start(profile='ros2', library=_library_id())
        for name, rec in records.items():
            self._writer.add_metadata(name, rec)
        self._stream.flush()
        if self._fsync:
            os.fsync(self._stream.fileno())
        self._topics: Dict[str, TopicInfo] = {}
        self._schemas: Dict[Tuple[str, str], int] = {}
        self._seq: Dict[int, int] = {}
        self._t_min: Optional[int] = None
        self._t_max: Optional[int] = None
        self._chunk_log0: Optional[int] = None
        self._chunk_wall0 = 0.0
        self.chunks_flushed = 0
        self._closed = False
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        if flush_thread and self.flush_interval_s > 0.0:
            self._thread = threading.Thread(target=self._flush_loop, name='mcap-flush',
                                            daemon=True)
            self._thread.start()

    # -- context manager ---------------------------------------------------------------------
    def __enter__(self) -> 'Rosbag2McapWriter':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort for a forgotten close()
        try:
            if not self._closed:
                self.close()
        except Exception:  # noqa: BLE001
            pass

    # -- properties ---------------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        """True once the file is finished."""
        return self._closed

    @property
    def topics(self) -> Dict[str, TopicInfo]:
        """Registered topics by name."""
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.message_count for t in self._topics.values())

    # -- topics -------------------------------------------------------------------------------
    def add_topic(self, name: str, type: str, qos: QosLike = None, *,
                  definition: Optional[str] = None, type_hash: Optional[str] = None,
                  schema_encoding: str = 'ros2msg') -> int:
        """
        Register a topic; return its channel id (adding a known topic again returns its id).

        Parameters
        ----------
        name : str
            Topic name (``/vbi/axles``).
        type : str
            Message type, ``pkg/msg/Type`` (``pkg/Type`` is accepted).
        qos : QosProfile, rclpy QoSProfile, list of them, or str, optional
            QoS offered by the publishers (a str is stored as the YAML as is); default a
            reliable, volatile, keep-last-10 profile.
        definition : str, optional
            Schema text (default: resolved from the installed packages).
        type_hash : str, optional
            ``RIHS01_...`` (default: from the installed ``.json``; ``''`` if unknown).
        schema_encoding : str
            ``ros2msg`` (default) or ``ros2idl`` with an explicit ``definition``.

        """
        if not isinstance(name, str) or not name.startswith('/'):
            raise McapWriteError(f'topic name {name!r}: expected an absolute name like /vbi/x')
        type_full = full_type_name(type)
        with self._lock:
            self._check_open()
            if name in self._topics:
                known = self._topics[name]
                if known.type != type_full:
                    raise McapWriteError(f'topic {name} is already recorded as {known.type}, '
                                         f'not {type_full}')
                return known.channel_id
            text = definition if definition is not None else self.resolver.definition(type_full)
            thash = type_hash if type_hash is not None else self.resolver.type_hash(type_full)
            qos_text = qos_profiles_yaml(qos)
            key = (type_full, schema_encoding)
            if key not in self._schemas:
                self._schemas[key] = self._writer.register_schema(
                    name=type_full, encoding=schema_encoding, data=text.encode('utf-8'))
            cid = self._writer.register_channel(
                topic=name, message_encoding='cdr', schema_id=self._schemas[key],
                metadata={'offered_qos_profiles': qos_text, 'topic_type_hash': thash})
            self._topics[name] = TopicInfo(name, type_full, text, qos_text, thash, 0, cid,
                                           schema_encoding)
            self._seq[cid] = 0
            return cid

    # -- messages -----------------------------------------------------------------------------
    def write(self, topic: str, cdr: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None) -> None:
        """
        Write one message (see :meth:`_write`).

        A signal handler of :func:`close_on_signals` that interrupts the write runs once the
        message is complete (closing the file in the middle of a chunk would damage it).
        """
        self._busy = True
        try:
            self._write(topic, cdr, log_time_ns, publish_time_ns)
        finally:
            self._busy = False
            deferred, self._deferred = self._deferred, None
            if deferred is not None:
                deferred()

    def _write(self, topic: str, cdr: bytes, log_time_ns: int,
               publish_time_ns: Optional[int] = None) -> None:
        """
        Write one message.

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_topic`.
        cdr : bytes
            Serialized message (CDR with the encapsulation header).
        log_time_ns : int
            Receive time (ns; rosbag2's ``recv_timestamp``).
        publish_time_ns : int, optional
            Send time (ns); default ``log_time_ns``.

        """
        if not isinstance(cdr, (bytes, bytearray, memoryview)):
            raise McapWriteError(f'message on {topic}: expected CDR bytes, got '
                                 f'{type(cdr).__name__}')
        t = int(log_time_ns)
        if t < 0:
            raise McapWriteError(f'message on {topic}: log time {t} ns is negative')
        tp = t if publish_time_ns is None else int(publish_time_ns)
        with self._lock:
            self._check_open()
            info = self._topics.get(topic)
            if info is None:
                raise McapWriteError(f'topic {topic} is not registered (add_topic first)')
            if self._chunk_log0 is not None and self._due(t, time.monotonic()):
                self._flush_chunk()
            cid = info.channel_id
            self._writer.add_message(channel_id=cid, log_time=t, data=bytes(cdr),
                                     publish_time=tp, sequence=self._seq[cid])
            self._seq[cid] += 1
            info.message_count += 1
            self._t_min = t if self._t_min is None else min(self._t_min, t)
            self._t_max = t if self._t_max is None else max(self._t_max, t)
            if self._chunk_log0 is None:
                self._chunk_log0 = t
                self._chunk_wall0 = time.monotonic()
            if self.flush_interval_s == 0.0:
                self._flush_chunk()

    def _due(self, log_time: int, wall: float) -> bool:
        limit = _CHUNK_AGE_FRACTION * self.flush_interval_s
        return (log_time - self._chunk_log0 >= limit * 1e9
                or wall - self._chunk_wall0 >= limit)

    def _flush_chunk(self) -> None:
        self._writer.flush()  # closes the chunk (if any), writes it and flushes the stream
        if self._fsync:
            os.fsync(self._stream.fileno())
        self._chunk_log0 = None
        self.chunks_flushed += 1

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the operating system."""
        with self._lock:
            if not self._closed:
                self._flush_chunk()

    def _flush_loop(self) -> None:
        period = max(_POLL_FRACTION * self.flush_interval_s, 0.005)
        limit = _CHUNK_AGE_FRACTION * self.flush_interval_s
        while not self._stop.wait(period):
            with self._lock:
                if self._closed:
                    return
                if (self._chunk_log0 is not None
                        and time.monotonic() - self._chunk_wall0 >= limit):
                    try:
                        self._flush_chunk()
                    except (OSError, ValueError) as exc:
                        _LOG.error('MCAP flush of %s failed: %s', self.path, exc)
                        return

    def _check_open(self) -> None:
        if self._closed:
            raise McapWriteError(f'{self.path} is already closed')

    # -- finishing ----------------------------------------------------------------------------
    def rosbag2_metadata(self) -> Dict[str, Any]:
        """Return the ``metadata.yaml`` content (``rosbag2_bagfile_information``) so far."""
        t0 = self._t_min or 0
        dur = (self._t_max - self._t_min) if self._t_min is not None else 0
        count = self.message_count
        name = self.path.name
        topics = []
        for info in self._topics.values():
            topics.append({
                'topic_metadata': {
                    'name': info.name,
                    'type': info.type,
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': _qos_from_yaml(info.offered_qos_profiles),
                    'type_description_hash': info.type_hash,
                },
                'message_count': info.message_count,
            })
        return {
            'version': ROSBAG2_METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': dur},
            'starting_time': {'nanoseconds_since_epoch': t0},
            'message_count': count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [name],
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': t0},
                       'duration': {'nanoseconds': dur}, 'message_count': count}],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': self.ros_distro,
        }

    def close(self) -> None:
        """Finish the file: last chunk, ``rosbag2`` metadata record, summary, footer."""
        with self._lock:
            if self._closed:
                return
            self._stop.set()
            try:
                self._writer.add_metadata(
                    'rosbag2', {'serialized_metadata': _yaml(self.rosbag2_metadata())})
                self._writer.finish()
                self._stream.flush()
                if self._fsync:
                    os.fsync(self._stream.fileno())
            finally:
                self._closed = True
                self._stream.close()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
