"""Constants, errors, and the ``.msg`` definitions and type hashes of installed packages."""

from __future__ import annotations

from dataclasses import dataclass
import logging
import os
from pathlib import Path
import re
import sys
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from vbi_twin.core.errors import VbiError

_LOG = logging.getLogger(__name__)

#: First eight bytes of every MCAP file.
MCAP_MAGIC = b'\x89MCAP0\r\n'
#: rosbag2 metadata version written (Jazzy).
ROSBAG2_METADATA_VERSION = 9
#: Default size (bytes, uncompressed) at which a chunk is closed; the value of libmcap's default.
DEFAULT_CHUNK_SIZE = 768 * 1024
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
