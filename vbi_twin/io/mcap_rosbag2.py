"""
MCAP recordings in the layout rosbag2 (Jazzy, storage plugin ``mcap``) writes.

A file written by :class:`Rosbag2McapWriter` opens in ``ros2 bag``, Foxglove and the ``rosbags``
library like one recorded by ``ros2 bag record -s mcap``:

- header profile ``ros2``;
- one schema per message type, encoding ``ros2msg``, named ``pkg/msg/Type``, whose text is the
  type's ``.msg`` file followed by every nested type's ``.msg`` file, each after a line of 80
  ``=`` and a line ``MSG: pkg/Type`` (dependencies depth-first, in sorted order, each once: the
  concatenation rosbag2's message definition cache makes);
- one channel per topic, message encoding ``cdr``, with the metadata ``offered_qos_profiles``
  (a YAML list of QoS profiles, rosbag2 metadata version 9 spelling) and ``topic_type_hash``
  (the ``RIHS01_...`` hash of the type from ``share/<pkg>/msg/<Type>.json``);
- messages as CDR bytes, log time = receive time, publish time = send time (ns);
- at the end a metadata record ``rosbag2`` with the key ``serialized_metadata``: the content of
  rosbag2's ``metadata.yaml`` (without its top-level ``rosbag2_bagfile_information`` key);
- zstd-compressed chunks with message indexes, and a summary section with statistics.

Crash safety
------------
A chunk is only readable once it is complete on disk, so the writer closes the open chunk and
hands it to the operating system (``write`` + ``flush``; a SIGKILL of the process does not lose
data the kernel already has) whenever

- the next message's log time is ``0.8 * flush_interval_s`` or more past the chunk's first
  message, or
- the chunk's first message was written ``0.8 * flush_interval_s`` or more of wall time ago:
  checked at every :meth:`Rosbag2McapWriter.write` and by a background thread every
  ``0.1 * flush_interval_s`` (so a quiet topic does not keep old messages in memory),

besides the size limit ``chunk_size``.  After a SIGKILL, at most the messages of the last
``flush_interval_s`` (log time and wall time) are missing from the complete chunks, which
:func:`recover` rewrites as a finished file.  ``fsync=True`` also forces each closed chunk to
the disk (power loss); it is off by default because a killed process does not need it.  A clean
stop (leaving the ``with`` block, :meth:`Rosbag2McapWriter.close`, which the owner calls from
its SIGINT/SIGTERM handling) always finishes the file with its summary.

Messages are stored as given: raw CDR bytes from a ``raw=True`` rclpy subscription (what rosbag2
stores), or bytes from :func:`cdr_encoder` (``mcap_ros2``'s serializer, for tools and tests
without ROS).  Do not record ``rclpy.serialization.serialize_message`` output: it can carry
trailing bytes that strict readers reject.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import logging
import os
from pathlib import Path
import re
import signal
import sys
import threading
import time
from typing import Any, Callable, Dict, Iterable, Iterator, List, Mapping, Optional, Sequence
from typing import Tuple, Union
import zlib

import yaml

from vbi_twin.core.errors import VbiError

_LOG = logging.getLogger(__name__)

#: First eight bytes of every MCAP file.
MCAP_MAGIC = b'\x89MCAP0\r\n'
#: rosbag2 metadata version written (Jazzy).
ROSBAG2_METADATA_VERSION = 9
#: Default size (bytes, uncompressed) at which a chunk is closed; the value of libmcap's default.
DEFAULT_CHUNK_SIZE = 768 * 1024
#: Fraction of ``flush_interval_s`` after which the open chunk is closed.
_CHUNK_AGE_FRACTION = 0.8
#: Period of the background flush check, as a fraction of ``flush_interval_s``.
_POLL_FRACTION = 0.1
#: RMW_DURATION_INFINITE (ns) as rosbag2 writes it (sec 9223372036, nsec 854775807).
DURATION_INFINITE_NS = 9223372036854775807
#: Line that separates the definitions of a concatenated ``ros2msg`` schema.
DEFINITION_SEPARATOR = '=' * 80

PathLike = Union[str, 'os.PathLike[str]']


class McapError(VbiError):
    """Base class of the recording errors."""


class NotMcapError(McapError, ValueError):
    """The file is not an MCAP file (its first bytes are not the MCAP magic)."""


class McapWriteError(McapError, RuntimeError):
    """A message or topic cannot be written (unknown topic, closed writer, bad argument)."""


class DefinitionNotFoundError(McapError, LookupError):
    """No ``.msg`` definition of a message type in the installed ROS packages."""


# --------------------------------------------------------------------------------------------
# Message definitions and type hashes from the installed ROS packages
# --------------------------------------------------------------------------------------------

_TYPE_RE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv)/)?([A-Za-z][A-Za-z0-9_]*)$')
# First token of a field line (rosbag2's rule): a type, optionally an array, then blanks.
_FIELD_RE = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'))


def ament_prefixes() -> List[Path]:
    """
    Install prefixes searched for ROS packages, in order.

    ``AMENT_PREFIX_PATH`` (``:``-separated), then ``$VIRTUAL_ENV`` and the running interpreter's
    prefix (the pip ROS wheels install into the virtual environment's ``share/``).
    """
    out: List[Path] = []
    for item in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if item:
            out.append(Path(item))
    for item in (os.environ.get('VIRTUAL_ENV'), sys.prefix):
        if item:
            out.append(Path(item))
    seen = set()
    unique = []
    for p in out:
        if p not in seen:
            seen.add(p)
            unique.append(p)
    return unique


def split_type(type_name: str) -> Tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(pkg, 'msg', Type)``.

    Raises
    ------
    McapWriteError
        The name is not of that form.

    """
    m = _TYPE_RE.match(type_name)
    if not m:
        raise McapWriteError(f'message type {type_name!r}: expected pkg/msg/Type')
    return m.group(1), m.group(2) or 'msg', m.group(3)


def full_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``."""
    pkg, ns, name = split_type(type_name)
    return f'{pkg}/{ns}/{name}'


class DefinitionResolver:
    """
    Reads ``.msg`` definitions and type hashes from ``<prefix>/share/<pkg>/msg/``.

    Parameters
    ----------
    prefixes : sequence of path, optional
        Install prefixes to search (default :func:`ament_prefixes`).
    extra : mapping, optional
        Definitions that are not installed, ``{'pkg/Type': msg_text}`` (also ``pkg/msg/Type``).

    """

    def __init__(self, prefixes: Optional[Sequence[PathLike]] = None,
                 extra: Optional[Mapping[str, str]] = None) -> None:
        self.prefixes = [Path(p) for p in (prefixes if prefixes is not None
                                           else ament_prefixes())]
        self._extra = {}
        for key, text in (extra or {}).items():
            pkg, ns, name = split_type(key)
            self._extra[(pkg, ns, name)] = text
        self._text: Dict[Tuple[str, str, str], str] = {}
        self._full: Dict[str, str] = {}

    def _file(self, pkg: str, ns: str, name: str, ext: str) -> Optional[Path]:
        for prefix in self.prefixes:
            p = prefix / 'share' / pkg / ns / f'{name}{ext}'
            if p.is_file():
                return p
        return None

    def msg_text(self, type_name: str) -> str:
        """
        Text of one type's ``.msg`` file.

        Raises
        ------
        DefinitionNotFoundError
            The type is not installed under any prefix.

        """
        key = split_type(type_name)
        if key in self._text:
            return self._text[key]
        if key in self._extra:
            text = self._extra[key]
        else:
            p = self._file(*key, '.msg')
            if p is None:
                where = ', '.join(str(x) for x in self.prefixes) or '(no prefix)'
                raise DefinitionNotFoundError(
                    f'no definition of {type_name}: {key[0]}/{key[1]}/{key[2]}.msg not found '
                    f'under share/ of {where}; set AMENT_PREFIX_PATH or install the message '
                    'package')
            text = p.read_text(encoding='utf-8')
        self._text[key] = text
        return text

    def dependencies(self, type_name: str) -> List[str]:
        """Nested (non-primitive) types of one type, as written in its file, sorted."""
        pkg = split_type(type_name)[0]
        deps = set()
        for line in self.msg_text(type_name).splitlines():
            line = line.split('#', 1)[0]
            m = _FIELD_RE.match(line + ' ')
            if not m:
                continue
            t = m.group(1)
            if t in _PRIMITIVES:
                continue
            deps.add(t if '/' in t else f'{pkg}/{t}')
        return sorted(deps)

    def definition(self, type_name: str) -> str:
        """
        Concatenated ``ros2msg`` schema text of a type with all its dependencies.

        The type's own text, then for each dependency not seen yet (depth first, sorted):
        a newline, 80 ``=``, ``MSG: pkg/Type`` and its text.
        """
        if type_name in self._full:
            return self._full[type_name]
        seen = set()

        def append(name: str, depth: int) -> str:
            if depth > 50:
                raise DefinitionNotFoundError(f'definition of {type_name} nests deeper than 50')
            out = self.msg_text(name)
            for dep in self.dependencies(name):
                if dep in seen:
                    continue
                seen.add(dep)
                out += f'\n{DEFINITION_SEPARATOR}\nMSG: {dep}\n' + append(dep, depth + 1)
            return out

        text = append(type_name, 0)
        self._full[type_name] = text
        return text

    def type_hash(self, type_name: str) -> str:
        """``RIHS01_...`` hash of a type from its ``.json`` description; ``''`` if unknown."""
        import json
        pkg, ns, name = split_type(type_name)
        p = self._file(pkg, ns, name, '.json')
        if p is None:
            return ''
        want = f'{pkg}/{ns}/{name}'
        try:
            doc = json.loads(p.read_text(encoding='utf-8'))
        except (OSError, ValueError) as exc:
            _LOG.warning('cannot read the type hash of %s from %s: %s', type_name, p, exc)
            return ''
        for item in doc.get('type_hashes', []):
            if item.get('type_name') == want:
                return str(item.get('hash_string', ''))
        return ''


_DEFAULT_RESOLVER: Optional[DefinitionResolver] = None


def default_resolver() -> DefinitionResolver:
    """Shared :class:`DefinitionResolver` over :func:`ament_prefixes` (made on first use)."""
    global _DEFAULT_RESOLVER
    if _DEFAULT_RESOLVER is None:
        _DEFAULT_RESOLVER = DefinitionResolver()
    return _DEFAULT_RESOLVER


def cdr_encoder(type_name: str, resolver: Optional[DefinitionResolver] = None
                ) -> Callable[[Any], bytes]:
    """
    CDR encoder of one message type from its ``.msg`` definition (``mcap_ros2``'s serializer).

    The returned function takes a mapping (or an object with the fields as attributes), nested
    messages as mappings, ``builtin_interfaces/Time`` as ``{'sec': .., 'nanosec': ..}``, and
    returns the CDR bytes (little endian, with the 4-byte encapsulation header).
    """
    from mcap_ros2._dynamic import serialize_dynamic
    resolver = resolver or default_resolver()
    name = full_type_name(type_name)
    encoders = serialize_dynamic(name, resolver.definition(name))
    return encoders[name]


# --------------------------------------------------------------------------------------------
# QoS profiles
# --------------------------------------------------------------------------------------------

_HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
_RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
_DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
_LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
               'best_available')


def _policy(value: Any, allowed: Sequence[str], what: str) -> str:
    if hasattr(value, 'name'):  # rclpy enums (QoSHistoryPolicy.KEEP_LAST, ...)
        value = value.name
    text = str(value).lower()
    if text not in allowed:
        raise McapWriteError(f'QoS {what} {value!r}: expected one of {", ".join(allowed)}')
    return text


def _duration_ns(value: Any) -> int:
    if value is None:
        return DURATION_INFINITE_NS
    if hasattr(value, 'nanoseconds'):  # rclpy.duration.Duration
        return int(value.nanoseconds)
    return int(value)


@dataclass(frozen=True)
class QosProfile:
    """
    QoS profile of an offering publisher, as rosbag2 stores it.

    Policies are the rmw names (lower case); durations are in ns, ``None`` = infinite
    (``RMW_DURATION_INFINITE``), ``0`` = unspecified.
    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: Optional[int] = None
    lifespan_ns: Optional[int] = None
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: Optional[int] = None
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, 'history', _policy(self.history, _HISTORY, 'history'))
        object.__setattr__(self, 'reliability',
                           _policy(self.reliability, _RELIABILITY, 'reliability'))
        object.__setattr__(self, 'durability', _policy(self.durability, _DURABILITY,
                                                       'durability'))
        object.__setattr__(self, 'liveliness', _policy(self.liveliness, _LIVELINESS,
                                                       'liveliness'))
        if int(self.depth) < 0:
            raise McapWriteError(f'QoS depth {self.depth!r}: expected >= 0')

    @classmethod
    def from_rclpy(cls, qos: Any) -> 'QosProfile':
        """Convert an ``rclpy.qos.QoSProfile`` (or any object with its attributes)."""
        return cls(history=qos.history, depth=int(qos.depth), reliability=qos.reliability,
                   durability=qos.durability, deadline_ns=_duration_ns(qos.deadline),
                   lifespan_ns=_duration_ns(qos.lifespan), liveliness=qos.liveliness,
                   liveliness_lease_duration_ns=_duration_ns(qos.liveliness_lease_duration),
                   avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))

    def to_dict(self) -> Dict[str, Any]:
        """Return the profile in rosbag2's key order (v9: policy names, durations sec/nsec)."""
        def dur(ns: Optional[int]) -> Dict[str, int]:
            ns = DURATION_INFINITE_NS if ns is None else int(ns)
            return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}
        return {
            'history': self.history,
            'depth': int(self.depth),
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': dur(self.deadline_ns),
            'lifespan': dur(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': dur(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': bool(self.avoid_ros_namespace_conventions),
        }


QosLike = Union[None, QosProfile, str, Any, Sequence[Any]]


def _qos_list(qos: QosLike) -> List[QosProfile]:
    if qos is None:
        return [QosProfile()]
    if isinstance(qos, QosProfile):
        return [qos]
    if isinstance(qos, (list, tuple)):
        return [q if isinstance(q, QosProfile) else QosProfile.from_rclpy(q) for q in qos]
    return [QosProfile.from_rclpy(qos)]


def _yaml(obj: Any) -> str:
    return yaml.safe_dump(obj, sort_keys=False, default_flow_style=False, allow_unicode=True,
                          width=1 << 16)


def qos_profiles_yaml(qos: QosLike) -> str:
    """Channel metadata ``offered_qos_profiles``: a YAML list of profiles (a str passes as is)."""
    if isinstance(qos, str):
        return qos
    return _yaml([q.to_dict() for q in _qos_list(qos)]).rstrip('\n')


def _qos_from_yaml(text: str) -> List[Dict[str, Any]]:
    if not text:
        return []
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return doc if isinstance(doc, list) else []


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

@dataclass
class TopicInfo:
    """One recorded topic: type, schema text, QoS YAML, type hash and counts."""

    name: str
    type: str
    definition: str
    offered_qos_profiles: str
    type_hash: str
    message_count: int = 0
    channel_id: int = 0
    schema_encoding: str = 'ros2msg'
    message_encoding: str = 'cdr'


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
                              compression=comp[compression])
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


