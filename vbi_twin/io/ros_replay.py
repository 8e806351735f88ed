"""
Replaying a recorded session on ROS 2, like ``ros2 bag play``: ``vbi-twin replay``.

Every selected topic of the recording gets a publisher of its recorded type, and its messages
are published as the recorded CDR bytes (``Publisher.publish(bytes)``: rclpy hands them to the
middleware as they are) at their recorded log times, offsets from the first message scaled
by ``1 / rate``.

- QoS: reliability and durability of the recorded offers (``offered_qos_profiles``; reliable
  or transient-local only if every recorded publisher offered it, as rosbag2 does), history
  keep-last with the recorded depth; keep-all becomes keep-last 1000, so that a slow reader
  cannot block the replay.  Deadlines, lifespans and liveliness stay at the defaults.
- ``/clock`` (rosgraph_msgs/Clock): the recorded ``/clock`` messages when the file has them
  (whatever ``topics`` says); otherwise a clock synthesized from the log time of the playback
  position, published ``clock_rate_hz`` times per wall second (as ``ros2 bag play --clock``).
- Topics whose type is not installed, whose message encoding is not ``cdr``, or whose
  installed type hash differs from the recorded one are skipped with a warning.

rclpy is imported here only; the rest of :mod:`vbi_twin.io` does not need ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import logging
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import yaml

from vbi_twin.io.mcap_rosbag2 import (
    RecordedMessage, Recording, default_resolver, playback_schedule)
from vbi_twin import topics as T

_LOG = logging.getLogger(__name__)

CLOCK_TOPIC = T.CLOCK
CLOCK_TYPE = T.TYPES[T.CLOCK]
#: Depth that replaces a recorded keep-all history.
KEEP_ALL_DEPTH = 1000

# rosbag2 metadata before version 9 wrote the policies as integers (rmw enum values)
_HISTORY_INT = {0: 'system_default', 1: 'keep_last', 2: 'keep_all'}
_RELIABILITY_INT = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 4: 'best_available'}
_DURABILITY_INT = {0: 'system_default', 1: 'transient_local', 2: 'volatile',
                   4: 'best_available'}


def _name(value: Any, ints: Dict[int, str]) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return ints.get(value, 'unknown')
    return str(value).lower()


def qos_from_offers(offers: Sequence[Dict[str, Any]]) -> Any:
    """
    Return the QoS profile of a replay publisher from the recorded offers (as rosbag2 does).

    Parameters
    ----------
    offers : sequence of dict
        The parsed ``offered_qos_profiles`` of a channel (may be empty).

    Returns
    -------
    rclpy.qos.QoSProfile
        Reliable / transient local only if every offer is; keep-last with the largest
        recorded depth (at least 1; keep-all becomes keep-last :data:`KEEP_ALL_DEPTH`).

    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    offers = [o for o in offers if isinstance(o, dict)]
    if not offers:
        return QoSProfile(depth=10)
    rel = [_name(o.get('reliability', 'reliable'), _RELIABILITY_INT) for o in offers]
    dur = [_name(o.get('durability', 'volatile'), _DURABILITY_INT) for o in offers]
    hist = [_name(o.get('history', 'keep_last'), _HISTORY_INT) for o in offers]
    depth = 1
    for o, h in zip(offers, hist):
        try:
            d = int(o.get('depth', 10))
        except (TypeError, ValueError):
            d = 10
        depth = max(depth, KEEP_ALL_DEPTH if h == 'keep_all' else d)
    reliable = all(r == 'reliable' for r in rel)
    latched = all(d == 'transient_local' for d in dur)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _offers(text: str) -> List[Dict[str, Any]]:
    """Parse a channel's ``offered_qos_profiles`` YAML (a list; [] if unreadable)."""
    try:
        doc = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        return []
    return [o for o in doc if isinstance(o, dict)] if isinstance(doc, list) else []


