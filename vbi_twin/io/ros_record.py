"""
Recording a running twin: raw subscriptions into an MCAP file, and the recorder's outputs.

:class:`TopicRecorder` subscribes with ``raw=True`` (the CDR bytes as they arrive, what rosbag2
stores) to the twin's topics of a node's graph and writes them with
:class:`~vbi_twin.io.mcap_rosbag2.Rosbag2McapWriter`.  Topics are given up front
(``topics=[(name, type, qos), ...]``, subscribed at once) and/or discovered from the graph every
``discover_period_s`` of wall time by name pattern (default ``/vbi/*``, ``/clock``,
``/diagnostics``).  Log time = the message's ``received_timestamp`` (system clock, ns), publish
time = its ``source_timestamp``, as rosbag2 does.  The offered QoS of the publishers found on
the graph is stored in the channel metadata; the subscription requests reliable (transient
local) only if every publisher offers it.

The recorder node (:mod:`vbi_twin.nodes.recorder_node`) opens its outputs with
:func:`mcap_sink` (parameter ``mcap``: a path) and :func:`rerun_sink` (parameter ``rerun``:
``FILE.rrd``, ``connect[=URL]`` or ``serve[=PORT]``).

rclpy is imported only by the MCAP recorder (the rest of ``vbi_twin.io`` does not need ROS).
"""

from __future__ import annotations

import fnmatch
import importlib
import logging
import time
from typing import Any, Dict, List, Sequence

from vbi_twin.io.mcap_rosbag2 import QosProfile, Rosbag2McapWriter

_LOG = logging.getLogger(__name__)

#: Topic name patterns recorded by default (``fnmatch``; ``*`` also matches ``/``).
DEFAULT_PATTERNS = ('/vbi/*', '/clock', '/diagnostics')