def close_on_signals(writer: Rosbag2McapWriter,
                     signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)
                     ) -> Callable[[], None]:
    """
    Finish ``writer`` on SIGINT/SIGTERM, then let the previous handler act.

    For a process that owns a writer and no other signal handling (a ROS node closes its
    writer in its own shutdown path instead).  The previous handler runs after the file is
    finished: the default SIGINT handler raises KeyboardInterrupt; for the default SIGTERM
    action the process exits with status 128 + 15.  A signal the process ignores (SIG_IGN,
    e.g. SIGINT in a job a shell started in the background) stays ignored and the writer goes
    on.  Call from the main thread.  Returns a function that restores the previous handlers.
    """
    previous = {}

    def act(signum: int, frame: Any) -> None:
        try:
            writer.close()
        finally:
            prev = previous.get(signum)
            if callable(prev):
                prev(signum, frame)
            elif prev != signal.SIG_IGN:
                raise SystemExit(128 + signum)

    def handler(signum: int, frame: Any) -> None:
        if getattr(writer, '_busy', False):     # inside write(): finish the message first
            writer._deferred = lambda: act(signum, frame)
            return
        act(signum, frame)

    for s in signals:
        prev = signal.getsignal(s)
        if prev == signal.SIG_IGN:
            continue        # closing the file and writing on would fail the writer
        previous[s] = prev
        signal.signal(s, handler)

    def restore() -> None:
        for s, prev in previous.items():
            signal.signal(s, prev)

    return restore