def message_class(type_name: str) -> Any:
    """
    Python class of ``pkg/msg/Type``.

    Raises
    ------
    LookupError
        The type is not installed.

    """
    import importlib
    pkg, _, name = type_name.replace('/msg/', '/').partition('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise LookupError(f'message type {type_name} is not installed ({exc})') from None


@dataclass
class PlayPlan:
    """What will be published: ``topics`` {name: (type, class, QoS)} and the skipped ones."""

    topics: Dict[str, Tuple[str, Any, Any]]
    skipped: Dict[str, str]
    clock: str  # 'recorded', 'synthesized' or 'none'


def plan(recording: Recording, topics: Optional[Sequence[str]] = None,
         clock: bool = True) -> PlayPlan:
    """
    Choose the topics to replay and their publishers' types and QoS.

    Parameters
    ----------
    recording : Recording
        The opened file.
    topics : sequence of str, optional
        Only these topics (``/clock`` is added when the file has it and ``clock`` is True).
    clock : bool
        Publish ``/clock`` (recorded or synthesized).

    """
    resolver = default_resolver()
    want = None if topics is None else set(topics)
    skipped: Dict[str, str] = {}
    if want is not None:
        for name in sorted(want - set(recording.topics)):
            skipped[name] = 'not in the recording'
    out: Dict[str, Tuple[str, Any, Any]] = {}
    for name, info in recording.topics.items():
        is_clock = name == CLOCK_TOPIC and info.type == CLOCK_TYPE
        if want is not None and name not in want and not (is_clock and clock):
            continue
        if name == CLOCK_TOPIC and not clock:
            skipped[name] = 'no clock requested'
            continue
        if not info.message_count:
            skipped[name] = 'no readable messages'
            continue
        if info.message_encoding != 'cdr':
            skipped[name] = f'message encoding {info.message_encoding!r} (cdr only)'
            continue
        try:
            cls = message_class(info.type)
        except LookupError as exc:
            skipped[name] = f'unknown type: {exc}'
            continue
        installed = resolver.type_hash(info.type)
        if info.type_hash and installed and info.type_hash != installed:
            skipped[name] = (f'{info.type} has changed since the recording (type hash '
                             f'{info.type_hash} recorded, {installed} installed)')
            continue
        out[name] = (info.type, cls, qos_from_offers(_offers(info.offered_qos_profiles)))
    if not clock:
        mode = 'none'
    elif CLOCK_TOPIC in out:
        mode = 'recorded'
    else:
        mode = 'synthesized'
        if CLOCK_TOPIC in recording.topics:
            skipped.setdefault(CLOCK_TOPIC, 'not a rosgraph_msgs/msg/Clock topic')
    for name, why in skipped.items():
        _LOG.warning('replay: skipping %s: %s', name, why)
    return PlayPlan(out, skipped, mode)


@dataclass
class PlayReport:
    """Outcome of :meth:`Player.run`."""

    published: Dict[str, int]
    skipped: Dict[str, str]
    clock: str
    clock_messages: int = 0
    loops: int = 0
    wall_s: float = 0.0
    max_late_s: float = 0.0
    interrupted: bool = False
    rate: float = 1.0
    start_s: float = 0.0
    waited_s: float = 0.0
    unmatched: List[str] = field(default_factory=list)

    @property
    def messages(self) -> int:
        """Messages published (recorded ones; the synthesized clock not counted)."""
        return sum(self.published.values())

    def describe(self) -> str:
        """Lines for users."""
        lines = [f'published {self.messages} messages on {len(self.published)} topics in '
                 f'{self.wall_s:.2f} s ({self.loops} pass{"es" if self.loops != 1 else ""}, '
                 f'rate {self.rate:g}, start {self.start_s:g} s; latest message '
                 f'{1e3 * self.max_late_s:.1f} ms behind schedule)'
                 + ('; interrupted' if self.interrupted else '')]
        for name, n in sorted(self.published.items()):
            lines.append(f'  {name}: {n}')
        if self.clock == 'synthesized':
            lines.append(f'  /clock: {self.clock_messages} synthesized from the log time')
        for name, why in sorted(self.skipped.items()):
            lines.append(f'  skipped {name}: {why}')
        return '\n'.join(lines)


class Player:
    """
    Publishes a recording on ROS 2 with its recorded timing.

    Parameters
    ----------
    recording : Recording
        The opened file.
    play_plan : PlayPlan
        Topics and QoS (:func:`plan`).
    rate : float
        Speed factor (2 = twice as fast), > 0.
    start_s : float
        Skip the first ``start_s`` seconds (log time) of the recording.
    loop : bool
        Start again at the end, until stopped.
    clock_rate_hz : float
        Rate (per wall second) of the synthesized ``/clock``.
    node_name : str
        Name of the replay node.
    domain_id : int, optional
        ROS domain (default: ``ROS_DOMAIN_ID``).

    """

    def __init__(self, recording: Recording, play_plan: PlayPlan, *, rate: float = 1.0,
                 start_s: float = 0.0, loop: bool = False, clock_rate_hz: float = 100.0,
                 node_name: str = 'vbi_replay', domain_id: Optional[int] = None) -> None:
        if not rate > 0.0:
            raise ValueError(f'rate {rate!r}: expected > 0')
        if not clock_rate_hz > 0.0:
            raise ValueError(f'clock rate {clock_rate_hz!r}: expected > 0')
        self.recording = recording
        self.plan = play_plan
        self.rate = float(rate)
        self.start_s = float(start_s)
        self.loop = bool(loop)
        self.clock_period = 1.0 / float(clock_rate_hz)
        self.node_name = node_name
        self.domain_id = domain_id
        self._messages: List[RecordedMessage] = list(recording.messages(list(play_plan.topics)))

    def run(self, stop: Callable[[], bool] = lambda: False, *, wait_for_subscribers: float = 0.0,
            delay_s: float = 0.0, ack_timeout_s: float = 2.0) -> PlayReport:
        """
        Publish until the end (or, with ``loop``, until ``stop()`` is true).

        Parameters
        ----------
        stop : callable
            Polled between messages (at least every 50 ms); true ends the replay.
        wait_for_subscribers : float
            Wall seconds to wait, at most, until every publisher has a subscriber.
        delay_s : float
            Wall seconds between setting up the publishers and the first message.
        ack_timeout_s : float
            Wall seconds to wait at the end for reliable readers to acknowledge.

        """
        import rclpy
        from rclpy.duration import Duration
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        rep = PlayReport({n: 0 for n in self.plan.topics}, dict(self.plan.skipped),
                         self.plan.clock, rate=self.rate, start_s=self.start_s)
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = None
        try:
            node = rclpy.create_node(self.node_name, context=ctx)
            pubs = {name: node.create_publisher(cls, name, qos)
                    for name, (_, cls, qos) in self.plan.topics.items()}
            clock_pub = None
            if self.plan.clock == 'synthesized':
                # reliable keep-last 1: matches best-effort and reliable clock readers
                clock_pub = node.create_publisher(
                    Clock, CLOCK_TOPIC,
                    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
            every = list(pubs.values()) + ([clock_pub] if clock_pub is not None else [])
            t_wait = time.monotonic()
            if wait_for_subscribers > 0.0:
                end = t_wait + wait_for_subscribers
                while time.monotonic() < end and not stop():
                    if all(p.get_subscription_count() > 0 for p in every):
                        break
                    time.sleep(0.01)
                rep.unmatched = sorted(p.topic_name for p in every
                                       if p.get_subscription_count() == 0)
            if delay_s > 0.0:
                _sleep_until(time.monotonic() + delay_s, stop)
            rep.waited_s = time.monotonic() - t_wait
            t0 = time.monotonic()
            while not stop():
                sent = self._pass(pubs, clock_pub, Clock, rep, stop)
                rep.loops += 1
                if not self.loop or not sent:
                    break
            rep.interrupted = bool(stop())
            rep.wall_s = time.monotonic() - t0
            if not rep.interrupted and ack_timeout_s > 0.0:
                end = time.monotonic() + ack_timeout_s
                for p in every:
                    left = end - time.monotonic()
                    if left <= 0.0:
                        break
                    try:
                        p.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
                    except Exception:  # noqa: BLE001 - best effort at exit
                        pass
        finally:
            if node is not None:
                node.destroy_node()
            ctx.try_shutdown()
        return rep

    def _pass(self, pubs: Dict[str, Any], clock_pub: Any, clock_cls: Any, rep: PlayReport,
              stop: Callable[[], bool]) -> int:
        """Publish one pass over the recording; return the messages published."""
        msgs = self._messages
        sent = 0
        if not msgs:
            return sent
        t_first = msgs[0].log_time_ns + int(round(self.start_s * 1e9))
        wall0 = time.monotonic()
        next_tick = 0.0
        clock = clock_cls() if clock_pub is not None else None

        def tick(offset: float) -> None:
            ns = t_first + int(round(offset * self.rate * 1e9))
            clock.clock.sec, clock.clock.nanosec = divmod(ns, 1_000_000_000)
            clock_pub.publish(clock)
            rep.clock_messages += 1

        last = 0.0
        for offset, m in playback_schedule(msgs, self.rate, self.start_s):
            if stop():
                return sent
            while True:
                now = time.monotonic() - wall0
                due = min(offset, now)
                if clock is not None and next_tick <= due:
                    if due - next_tick > self.clock_period:   # behind: no burst of old ticks
                        next_tick += (due - next_tick) // self.clock_period * self.clock_period
                    tick(next_tick)
                    next_tick += self.clock_period
                    continue
                wait = offset - now
                if wait <= 0.0:
                    break
                if stop():
                    return sent
                if clock is not None:
                    wait = min(wait, next_tick - now)
                time.sleep(min(max(wait, 0.0), 0.05))
            pubs[m.topic].publish(m.data)
            rep.published[m.topic] += 1
            sent += 1
            rep.max_late_s = max(rep.max_late_s, time.monotonic() - wall0 - offset)
            last = offset
        if clock is not None and sent:
            tick(last)  # the clock ends at the last message
        return sent


def _sleep_until(deadline: float, stop: Callable[[], bool]) -> None:
    while not stop():
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        time.sleep(min(left, 0.05))