def message_class(type_name: str) -> Any:
    """Python class of ``pkg/msg/Type`` (the generated rclpy message module)."""
    pkg, _, name = type_name.replace('/msg/', '/').partition('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


class TopicRecorder:
    """
    Records topics of a node's ROS graph into an MCAP file in rosbag2's layout.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the subscriptions (spun by its owner).
    path : str or Path
        Output ``.mcap``.
    topics : sequence of (name, type) or (name, type, qos), optional
        Topics to subscribe to now; ``qos`` (an rclpy QoSProfile) is the publishers' offer.
    patterns : sequence of str
        Name patterns of topics to discover on the graph (empty: no discovery).
    discover_period_s : float
        Wall time between graph discoveries.
    depth : int
        Depth of the best-effort recording subscriptions (reliable offers are read keep all).
    **writer_kwargs
        Passed to :class:`Rosbag2McapWriter` (``flush_interval_s``, ``compression``, ...).

    """

    def __init__(self, node: Any, path: Any, *, topics: Sequence[tuple] = (),
                 patterns: Sequence[str] = DEFAULT_PATTERNS, discover_period_s: float = 0.5,
                 depth: int = 1000, **writer_kwargs: Any) -> None:
        from rclpy.clock import Clock, ClockType
        self.node = node
        self.depth = int(depth)
        self.patterns = tuple(patterns)
        self.writer = Rosbag2McapWriter(path, **writer_kwargs)
        self._subs: Dict[str, Any] = {}
        self.counts: Dict[str, int] = {}
        self._closed = False
        self._t_last = time.monotonic()
        for item in topics:
            self.subscribe(item[0], item[1], item[2] if len(item) > 2 else None)
        self._timer = None
        if self.patterns:
            self.discover()
            self._timer = node.create_timer(discover_period_s, self.discover,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- subscriptions ------------------------------------------------------------------------
    def _wanted(self, name: str) -> bool:
        return any(fnmatch.fnmatchcase(name, p) for p in self.patterns)

    def discover(self) -> List[str]:
        """Subscribe to new matching topics on the graph; return their names."""
        if self._closed:
            return []
        new = []
        for name, types in self.node.get_topic_names_and_types():
            if name in self._subs or not types or not self._wanted(name):
                continue
            try:
                self.subscribe(name, types[0])
                new.append(name)
            except Exception as exc:  # noqa: BLE001 - one odd topic must not stop the recorder
                _LOG.warning('cannot record %s (%s): %s', name, types[0], exc)
        return new

    def subscribe(self, name: str, type_name: str, qos: Any = None) -> None:
        """Record ``name`` of ``type_name`` (``qos``: the publishers' offer, if known)."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        if name in self._subs:
            return
        cls = message_class(type_name)
        offered = [qos] if qos is not None else [
            i.qos_profile for i in self.node.get_publishers_info_by_topic(name)]
        offers = [QosProfile.from_rclpy(q) for q in offered]
        reliable = bool(offers) and all(o.reliability == 'reliable' for o in offers)
        latched = bool(offers) and all(o.durability == 'transient_local' for o in offers)
        # a reliable offer is read keep-all: a lagging recorder then holds keep-all writers back
        # (flow control) instead of dropping from its own history
        request = QoSProfile(
            history=HistoryPolicy.KEEP_ALL if reliable else HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        self.writer.add_topic(name, type_name, offers or None)
        self.counts[name] = 0

        def on_raw(data: bytes, info: Any = None) -> None:
            self._on_raw(name, data, info)

        self._subs[name] = self.node.create_subscription(cls, name, on_raw, request, raw=True)

    def _on_raw(self, name: str, data: bytes, info: Any) -> None:
        if self._closed:
            return
        recv = src = None
        if isinstance(info, dict):
            recv = info.get('received_timestamp') or None
            src = info.get('source_timestamp') or None
        log = int(recv) if recv else time.time_ns()
        self.writer.write(name, data, log, int(src) if src else log)
        self.counts[name] += 1
        self._t_last = time.monotonic()

    def idle_s(self) -> float:
        """Wall seconds since the last recorded message (how settled the recording is)."""
        return time.monotonic() - self._t_last

    @property
    def topics(self) -> List[str]:
        """Recorded topic names."""
        return sorted(self._subs)

    def close(self) -> None:
        """Stop recording and finish the file."""
        if self._closed:
            return
        self._closed = True
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
        for sub in self._subs.values():
            try:
                self.node.destroy_subscription(sub)
            except Exception:  # noqa: BLE001 - the node may be shutting down
                pass
        self.writer.close()


def mcap_sink(node: Any, arg: str, discover_period_s: float = 0.5) -> TopicRecorder:
    """
    Open the recorder output ``mcap`` = ``PATH``: the twin topics of the graph, to ``PATH``.

    The node's configuration (``node.cfg``, if it has one) is stored as params-file YAML
    twice, where ``vbi-twin replay --resimulate`` finds it: in an MCAP metadata record
    ``vbi_twin`` (key ``config``) written when the file opens (so that a recording recovered
    after a crash keeps it), and in the rosbag2 metadata ``custom_data`` (key
    ``vbi_twin.config``) written when it is finished.  ``discover_period_s``: wall s between
    looks at the graph for new topics (:class:`TopicRecorder`).

    Raises
    ------
    ConfigError
        No path, or a path that cannot be written (a directory, ...).

    """
    from vbi_twin.core.errors import ConfigError
    from vbi_twin.io.outputs import OutputPathError, check_output
    if not arg:
        raise ConfigError('mcap', '', "a path 'PATH.mcap'")
    try:
        check_output(arg)
    except OutputPathError as exc:
        raise ConfigError('mcap', arg, f'a file that can be written ({exc})') from None
    custom, records = {}, {}
    cfg = getattr(node, 'cfg', None)
    if cfg is not None:
        from vbi_twin.io.config import dump_yaml
        from vbi_twin.io.resimulate import CONFIG_KEY, METADATA_NAME
        text = dump_yaml(cfg)
        custom[CONFIG_KEY] = text
        records[METADATA_NAME] = {'config': text}
    return TopicRecorder(node, arg, custom_data=custom, metadata=records,
                         discover_period_s=discover_period_s)


def _parse_rerun(arg: str) -> Dict[str, Any]:
    from vbi_twin.core.errors import ConfigError
    head, _, value = arg.partition('=')
    if head == 'connect':
        return {'connect': value or 'rerun+http://127.0.0.1:9876/proxy'}
    if head == 'serve':
        try:
            return {'serve': True, 'port': int(value) if value else 9876}
        except ValueError:
            raise ConfigError('rerun', arg, "'serve=PORT'") from None
    if arg.endswith('.rrd'):
        return {'rrd': arg}
    raise ConfigError('rerun', arg, "'FILE.rrd', 'connect[=URL]' or 'serve[=PORT]'")


def rerun_sink(node: Any, arg: str) -> Any:
    """
    Open the recorder output ``rerun`` = ``FILE.rrd`` | ``connect[=URL]`` | ``serve[=PORT]``.

    Uses ``node.model`` (if the node has one) for the corridor layout and the exaggeration.
    """
    from vbi_twin.io.mcap_rerun import RerunTopicSink
    from vbi_twin.io.rerun_sink import (
        CorridorLayout, auto_exaggeration, open_sink, static_reference)
    from vbi_twin.core.errors import ConfigError
    from vbi_twin.io.outputs import OutputPathError, check_output
    dest = _parse_rerun(arg)
    if 'rrd' in dest:
        try:
            check_output(dest['rrd'])
        except OutputPathError as exc:
            raise ConfigError('rerun', arg,
                              f'a file that can be written ({exc})') from None
    model = getattr(node, 'model', None)
    kwargs: Dict[str, Any] = {}
    if model is not None:
        layout = CorridorLayout.from_model(model)
        w_ref = static_reference(model) or 0.005
        kwargs = {'layout': layout, 'w_ref': w_ref,
                  'exaggeration': auto_exaggeration(layout, w_ref)}
    sink = open_sink(**dest, **kwargs)
    if sink.url and dest.get('serve'):
        _LOG.warning('rerun: serving on %s (127.0.0.1 only)', sink.url)
    return RerunTopicSink(sink)


__all__ = ['DEFAULT_PATTERNS', 'TopicRecorder', 'mcap_sink', 'message_class', 'rerun_sink']