# --------------------------------------------------------------------------------------------
# Reading, tolerant of truncation and damage
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RecordedMessage:
    """One message of a recording: topic, type, times (ns) and the CDR bytes."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    sequence: int = 0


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


def _topic_info(channel: Any, schema: Any) -> TopicInfo:
    return TopicInfo(channel.topic, schema.name if schema else '',
                     schema.data.decode('utf-8', 'replace') if schema else '',
                     channel.metadata.get('offered_qos_profiles', ''),
                     channel.metadata.get('topic_type_hash', ''), 0, channel.id,
                     schema.encoding if schema else '', channel.message_encoding)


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


def stream_messages(path: PathLike, topics: Optional[Iterable[str]] = None,
                    report: Optional[ScanReport] = None) -> Iterator[RecordedMessage]:
    """
    Yield the readable messages of an MCAP file in file order, without keeping them.

    For files too large for :class:`Recording`.  ``report`` (a :class:`ScanReport` for the
    file) is filled as the file is read; after the last message it says whether the file was
    complete.

    Raises
    ------
    NotMcapError
        The file is not MCAP.

    """
    p = Path(path)
    check_mcap(p)
    rep = report if report is not None else ScanReport(str(p), p.stat().st_size)
    want = set(topics) if topics is not None else None
    schemas: Dict[int, Any] = {}
    channels: Dict[int, Tuple[str, str]] = {}
    for kind, r in _records(p, rep):
        if kind == 'message':
            ch = channels.get(r[0])
            if ch is None or (want is not None and ch[0] not in want):
                continue
            rep.messages += 1
            rep.t_first_ns = r[2] if rep.t_first_ns is None else min(rep.t_first_ns, r[2])
            rep.t_last_ns = r[2] if rep.t_last_ns is None else max(rep.t_last_ns, r[2])
            yield RecordedMessage(ch[0], ch[1], r[2], r[3], r[4], r[1])
        elif kind == 'schema':
            schemas[r.id] = r
        else:
            sch = schemas.get(r.schema_id)
            channels.setdefault(r.id, (r.topic, sch.name if sch else ''))


class Recording:
    """
    Everything readable in one MCAP file, read once, sequentially and tolerantly.

    Complete chunks of a truncated file (a recorder killed before it finished) are read; a
    chunk that fails its CRC or does not decompress is skipped and reported.  Messages are
    kept in memory (a 60 s session of the twin is some tens of MB).

    Parameters
    ----------
    path : path
        The ``.mcap`` file.

    Attributes
    ----------
    topics : dict
        :class:`TopicInfo` by topic name (counts of the readable messages).
    report : ScanReport
        What was found.

    Raises
    ------
    NotMcapError
        The file is not MCAP.

    """

    def __init__(self, path: PathLike) -> None:
        self.path = Path(path)
        check_mcap(self.path)
        self.topics: Dict[str, TopicInfo] = {}
        self._messages: List[Tuple[int, int, int, int, bytes, int]] = []
        self._channel_topic: Dict[int, str] = {}
        self.report = ScanReport(str(self.path), self.path.stat().st_size)
        self._scan()

    # -- scanning -----------------------------------------------------------------------------
    def _scan(self) -> None:
        rep = self.report
        schemas: Dict[int, Any] = {}
        order = 0
        for kind, r in _records(self.path, rep):
            if kind == 'message':
                topic = self._channel_topic.get(r[0])
                if topic is not None:
                    self.topics[topic].message_count += 1
                    self._messages.append((r[2], order, r[0], r[3], r[4], r[1]))
                    order += 1
            elif kind == 'schema':
                schemas[r.id] = r
            elif r.id not in self._channel_topic:
                self._channel_topic[r.id] = r.topic
                if r.topic not in self.topics:
                    self.topics[r.topic] = _topic_info(r, schemas.get(r.schema_id))
        rep.messages = len(self._messages)
        if self._messages:
            ts = [m[0] for m in self._messages]
            rep.t_first_ns, rep.t_last_ns = min(ts), max(ts)
        if not rep.complete:
            _LOG.warning('%s', rep.describe())

    # -- access -------------------------------------------------------------------------------
    @property
    def complete(self) -> bool:
        """True for a finished file read without problems."""
        return self.report.complete

    def rosbag2_metadata(self) -> Optional[Dict[str, Any]]:
        """Return the parsed ``serialized_metadata`` of the ``rosbag2`` record, or None."""
        text = self.report.metadata.get('rosbag2', {}).get('serialized_metadata')
        return yaml.safe_load(text) if text else None

    def messages(self, topics: Optional[Iterable[str]] = None, time_order: bool = True
                 ) -> Iterator[RecordedMessage]:
        """
        Readable messages, by log time (ties in file order) or in file order.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics.
        time_order : bool
            Sort by log time (default) instead of file order.

        """
        want = set(topics) if topics is not None else None
        rows = sorted(self._messages) if time_order else self._messages
        types = {t.channel_id: t.type for t in self.topics.values()}
        for t, _, cid, tp, data, seq in rows:
            topic = self._channel_topic[cid]
            if want is not None and topic not in want:
                continue
            yield RecordedMessage(topic, types.get(cid, self.topics[topic].type), t, tp,
                                  data, seq)

    def decoder(self, topic: str) -> Callable[[bytes], Any]:
        """Return a decoder of the topic's CDR messages from its recorded schema (mcap_ros2)."""
        from mcap_ros2._dynamic import generate_dynamic
        info = self.topics[topic]
        if info.schema_encoding != 'ros2msg':
            raise McapError(f'{topic}: schema encoding {info.schema_encoding!r} cannot be '
                            'decoded (ros2msg only)')
        return generate_dynamic(info.type, info.definition)[info.type]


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


