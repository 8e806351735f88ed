"""
Measured channels from an MCAP recording of the measurement topic ``/vbi/measurements``.

The messages are sensor_msgs/JointState (:data:`vbi_twin.topics.MEASUREMENTS`): ``name`` the
sensor names, ``position`` their values (SI unit of each quantity), the header stamp the time
on the vehicles' clock (t = 0 when they start).  A message may hold any subset of the
configured sensors; messages of the same stamp are one row (channels of different rates
published apart).  Rejected, each logged and counted in
:attr:`~vbi_twin.core.sensors.Measurements.skipped`: a message that is no JointState, has
fewer positions than names or a stamp before the previous message's (the message), a name
that is no configured sensor (once per name), a non-finite value (the value).  A file that is
no MCAP, or holds no usable value on the topic, is a :class:`~vbi_twin.core.errors.ConfigError`.

A twin launched in a namespace (``launch --namespace a``) records ``/a/vbi/measurements``: the
topic is found under one namespace as well; a file with the topic under several namespaces
is refused (naming them), since which twin's sensors are meant cannot be told.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Dict, Iterator, List, Union

import numpy as np

from vbi_twin import topics as tp
from vbi_twin.cdr import CdrError, JointStateReader
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.sensors import Measurements, SensorsConfig
from vbi_twin.io.mcap_rosbag2 import McapError, RecordedMessage, stream_messages

_LOG = logging.getLogger(__name__)

#: Rejections logged one by one; the rest are summed up in one message.
LOG_FIRST = 20

__all__ = ['read_mcap']


def _namespaced(name: str, topic: str) -> bool:
    """Return whether ``name`` is ``topic`` or ``topic`` under a legal namespace."""
    if name == topic:
        return True
    if not name.endswith(topic):
        return False
    try:
        tp.check_namespace(name[:-len(topic)])
    except ValueError:
        return False
    return True


def _topic_messages(path: Union[str, Path], topic: str) -> Iterator[RecordedMessage]:
    """
    Yield the messages of ``topic``, or of it under the one namespace that has it.

    Raises
    ------
    ConfigError
        When ``topic`` is recorded under more than one namespace.

    """
    found = ''
    for msg in stream_messages(path):
        if msg.topic != found and _namespaced(msg.topic, topic):
            if found:
                raise ConfigError('measurements', str(path), f'one twin\'s {topic} (found '
                                  f'{found} and {msg.topic}: record one twin per file)')
            found = msg.topic
        if found and msg.topic == found:
            yield msg


def read_mcap(path: Union[str, Path], sensors: SensorsConfig,
              topic: str = tp.MEASUREMENTS) -> Measurements:
    """
    Read the measurement topic of an MCAP recording for the configured ``sensors``.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file (a truncated recording is read up to its last complete chunk).
    sensors : SensorsConfig
        The configured sensors.
    topic : str
        The measurement topic (default :data:`vbi_twin.topics.MEASUREMENTS`), also found
        under one namespace (``/a/vbi/measurements``).

    Returns
    -------
    Measurements
        One row per distinct stamp, one channel per configured sensor found (in the order of
        ``sensors``), NaN where a message did not hold it.

    Raises
    ------
    ConfigError
        For a file that cannot be read or is no MCAP, or without a usable value on ``topic``.

    """
    source = f'{path} {topic}'
    known = set(sensors.names)
    reader = JointStateReader()
    count = {'n': 0}
    unknown: set = set()

    def reject(where: str, what: str) -> None:
        count['n'] += 1
        if count['n'] <= LOG_FIRST:
            _LOG.warning('%s %s: %s', source, where, what)

    times: List[float] = []
    rows: List[Dict[str, float]] = []
    try:
        for i, msg in enumerate(_topic_messages(path, topic), start=1):
            where = f'message {i}'
            try:
                js = reader.decode(msg.data)
            except CdrError as exc:
                reject(where, f'no JointState ({exc}); message skipped')
                continue
            if len(js.position) < len(js.name):
                reject(where, f'{len(js.position)} positions for {len(js.name)} names; message '
                       'skipped')
                continue
            t = (js.sec * 1_000_000_000 + js.nanosec) / 1e9     # correctly rounded
            if times and t < times[-1]:
                reject(where, f'stamp {t!r} s is before the previous ({times[-1]!r} s); '
                       'message skipped')
                continue
            if not times or t > times[-1]:
                times.append(t)
                rows.append({})
            row = rows[-1]
            for name, value in zip(js.name, js.position.tolist()):
                if name not in known:
                    if name not in unknown:
                        unknown.add(name)
                        reject(where, f'{name!r} is no configured sensor (configured: '
                               f'{", ".join(sensors.names) or "none"}); skipped')
                    continue
                if not math.isfinite(value):
                    reject(where, f'{name} = {value!r} (a gap); value skipped')
                    continue
                row[name] = float(value)
    except (McapError, OSError) as exc:
        reason = getattr(exc, 'strerror', None) or str(exc)
        raise ConfigError('measurements', str(path), f'a readable MCAP recording ({reason})'
                          ) from None
    if count['n'] > LOG_FIRST:
        _LOG.warning('%s: %d more rejections not shown (%d in all)', source,
                     count['n'] - LOG_FIRST, count['n'])
    names = [n for n in sensors.names if any(n in r for r in rows)]
    if not names:
        raise ConfigError('measurements', source, 'messages with a finite value of a '
                          f'configured sensor ({len(rows)} stamps, {count["n"]} rejections)')
    values = {n: np.array([r.get(n, math.nan) for r in rows]) for n in names}
    return Measurements(np.array(times), values, source, count['n'])
