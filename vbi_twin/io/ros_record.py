"""
Recording a running twin: raw subscriptions into an MCAP file, and the recorder's outputs.

:class:`TopicRecorder` subscribes with ``raw=True`` (the CDR bytes as they arrive, what rosbag2
stores) to the twin's topics of a node's graph and writes them with
:class:`~vbi_twin.io.mcap_rosbag2.Rosbag2McapWriter`.  Topics are given up front
(``topics=[(name, type, qos), ...]``, subscribed at once with the QoS their publishers offer, so
that a reader is matched as soon as a publisher appears: :func:`twin_topics` lists the twin's)
and/or discovered from the graph every ``discover_period_s`` of wall time by name pattern
(default ``/vbi/*``, ``/clock``, ``/diagnostics``; ``exclude`` patterns are never recorded).  A
topic's channel is written with its first message, so the file holds the topics that were
published.  Log time = the message's ``received_timestamp`` (system clock, ns), publish time =
its ``source_timestamp``, as rosbag2 does.  The offered QoS (given, or that of the publishers
found on the graph) is stored in the channel metadata; a discovered topic is read reliable
(transient local) only if every publisher offers it.  :meth:`TopicRecorder.close` first takes
what is still queued in the subscriptions, so a sample that a publisher has had acknowledged is
in the file.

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
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

from vbi_twin import topics as tp
from vbi_twin.qos import OFFERED_QOS, QosSpec, SHAPE_QOS, TRUCK_STATE_QOS
from vbi_twin.io.mcap_rosbag2 import QosProfile, Rosbag2McapWriter

_LOG = logging.getLogger(__name__)

#: Topic name patterns recorded by default (``fnmatch``; ``*`` also matches ``/``).
DEFAULT_PATTERNS = ('/vbi/*', '/clock', '/diagnostics')


def record_patterns(namespace: str = '/') -> Tuple[str, ...]:
    """
    Return the name patterns of a twin in ``namespace``: its ``vbi/*`` topics and its clock.

    :data:`DEFAULT_PATTERNS` in the default namespace; in ``/a``: ``/a/vbi/*`` and ``/a/clock``
    (``/diagnostics`` is global: the statuses of every twin on the graph, not recorded).
    """
    if tp.check_namespace(namespace) == '/':
        return DEFAULT_PATTERNS
    return tuple(tp.resolve(p, namespace) for p in DEFAULT_PATTERNS
                 if tp.relative(p) != p)


#: The per-step outputs kept for recorders and viewers (published only while something reads
#: them); the block topics and ``/vbi/steps`` hold the same values.
PER_STEP_TOPICS = (tp.AXLES, tp.AXLES_NEXT, tp.SURFACE, tp.MIDSPAN, tp.SENSORS)
#: Fixed topics whose publishers are not the twin's nodes (their offer is not known: found on
#: the graph instead of subscribed up front).
EXTERNAL_TOPICS = (tp.TRAFFIC_RECORDS, tp.MEASUREMENTS)
#: Topics derived for viewers from what is recorded (the markers): never recorded, so that a
#: recording does not make the bridge draw them.
DERIVED_TOPICS = (tp.MARKERS,)


def twin_topics(vehicles: Iterable[str] = (), per_step: bool = True
                ) -> List[Tuple[str, str, QosSpec]]:
    """
    Return the topics the twin's nodes publish, as ``(name, type, offered QoS)``.

    Parameters
    ----------
    vehicles : iterable of str
        Vehicle names of the configuration (their sprung-mass state topics).
    per_step : bool
        With the per-step outputs (:data:`PER_STEP_TOPICS`).

    """
    skip = EXTERNAL_TOPICS + DERIVED_TOPICS + (() if per_step else PER_STEP_TOPICS)
    out = [(name, typ, OFFERED_QOS[name]) for name, typ in tp.TYPES.items()
           if name not in skip]
    out += [(tp.shape_topic(s), tp.SHAPE_TYPE, SHAPE_QOS) for s in tp.STRUCTURES]
    out += [(tp.truck_state_topic(v), tp.TRUCK_STATE_TYPE, TRUCK_STATE_QOS)
            for v in vehicles]
    return out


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
        Topics to subscribe to now; ``qos`` (an rclpy QoSProfile or a
        :class:`~vbi_twin.QosSpec`) is the publishers' offer.
    patterns : sequence of str
        Name patterns of topics to discover on the graph (empty: no discovery).
    exclude : sequence of str
        Name patterns of topics never recorded (neither given nor discovered).
    discover_period_s : float
        Wall time between graph discoveries.
    depth : int
        Depth of the best-effort recording subscriptions (reliable offers are read keep all).
    defer : sequence of str
        Names among ``topics`` not subscribed now (nor discovered) but by
        :meth:`subscribe_deferred`.
    **writer_kwargs
        Passed to :class:`Rosbag2McapWriter` (``flush_interval_s``, ``compression``, ...).

    """

    def __init__(self, node: Any, path: Any, *, topics: Sequence[tuple] = (),
                 patterns: Sequence[str] = DEFAULT_PATTERNS, exclude: Sequence[str] = (),
                 discover_period_s: float = 0.5, depth: int = 1000,
                 defer: Sequence[str] = (), **writer_kwargs: Any) -> None:
        from rclpy.clock import Clock, ClockType
        self.node = node
        self.depth = int(depth)
        self.patterns = tuple(patterns)
        self.exclude = tuple(exclude) + DERIVED_TOPICS
        self.writer = Rosbag2McapWriter(path, **writer_kwargs)
        self._subs: Dict[str, Any] = {}
        #: (type, offers) of each subscribed topic, until its channel is written
        self._pending: Dict[str, Tuple[str, Optional[List[QosProfile]]]] = {}
        #: callbacks ``f(raw bytes)`` run after a message of the topic is written
        self._watch: Dict[str, Callable[[bytes], None]] = {}
        self.counts: Dict[str, int] = {}
        self._closed = False
        self._t_last = time.monotonic()
        #: topics given but not subscribed yet (see :meth:`subscribe_deferred`)
        self.deferred: Dict[str, tuple] = {}
        for item in topics:
            if item[0] in defer:
                self.deferred[item[0]] = tuple(item)
            else:
                self.subscribe(item[0], item[1], item[2] if len(item) > 2 else None)
        self._timer = None
        if self.patterns:
            self.discover()
            self._timer = node.create_timer(discover_period_s, self.discover,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- subscriptions ------------------------------------------------------------------------
    def _wanted(self, name: str) -> bool:
        return any(fnmatch.fnmatchcase(name, p) for p in self.patterns)

    def _excluded(self, name: str) -> bool:
        return any(fnmatch.fnmatchcase(name, p) for p in self.exclude)

    def watch(self, name: str, callback: Callable[[bytes], None]) -> None:
        """Call ``callback(raw CDR bytes)`` for every message of ``name`` once it is written."""
        self._watch[name] = callback

    def discover(self) -> List[str]:
        """Subscribe to new matching topics on the graph; return their names."""
        if self._closed:
            return []
        new = []
        for name, types in self.node.get_topic_names_and_types():
            if name in self._subs or name in self.deferred or not types \
                    or not self._wanted(name) or self._excluded(name):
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
        if name in self._subs or self._excluded(name):
            return
        cls = message_class(type_name)
        if isinstance(qos, QosSpec):
            offers = [QosProfile(history=qos.history, depth=qos.depth,
                                 reliability=qos.reliability, durability=qos.durability)]
        else:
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
        self._pending[name] = (type_name, offers or None)
        self.counts[name] = 0

        def on_raw(data: bytes, info: Any = None) -> None:
            self._on_raw(name, data, info)

        self._subs[name] = self.node.create_subscription(cls, name, on_raw, request, raw=True)

    def subscribe_deferred(self) -> List[str]:
        """Subscribe to the deferred topics now; return their names."""
        names = list(self.deferred)
        if not self._closed:
            for item in self.deferred.values():
                self.subscribe(item[0], item[1], item[2] if len(item) > 2 else None)
        self.deferred.clear()
        return names

    def publisher_count(self, name: str) -> int:
        """Return the publishers matched to the recording subscription of ``name`` (0: none)."""
        sub = self._subs.get(name)
        return sub.get_publisher_count() if sub is not None else 0

    def _on_raw(self, name: str, data: bytes, info: Any) -> None:
        if self._closed:
            return
        recv = src = None
        if isinstance(info, dict):
            recv = info.get('received_timestamp') or None
            src = info.get('source_timestamp') or None
        log = int(recv) if recv else time.time_ns()
        pending = self._pending.pop(name, None)
        if pending is not None:               # the channel, with the topic's first message
            self.writer.add_topic(name, *pending)
        self.writer.write(name, data, log, int(src) if src else log)
        self.counts[name] += 1
        self._t_last = time.monotonic()
        watch = self._watch.get(name)
        if watch is not None:
            watch(data)

    def drain(self) -> int:
        """Record what is queued in the subscriptions now; return how many messages."""
        n = 0
        for name, sub in list(self._subs.items()):
            n += drain_subscription(sub, lambda data, info, name=name:
                                    self._on_raw(name, data, info))
        return n

    def idle_s(self) -> float:
        """Wall seconds since the last recorded message (how settled the recording is)."""
        return time.monotonic() - self._t_last

    @property
    def topics(self) -> List[str]:
        """Subscribed topic names."""
        return sorted(self._subs)

    @property
    def recorded(self) -> Dict[str, int]:
        """Messages recorded per topic, for the topics that have any."""
        return {k: v for k, v in sorted(self.counts.items()) if v}

    def close(self) -> None:
        """Record what is still queued in the subscriptions, stop recording, finish the file."""
        if self._closed:
            return
        try:
            self.drain()
        except Exception as exc:  # noqa: BLE001 - the node may be shutting down
            _LOG.warning('taking the last queued messages: %s', exc)
        self._closed = True
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
        for sub in self._subs.values():
            try:
                self.node.destroy_subscription(sub)
            except Exception:  # noqa: BLE001 - the node may be shutting down
                pass
        self.writer.close()


def drain_subscription(sub: Any, callback: Callable[[Any, Any], None]) -> int:
    """
    Take every message queued in an rclpy subscription now, ``callback(msg, info)`` each.

    What the executor would hand over later, taken at once (before a subscription is destroyed:
    a sample its publisher has had acknowledged is then not lost).  Returns how many.
    """
    n = 0
    while True:
        with sub.handle:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
        if got is None:
            return n
        callback(*got)
        n += 1


def mcap_sink(node: Any, arg: str, discover_period_s: float = 0.5, *,
              topics: Sequence[tuple] = (), exclude: Sequence[str] = (),
              defer: Sequence[str] = (),
              patterns: Sequence[str] = DEFAULT_PATTERNS) -> TopicRecorder:
    """
    Open the recorder output ``mcap`` = ``PATH``: the twin topics of the graph, to ``PATH``.

    The node's configuration (``node.cfg``, if it has one) is stored as params-file YAML
    twice, where ``vbi-twin replay --resimulate`` finds it: in an MCAP metadata record
    ``vbi_twin`` (key ``config``) written when the file opens (so that a recording recovered
    after a crash keeps it), and in the rosbag2 metadata ``custom_data`` (key
    ``vbi_twin.config``) written when it is finished.  ``discover_period_s``: wall s between
    looks at the graph for new topics; ``topics``: subscribed at once (but those in
    ``defer``), ``exclude``: name patterns never recorded, ``patterns``: those discovered
    (:class:`TopicRecorder`; :func:`record_patterns` of a namespace).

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
        from vbi_twin.io.config_files import dump_yaml
        from vbi_twin.io.resimulate import CONFIG_KEY, METADATA_NAME
        text = dump_yaml(cfg)
        custom[CONFIG_KEY] = text
        records[METADATA_NAME] = {'config': text}
    return TopicRecorder(node, arg, topics=topics, exclude=exclude, custom_data=custom,
                         metadata=records, discover_period_s=discover_period_s, defer=defer,
                         patterns=patterns)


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


def rerun_sink(node: Any, arg: str, estimates: Sequence[str] = ()) -> Any:
    """
    Open the recorder output ``rerun`` = ``FILE.rrd`` | ``connect[=URL]`` | ``serve[=PORT]``.

    Uses ``node.model`` (if the node has one) for the corridor layout, the exaggeration and
    the virtual sensors; ``estimates``: the estimated parameters (a view each).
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
    kwargs: Dict[str, Any] = {'estimates': tuple(estimates)}
    dt = 0.001
    if model is not None:
        dt = float(model.dt)
        items = getattr(getattr(model.config, 'sensors', None), 'items', ()) or ()
        kwargs['sensors'] = {x.name: x.quantity for x in items}
        from vbi_twin.io.rerun_sink.ground import Ground
        layout, ground = CorridorLayout.from_model(model), Ground.from_config(model.config)
        w_ref = static_reference(model) or 0.005
        kwargs.update(layout=layout, w_ref=w_ref, ground=ground,
                      exaggeration=auto_exaggeration(layout, max(w_ref, ground.depth / 3.0)))
    sink = open_sink(**dest, **kwargs)
    if sink.url and dest.get('serve'):
        _LOG.warning('rerun: serving on %s (127.0.0.1 only)', sink.url)
    return RerunTopicSink(sink, dt=dt, config=model.config if model is not None else None)


__all__ = ['DEFAULT_PATTERNS', 'EXTERNAL_TOPICS', 'PER_STEP_TOPICS', 'TopicRecorder',
           'drain_subscription', 'mcap_sink', 'message_class', 'record_patterns', 'rerun_sink',
           'twin_topics']
