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
- MCAP metadata records given to the writer (``metadata=``), right after the header: what
  must survive a killed recorder (the twin's configuration, record ``vbi_twin``, key
  ``config``);
- zstd-compressed chunks (each with the CRC-32 of its records) with message indexes, a
  data-section CRC in the data-end record, and a summary section with statistics.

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

Reading damaged files
---------------------
The reader (:class:`Recording`, :func:`stream_messages`, :func:`recover`) reads records in
file order.  A chunk that fails its CRC or does not decompress is skipped whole; where a record
cannot be read at all (a damaged header after the magic, a cut or overwritten record), the
reader skips ahead to the next chunk or metadata record whose fields fit together and goes on
there.  :class:`ScanReport` says what was skipped (``problem``, ``problems``, ``bad_chunks``,
``damaged_bytes``); a file is ``complete`` only when nothing was, and its data-section CRC (when
written) matches.

Messages are stored as given: raw CDR bytes from a ``raw=True`` rclpy subscription (what rosbag2
stores), or bytes from :func:`cdr_encoder` (``mcap_ros2``'s serializer, for tools and tests
without ROS).  Do not record ``rclpy.serialization.serialize_message`` output: it can carry
trailing bytes that strict readers reject.

Modules
-------
:mod:`.definitions` constants, errors, topic records, ``.msg`` definitions and type hashes;
:mod:`.qos` QoS profiles; :mod:`.writer` the writer; :mod:`.stop_signals` closing it on
SIGINT/SIGTERM; :mod:`.scan` the tolerant record scan; :mod:`.reader` :class:`Recording` and
:func:`stream_messages`; :mod:`.recover` :func:`recover`;
:mod:`.playback` replay timing.  Everything is imported from this package.
"""

from vbi_twin.io.mcap_rosbag2.definitions import (
    DEFAULT_CHUNK_SIZE, DEFINITION_SEPARATOR, DURATION_INFINITE_NS, MCAP_MAGIC,
    ROSBAG2_METADATA_VERSION, DefinitionNotFoundError, DefinitionResolver, McapError,
    McapWriteError, NotMcapError, PathLike, ament_prefixes, cdr_encoder, default_resolver,
    full_type_name, split_type, TopicInfo)
from vbi_twin.io.mcap_rosbag2.playback import playback_schedule
from vbi_twin.io.mcap_rosbag2.qos import QosLike, QosProfile, qos_profiles_yaml
from vbi_twin.io.mcap_rosbag2.reader import (
    RecordedMessage, Recording, stream_messages)
from vbi_twin.io.mcap_rosbag2.recover import RecoveryReport, recover
from vbi_twin.io.mcap_rosbag2.scan import ScanReport, check_mcap
from vbi_twin.io.mcap_rosbag2.stop_signals import close_on_signals
from vbi_twin.io.mcap_rosbag2.writer import Rosbag2McapWriter

__all__ = [
    'DEFAULT_CHUNK_SIZE', 'DEFINITION_SEPARATOR', 'DURATION_INFINITE_NS', 'MCAP_MAGIC',
    'ROSBAG2_METADATA_VERSION', 'DefinitionNotFoundError', 'DefinitionResolver', 'McapError',
    'McapWriteError', 'NotMcapError', 'PathLike', 'QosLike', 'QosProfile', 'RecordedMessage',
    'Recording', 'RecoveryReport', 'Rosbag2McapWriter', 'ScanReport', 'TopicInfo',
    'ament_prefixes', 'cdr_encoder', 'check_mcap', 'close_on_signals', 'default_resolver',
    'full_type_name', 'playback_schedule', 'qos_profiles_yaml', 'recover',
    'split_type', 'stream_messages']
