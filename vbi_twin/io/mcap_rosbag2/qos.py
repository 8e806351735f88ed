"""QoS profiles of the offering publishers, as rosbag2 stores them in the channel metadata."""

from __future__ import annotations

import copy
from dataclasses import dataclass
import functools
from typing import Any, Dict, List, Optional, Sequence, Union

import yaml

from vbi_twin.io.mcap_rosbag2.definitions import DURATION_INFINITE_NS, McapWriteError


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


@functools.lru_cache(maxsize=256)
def _parsed_qos_yaml(text: str) -> Any:
    # libyaml's loader where there is one: the rosbag2 metadata parses every channel's profiles
    # when a file is closed (what a recorder waits for at the end of a run)
    return yaml.load(text, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))


def _qos_from_yaml(text: str) -> List[Dict[str, Any]]:
    if not text:
        return []
    try:
        doc = _parsed_qos_yaml(text)
    except yaml.YAMLError:
        return []
    # (a copy: the same object twice in a document would be dumped as a YAML alias)
    return copy.deepcopy(doc) if isinstance(doc, list) else []