def read_messages(path: PathLike, topics: Optional[Iterable[str]] = None,
                  time_order: bool = True) -> Tuple[List[RecordedMessage], ScanReport]:
    """
    Read every readable message of an MCAP file.

    Returns the messages and a :class:`ScanReport`; a truncated or damaged file gives the
    messages of its intact chunks and ``report.complete == False`` with
    ``report.describe()`` saying what is readable (also logged as a warning).

    Raises
    ------
    NotMcapError
        The file is not an MCAP file.

    """
    rec = Recording(path)
    return list(rec.messages(topics, time_order)), rec.report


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


# --------------------------------------------------------------------------------------------
# Timing for replay
# --------------------------------------------------------------------------------------------

def playback_schedule(messages: Iterable[RecordedMessage], rate: float = 1.0,
                      start_s: float = 0.0) -> Iterator[Tuple[float, RecordedMessage]]:
    """
    Pair each message with its wall-clock offset (s) from the start of a replay.

    Parameters
    ----------
    messages : iterable of RecordedMessage
        In log-time order (as :meth:`Recording.messages` gives them).
    rate : float
        Replay speed factor (2 = twice as fast).
    start_s : float
        Skip the first ``start_s`` seconds (log time) of the recording.

    Yields
    ------
    (offset_s, message)
        ``offset_s = (log_time - t_first - start_s) / rate``; a replayer sleeps until
        ``t0 + offset_s`` and publishes ``message.data``.

    """
    if not rate > 0.0:
        raise ValueError(f'rate {rate!r}: expected > 0')
    t0: Optional[int] = None
    skip = int(round(start_s * 1e9))
    for m in messages:
        if t0 is None:
            t0 = m.log_time_ns
        dt = m.log_time_ns - t0 - skip
        if dt < 0:
            continue
        yield dt / 1e9 / rate, m
