"""
Recorded twin sessions (MCAP) to rerun, without ROS: ``vbi-twin to-rrd``.

Which topic means what is one table, :data:`TOPIC_ROLES`: a topic pattern (``{name}`` matches one
name part, e.g. ``/vbi/{name}/shape``), the role of the topic, and the role's argument.  The
messages of a role are read by the handler registered for ``(role, message type)`` in
:data:`HANDLERS`; a topic that matches no row, or whose type has no handler, is skipped with a
warning.  To follow a change of the node topics, edit the table (or pass ``--map TOPIC=ROLE``).

Roles and the fields read (SI units; vertical displacement up +, contact force compression +):

==================  =================================  ======================================
role                message types                      fields
==================  =================================  ======================================
``clock``           rosgraph_msgs/Clock                sim time for messages without a stamp
``axles``           sensor_msgs/JointState             ``name`` axle names, ``position`` x (m),
                                                       ``effort`` contact force (N)
``surface``         sensor_msgs/JointState             ``position`` surface displacement under
                                                       each axle (m), same names as ``axles``
``shape``           visualization_msgs/Marker,         points ``(x, y, z)``: x road coordinate,
                    geometry_msgs/PolygonStamped,      z (else y) deflection (m);
                    std_msgs/Float64MultiArray         multi-array: x values then w values
``midspan``         sensor_msgs/JointState             ``name`` deck/deck_static/slab1/slab2,
                                                       ``position`` deflection (m)
                    std_msgs/Float64,                  the value / ``point.z``; the series name
                    geometry_msgs/PointStamped         is the role argument
``impact_running``  std_msgs/Float64                   running 1+IM
``impact_crossing`` std_msgs/Float64                   1+IM of a finished crossing
``diagnostics``     diagnostic_msgs/DiagnosticArray    statuses with a level above OK or with
                                                       values, to ``/events``
``ignore``          any                                not drawn (no warning)
==================  =================================  ======================================

The time of a message on the ``sim_time`` timeline is its ``header.stamp`` (sim time), else the
latest ``/clock``, else its log time from the start of the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import logging
from pathlib import Path
import re
import time
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple
from typing import Union

import numpy as np

from vbi_twin.io.mcap_rosbag2 import Recording, Rosbag2McapWriter, ScanReport, cdr_encoder
from vbi_twin.io.outputs import check_output
from vbi_twin.io.rerun_sink import CorridorLayout, RerunSink, auto_exaggeration
from vbi_twin import cdr, topics as T

_LOG = logging.getLogger(__name__)

#: ``(topic pattern, role, argument)``; first match wins.  ``{name}`` captures one name part and
#: becomes the argument when the argument is None.
TOPIC_ROLES: List[Tuple[str, str, Optional[str]]] = [
    (T.CLOCK, 'clock', None),
    (T.AXLES, 'axles', None),
    (T.SURFACE, 'surface', None),
    (T.shape_topic('{name}'), 'shape', None),
    (T.MIDSPAN, 'midspan', None),
    ('/vbi/{name}/midspan', 'midspan', None),
    (T.IMPACT, 'impact_running', None),
    ('/vbi/impact_factor/running', 'impact_running', None),
    (T.IMPACT_CROSSING, 'impact_crossing', None),
    ('/vbi/crossing/impact_factor', 'impact_crossing', None),
    (T.DIAGNOSTICS, 'diagnostics', None),
    # twin topics that are not drawn (skipped without a warning)
    (T.AXLES_NEXT, 'ignore', None),
    (T.SURFACE_SLOPE, 'ignore', None),
    (T.truck_state_topic('{name}'), 'ignore', None),
]


def _pattern(p: str) -> 're.Pattern[str]':
    return re.compile('^' + re.escape(p).replace(r'\{name\}', '(?P<name>[^/]+)') + '$')


def topic_role(topic: str, extra: Optional[Mapping[str, str]] = None
               ) -> Optional[Tuple[str, Optional[str]]]:
    """
    Role and argument of a topic from ``extra`` (``{topic: 'role[:arg]'}``) or the table.

    Returns None for a topic with no role.
    """
    if extra and topic in extra:
        role, _, arg = extra[topic].partition(':')
        return role, (arg or None)
    for pat, role, arg in TOPIC_ROLES:
        m = _pattern(pat).match(topic)
        if m:
            return role, arg if arg is not None else m.groupdict().get('name')
    return None


#: Message type -> fast decoder of little-endian CDR bytes (:mod:`vbi_twin.cdr`; bytes that are
#: not such a message raise ValueError); anything else is decoded from its recorded schema.
FAST_DECODERS = cdr.DECODERS


def decoder_for(recording: Recording, topic: str, fast: bool = True) -> Callable[[bytes], Any]:
    """
    Return a decoder of a topic's messages: a fast one for the per-step types, else mcap_ros2.

    The fast decoders read little-endian CDR (what ROS 2 publishes on x86 and ARM); a
    big-endian message falls back to the schema decoder.
    """
    generic = recording.decoder(topic)
    fast_dec = FAST_DECODERS.get(recording.topics[topic].type) if fast else None
    if fast_dec is None:
        return generic

    def decode(b: bytes) -> Any:
        if b[1:2] == b'\x01':
            return fast_dec(b)
        return generic(b)

    return decode


def _stamp(msg: Any) -> Optional[float]:
    h = getattr(msg, 'header', None)
    if h is None:
        return None
    s = h.stamp
    return float(s.sec) + 1e-9 * float(s.nanosec)


@dataclass
class Session:
    """Histories collected from a recording (times in s of sim time, SI values)."""

    clock: Optional[float] = None
    midspan: Dict[str, Tuple[List[float], List[float]]] = field(default_factory=dict)
    force: Dict[str, Tuple[List[float], List[float]]] = field(default_factory=dict)
    axle_t: List[float] = field(default_factory=list)
    axle_x: List[np.ndarray] = field(default_factory=list)
    axle_names: List[Tuple[str, ...]] = field(default_factory=list)
    surface: Dict[Tuple[float, str], float] = field(default_factory=dict)
    shapes: Dict[str, Tuple[List[float], List[np.ndarray], List[np.ndarray]]] = field(
        default_factory=dict)
    running: Tuple[List[float], List[float]] = field(default_factory=lambda: ([], []))
    crossing: Tuple[List[float], List[float]] = field(default_factory=lambda: ([], []))
    events: List[Tuple[float, str, str]] = field(default_factory=list)

    def add_midspan(self, name: str, t: float, w: float) -> None:
        """Append one midspan sample."""
        ts, ws = self.midspan.setdefault(name, ([], []))
        ts.append(t)
        ws.append(float(w))


Handler = Callable[[Session, Any, float, Optional[str]], None]


def _on_clock(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    s.clock = float(msg.clock.sec) + 1e-9 * float(msg.clock.nanosec)


class MalformedMessage(ValueError):
    """A decoded message whose fields do not fit together (e.g. 3 positions for 2 names)."""


def _check_joint_state(msg: Any, effort: bool = True) -> None:
    """Raise :class:`MalformedMessage` unless the arrays have one value per name."""
    n = len(msg.name)
    pos = len(msg.position)
    if n and pos != n:
        raise MalformedMessage(f'{pos} positions for {n} names')
    if effort and len(msg.effort) not in (0, pos):
        raise MalformedMessage(f'{len(msg.effort)} efforts for {pos} positions')


def _on_axles(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    _check_joint_state(msg)
    names = tuple(msg.name) or tuple(f'axle{i}' for i in range(len(msg.position)))
    x = np.asarray(msg.position, dtype=float)
    s.axle_t.append(t)
    s.axle_x.append(x)
    s.axle_names.append(names)
    for n, f in zip(names, msg.effort):
        ts, fs = s.force.setdefault(n, ([], []))
        ts.append(t)
        fs.append(float(f))


def _on_surface_js(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    _check_joint_state(msg, effort=False)
    for n, w in zip(msg.name, msg.position):
        s.surface[(round(t, 9), n)] = float(w)


def _shape_from_points(s: Session, name: str, t: float, pts: Sequence[Any]) -> None:
    if pts:
        _shape_from_xyz(s, name, t, np.array([[p.x, p.y, p.z] for p in pts], dtype=float))


def _shape_from_xyz(s: Session, name: str, t: float, xyz: np.ndarray) -> None:
    if not len(xyz):
        return
    w = xyz[:, 2] if np.any(xyz[:, 2]) or not np.any(xyz[:, 1]) else xyz[:, 1]
    ts, xs, ws = s.shapes.setdefault(name, ([], [], []))
    ts.append(t)
    xs.append(xyz[:, 0])
    ws.append(w)


def _on_shape_marker(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    _shape_from_points(s, arg or msg.ns or 'deck', t, msg.points)


def _on_shape_polygon(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    xyz = getattr(msg, 'xyz', None)
    if xyz is None:
        _shape_from_points(s, arg or 'deck', t, msg.polygon.points)
    else:
        _shape_from_xyz(s, arg or 'deck', t, xyz)


def _on_shape_array(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    data = np.asarray(msg.data, dtype=float)
    if data.size < 2 or data.size % 2:
        return
    n = data.size // 2
    ts, xs, ws = s.shapes.setdefault(arg or 'deck', ([], [], []))
    ts.append(t)
    xs.append(data[:n])
    ws.append(data[n:])


def _on_midspan_js(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    _check_joint_state(msg, effort=False)
    for n, w in zip(msg.name, msg.position):
        s.add_midspan(n, t, w)


def _on_midspan_float(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    s.add_midspan(arg or 'deck', t, msg.data)


def _on_midspan_point(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    s.add_midspan(arg or 'deck', t, msg.point.z)


def _on_running(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    s.running[0].append(t)
    s.running[1].append(float(msg.data))


def _on_crossing(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    s.crossing[0].append(t)
    s.crossing[1].append(float(msg.data))


_LEVELS = {0: 'INFO', 1: 'WARN', 2: 'ERROR', 3: 'WARN'}


def _level(value: Any) -> int:
    if isinstance(value, (bytes, bytearray)):
        return value[0] if value else 0
    return int(value)


def _on_diagnostics(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    for st in msg.status:
        values = ', '.join(f'{kv.key}={kv.value}' for kv in st.values)
        lvl = _level(st.level)
        if lvl > 0 or values:
            s.events.append((t, _LEVELS.get(lvl, 'INFO'),
                             f'{st.name}: {st.message}' + (f' ({values})' if values else '')))


#: ``(role, message type) -> handler(session, decoded message, t, argument)``.
HANDLERS: Dict[Tuple[str, str], Handler] = {
    ('clock', 'rosgraph_msgs/msg/Clock'): _on_clock,
    ('axles', 'sensor_msgs/msg/JointState'): _on_axles,
    ('surface', 'sensor_msgs/msg/JointState'): _on_surface_js,
    ('shape', 'visualization_msgs/msg/Marker'): _on_shape_marker,
    ('shape', 'geometry_msgs/msg/PolygonStamped'): _on_shape_polygon,
    ('shape', 'std_msgs/msg/Float64MultiArray'): _on_shape_array,
    ('midspan', 'sensor_msgs/msg/JointState'): _on_midspan_js,
    ('midspan', 'std_msgs/msg/Float64'): _on_midspan_float,
    ('midspan', 'geometry_msgs/msg/PointStamped'): _on_midspan_point,
    ('impact_running', 'std_msgs/msg/Float64'): _on_running,
    ('impact_crossing', 'std_msgs/msg/Float64'): _on_crossing,
    ('diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'): _on_diagnostics,
}


@dataclass
class ConversionReport:
    """What ``to-rrd`` read and wrote."""

    source: ScanReport
    used: Dict[str, str]
    skipped: Dict[str, str]
    rows: Dict[str, int]
    decode_errors: int
    seconds: float
    exaggeration: float = 1.0
    malformed: int = 0
    malformed_first: str = ''
    output: Optional[str] = None

    def describe(self) -> str:
        """Lines for users."""
        lines = [self.source.describe()]
        for topic, role in sorted(self.used.items()):
            lines.append(f'  {topic}: {role}')
        for topic, why in sorted(self.skipped.items()):
            lines.append(f'  skipped {topic}: {why}')
        if self.decode_errors:
            lines.append(f'  {self.decode_errors} messages could not be decoded (skipped)')
        if self.malformed:
            lines.append(f'  {self.malformed} malformed messages skipped (first: '
                         f'{self.malformed_first})')
        if self.output is not None:
            lines.append(f'  rerun rows: {self.rows}; {self.seconds:.2f} s')
        return '\n'.join(lines)


@dataclass
class BadMessages:
    """Messages of a conversion that were skipped: not decodable, or malformed."""

    decode_errors: int = 0
    malformed: int = 0
    first_malformed: str = ''


def collect(recording: Recording, roles: Optional[Mapping[str, str]] = None,
            fast: bool = True, bad: Optional[BadMessages] = None
            ) -> Tuple[Session, Dict[str, str], Dict[str, str], int]:
    """
    Decode the recording's twin topics into a :class:`Session`.

    A message that does not decode, or whose fields do not fit together (a JointState with
    more positions than names, ...), is skipped, counted in ``bad`` and logged (the first
    five of each kind).

    Returns ``(session, used {topic: role}, skipped {topic: reason}, decode errors)``.
    """
    bad = bad if bad is not None else BadMessages()
    s = Session()
    used: Dict[str, str] = {}
    skipped: Dict[str, str] = {}
    ignored: Dict[str, str] = {}
    plan: Dict[str, Tuple[Callable[[bytes], Any], Handler, Optional[str]]] = {}
    for topic, info in recording.topics.items():
        r = topic_role(topic, roles)
        if r is None:
            skipped[topic] = f'no role for this topic ({info.type})'
            continue
        if r[0] == 'ignore':
            ignored[topic] = info.type
            continue
        handler = HANDLERS.get((r[0], info.type))
        if handler is None:
            skipped[topic] = f'role {r[0]} cannot read {info.type}'
            continue
        try:
            dec = decoder_for(recording, topic, fast)
        except Exception as exc:  # noqa: BLE001 - a bad schema skips the topic, not the file
            skipped[topic] = f'schema cannot be parsed ({exc})'
            continue
        plan[topic] = (dec, handler, r[1])
        used[topic] = r[0] + (f':{r[1]}' if r[1] else '')
    for topic, why in skipped.items():
        _LOG.warning('skipping %s: %s', topic, why)
    for topic, typ in ignored.items():
        skipped[topic] = f'not drawn ({typ})'
    t_first: Optional[int] = None
    for m in recording.messages(plan.keys()):
        if t_first is None:
            t_first = m.log_time_ns
        dec, handler, arg = plan[m.topic]
        try:
            msg = dec(m.data)
        except Exception as exc:  # noqa: BLE001 - one bad message is skipped
            bad.decode_errors += 1
            if bad.decode_errors <= 5:
                _LOG.warning('cannot decode a message on %s at %d ns: %s', m.topic,
                             m.log_time_ns, exc)
            continue
        try:
            t = _stamp(msg)
            if t is None:
                t = s.clock if s.clock is not None else (m.log_time_ns - t_first) * 1e-9
            handler(s, msg, t, arg)
        except (ValueError, TypeError, AttributeError) as exc:
            bad.malformed += 1
            if bad.malformed == 1:
                bad.first_malformed = f'{m.topic} at log time {m.log_time_ns} ns: {exc}'
            if bad.malformed <= 5:
                _LOG.warning('skipping a malformed message on %s at %d ns: %s', m.topic,
                             m.log_time_ns, exc)
    return s, used, skipped, bad.decode_errors


def layout_from_session(s: Session) -> Optional[CorridorLayout]:
    """Corridor spans from the x extents of the recorded shapes (None without shapes)."""
    spans = []
    for name, (_, xs, _) in s.shapes.items():
        if xs:
            spans.append((name, float(np.min(xs[0])), float(np.max(xs[0]))))
    if not spans:
        return None
    return CorridorLayout(tuple(sorted(spans, key=lambda sp: sp[1])))


def _decimate(t: Sequence[float], rate_hz: float) -> np.ndarray:
    """Indexes of samples at most ``rate_hz`` apart (all when rate_hz <= 0)."""
    t = np.asarray(t, dtype=float)
    if rate_hz <= 0.0 or len(t) < 2:
        return np.arange(len(t))
    keep, last = [], -np.inf
    step = 1.0 / rate_hz - 1e-9
    for i, ti in enumerate(t):
        if ti - last >= step:
            keep.append(i)
            last = ti
    return np.array(keep, dtype=int)


def send_session(sink: RerunSink, s: Session, points_rate_hz: float = 50.0) -> Dict[str, int]:
    """Log a collected session to ``sink`` (columns); return the rows per kind."""
    rows: Dict[str, int] = {}
    sink.log_static(list(s.force.keys()))
    for name, (t, w) in s.midspan.items():
        rows[f'midspan/{name}'] = sink.series_midspan(name, t, w)
    for name, (t, f) in s.force.items():
        rows[f'contact_force/{name}'] = sink.series_contact_force(name, t, f)
    if s.running[0]:
        rows['impact_factor/running'] = sink.series_impact_factor(*s.running)
    if s.crossing[0]:
        rows['impact_factor/crossing'] = sink.series_crossings(*s.crossing)
    for name, (t, x, w) in s.shapes.items():
        rows[f'shapes/{name}'] = sink.series_shapes(name, t, x, w)
    if s.axle_t:
        idx = _decimate(s.axle_t, points_rate_hz)
        ts = [s.axle_t[i] for i in idx]
        xs = [s.axle_x[i] for i in idx]
        names = [s.axle_names[i] for i in idx]
        ws = [np.array([s.surface.get((round(t, 9), n), 0.0) for n in nm])
              for t, nm in zip(ts, names)]
        rows['shapes/axles'] = sink.series_axles(ts, xs, ws, names)
    for t, level, text in s.events:
        sink.rec.set_time('sim_time', duration=t)
        sink.log_event(text, level)
    rows['events'] = len(s.events)
    return rows


def mcap_to_rrd(mcap: Union[str, Path], rrd: Union[str, Path], *,
                exaggeration: Optional[float] = None, points_rate_hz: float = 50.0,
                roles: Optional[Mapping[str, str]] = None) -> ConversionReport:
    """
    Convert a recorded session to an ``.rrd`` file with the default blueprint.

    Reads what is readable of a truncated file (``report.source`` says what); malformed
    messages are skipped and counted.  Nothing is written when the file holds no readable
    message or none on a twin topic (``report.output`` is then None).

    Raises
    ------
    NotMcapError
        ``mcap`` is not an MCAP file.
    OutputPathError
        ``rrd`` cannot be written, or is ``mcap``.

    """
    t0 = time.perf_counter()
    check_output(rrd, [mcap])
    rec = Recording(mcap)
    bad = BadMessages()
    s, used, skipped, errors = collect(rec, roles, bad=bad)
    if not rec.report.messages or not used:
        return ConversionReport(rec.report, used, skipped, {}, errors,
                                time.perf_counter() - t0, 1.0, bad.malformed,
                                bad.first_malformed, None)
    layout = layout_from_session(s)
    w_ref = 0.0
    for key in ('deck_static', 'deck'):
        if key in s.midspan and s.midspan[key][1]:
            w_ref = float(np.max(np.abs(s.midspan[key][1])))
            break
    if w_ref == 0.0 and 'deck' in s.shapes and s.shapes['deck'][2]:
        w_ref = float(max(np.max(np.abs(w)) for w in s.shapes['deck'][2]))
    w_ref = w_ref or 0.005
    exag = exaggeration if exaggeration is not None else (
        auto_exaggeration(layout, w_ref) if layout is not None else 100.0)
    sink = RerunSink(application_id='vbi_twin', exaggeration=exag, layout=layout, w_ref=w_ref)
    sink.save(rrd)
    rows = send_session(sink, s, points_rate_hz)
    sink.close()
    return ConversionReport(rec.report, used, skipped, rows, errors, time.perf_counter() - t0,
                            exag, bad.malformed, bad.first_malformed, str(rrd))


def axle_history(recording: Recording, topic: str = T.AXLES) -> Dict[str, Any]:
    """
    Return the recorded axle states as arrays (for a replay that re-simulates the bridge).

    Returns ``t`` (n,) stamps (s), ``names`` (axle names, in order of first appearance),
    ``x``, ``xdot``, ``force`` (n, n_axles) with NaN where an axle is absent from a message,
    and ``log_time_ns`` (n,).  Messages in log-time order; a truncated file gives what is
    readable.
    """
    dec = decoder_for(recording, topic)
    rows = []
    index: Dict[str, int] = {}
    for m in recording.messages([topic]):
        msg = dec(m.data)
        for n in msg.name:
            index.setdefault(n, len(index))
        t = _stamp(msg)
        rows.append((m.log_time_ns, t if t is not None else np.nan, list(msg.name),
                     np.asarray(msg.position, dtype=float), np.asarray(msg.velocity, dtype=float),
                     np.asarray(msg.effort, dtype=float)))
    n, na = len(rows), len(index)
    out = {k: np.full((n, na), np.nan) for k in ('x', 'xdot', 'force')}
    t = np.full(n, np.nan)
    log = np.zeros(n, dtype=np.int64)
    for i, (lt, ti, names, x, v, f) in enumerate(rows):
        t[i], log[i] = ti, lt
        cols = [index[nm] for nm in names]
        for key, arr in (('x', x), ('xdot', v), ('force', f)):
            if len(arr) == len(cols):
                out[key][i, cols] = arr
    return {'t': t, 'names': list(index), 'log_time_ns': log, **out}


# --------------------------------------------------------------------------------------------
# Live: messages as a node receives them, straight to a rerun sink
# --------------------------------------------------------------------------------------------

class RerunTopicSink:
    """
    Log twin messages to a :class:`RerunSink` as they arrive (the monitor's sink protocol).

    ``on_message(topic, msg, t)`` takes a decoded message (rclpy message objects work: only
    attributes are read) and its sim time ``t`` (s).  The roles are those of
    :data:`TOPIC_ROLES`; per-step roles (axles, midspan, running 1+IM) are logged at most
    ``rate_hz`` times per second of sim time, shapes, crossings and diagnostics always.

    Parameters
    ----------
    sink : RerunSink
        The destination (already saving, connected or serving).
    rate_hz : float
        Decimation of the per-step topics (sim time); 0 logs every message.
    roles : mapping, optional
        Extra ``{topic: 'role[:arg]'}``.

    """

    _DECIMATED = ('axles', 'midspan', 'impact_running', 'surface')

    def __init__(self, sink: RerunSink, rate_hz: float = 100.0,
                 roles: Optional[Mapping[str, str]] = None) -> None:
        self.sink = sink
        self.period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self.roles = dict(roles or {})
        self._role: Dict[str, Optional[Tuple[str, Optional[str]]]] = {}
        self._last: Dict[str, float] = {}
        self._surface: Dict[str, float] = {}
        self.logged = 0
        self.skipped: Dict[str, int] = {}
        sink.log_static(())

    def on_message(self, topic: str, msg: Any, t: float) -> None:
        """Log one message of ``topic`` at sim time ``t`` (s)."""
        if topic not in self._role:
            self._role[topic] = topic_role(topic, self.roles)
        r = self._role[topic]
        if r is None or r[0] in ('ignore', 'clock'):
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return
        role, arg = r
        if role == 'surface':
            self._surface = {n: float(w) for n, w in zip(msg.name, msg.position)}
            return
        if role in self._DECIMATED and self.period:
            last = self._last.get(topic)
            if last is not None and t - last < self.period - 1e-9:
                return
            self._last[topic] = t
        sink = self.sink
        sink.set_time(t)
        if role == 'axles':
            names = list(msg.name)
            w = [self._surface.get(n, 0.0) for n in names]
            sink.log_axles(np.asarray(msg.position, dtype=float),
                           np.asarray(msg.effort, dtype=float) if len(msg.effort) else None,
                           w, names)
        elif role == 'midspan':
            if hasattr(msg, 'name'):
                for n, w in zip(msg.name, msg.position):
                    sink.log_midspan(n, float(w))
            else:
                sink.log_midspan(arg or 'deck', float(getattr(msg, 'data', np.nan)))
        elif role == 'shape':
            if hasattr(msg, 'polygon'):
                pts = msg.polygon.points
            else:
                pts = msg.points
            if not len(pts):
                return
            xyz = np.array([[p.x, p.y, p.z] for p in pts], dtype=float)
            w = xyz[:, 2] if np.any(xyz[:, 2]) or not np.any(xyz[:, 1]) else xyz[:, 1]
            sink.log_shape(arg or 'deck', xyz[:, 0], w)
        elif role == 'impact_running':
            sink.log_impact_factor(float(msg.data))
        elif role == 'impact_crossing':
            sink.log_crossing(float(msg.data))
        elif role == 'diagnostics':
            for st in msg.status:
                lvl = _level(st.level)
                if lvl > 0:
                    sink.log_event(f'{st.name}: {st.message}', _LEVELS.get(lvl, 'WARN'))
        self.logged += 1

    def close(self) -> None:
        """Flush and close the rerun destination."""
        self.sink.close()


# --------------------------------------------------------------------------------------------
# A session file of the suggested topics, from an in-process run (tests, benchmarks, demos)
# --------------------------------------------------------------------------------------------

#: Types of the suggested topics written by :func:`write_session_mcap`.
SESSION_TOPICS = {topic: T.topic_type(topic) for topic in (
    T.CLOCK, T.AXLES, T.SURFACE, T.MIDSPAN, *(T.shape_topic(s) for s in T.STRUCTURES),
    T.IMPACT, T.IMPACT_CROSSING, T.DIAGNOSTICS)}


def _time(t: float) -> Dict[str, int]:
    ns = int(round(t * 1e9))
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def write_session_mcap(path: Union[str, Path], result: Any, model: Any, *,
                       repeats: int = 1, shape_rate_hz: float = 50.0,
                       epoch_s: float = 1.7e9,
                       extra: Sequence[Tuple[str, str, float, Dict[str, Any]]] = (),
                       **writer_kwargs: Any) -> Dict[str, int]:
    """
    Write an MCAP session of the suggested twin topics from an in-process run.

    The topics and message layouts of the bridge and monitor nodes (vbi_twin.nodes.messages):
    ``/clock``, ``/vbi/axles``, ``/vbi/surface``, ``/vbi/midspan`` (JointState) at every step,
    ``/vbi/impact_factor`` at every step once defined, shapes ``/vbi/<name>/shape``
    (PolygonStamped, points ``(x, 0, w)``) at ``shape_rate_hz``, ``/vbi/impact_factor/crossing``
    and a ``/diagnostics`` status at the end of each crossing.  The
    crossing is repeated ``repeats`` times back to back (sim time keeps running).  Log times
    are ``epoch_s`` + sim time (ns).  ``extra`` adds messages ``(topic, type, t, fields)`` of
    other topics.  Returns the messages written per topic.
    """
    from vbi_twin.io.rerun_sink import axle_labels, running_impact_factor, sample_shapes
    enc = {topic: cdr_encoder(typ) for topic, typ in SESSION_TOPICS.items()}
    names = axle_labels(model)
    t = np.asarray(result.t, dtype=float)
    dt = float(t[1] - t[0]) if len(t) > 1 else float(model.dt)
    period = t[-1] + dt
    every = max(1, int(round(1.0 / (shape_rate_hz * dt))))
    shp = sample_shapes(model, every, len(t) - 1)
    shape_at = {int(round(ts / dt)): k for k, ts in enumerate(shp['t'])}
    run = running_impact_factor(result.deck_mid, result.deck_mid_static)
    wheel = np.asarray(result.wheel, dtype=float)
    counts = {topic: 0 for topic in SESSION_TOPICS}
    frame = T.FRAME
    with Rosbag2McapWriter(path, **writer_kwargs) as w:
        for topic, typ in SESSION_TOPICS.items():
            w.add_topic(topic, typ)
        for topic, typ, _, _ in extra:
            w.add_topic(topic, typ)
            enc.setdefault(topic, cdr_encoder(typ))
            counts.setdefault(topic, 0)

        epoch_ns = int(round(epoch_s * 1e9))

        def put(topic: str, msg: Dict[str, Any], ts: float) -> None:
            w.write(topic, enc[topic](msg), epoch_ns + int(round(ts * 1e9)))
            counts[topic] += 1

        for r in range(int(repeats)):
            for k, tk in enumerate(t):
                ts = r * period + tk
                stamp = _time(ts)
                head = {'stamp': stamp, 'frame_id': frame}
                put(T.CLOCK, {'clock': stamp}, ts)
                put(T.AXLES, {'header': head, 'name': names,
                              'position': result.x[k].tolist(), 'velocity': [],
                              'effort': result.contact_force[k].tolist()}, ts)
                put(T.SURFACE, {'header': head, 'name': names,
                                'position': wheel[k].tolist(), 'velocity': [],
                                'effort': []}, ts)
                put(T.MIDSPAN, {'header': head,
                                'name': ['deck', 'deck_static', 'slab1', 'slab2'],
                                'position': [float(result.deck_mid[k]),
                                             float(result.deck_mid_static[k]),
                                             float(result.slab1_mid[k]),
                                             float(result.slab2_mid[k])],
                                'velocity': [], 'effort': []}, ts)
                if np.isfinite(run[k]):
                    put(T.IMPACT, {'data': float(run[k])}, ts)
                j = shape_at.get(k)
                if j is not None:
                    for name, (xs, ws) in shp['shapes'].items():
                        put(T.shape_topic(name), _polygon(head, xs, ws[j]), ts)
            ts = r * period + t[-1]
            for topic, _, te, fields in extra:
                put(topic, fields, r * period + te)
            put(T.IMPACT_CROSSING, {'data': float(result.impact_factor)}, ts)
            put(T.DIAGNOSTICS, {'header': {'stamp': _time(ts), 'frame_id': ''}, 'status': [{
                'level': 0, 'name': T.MONITOR_ID, 'message': 'crossing finished',
                'hardware_id': 'vbi_twin',
                'values': [{'key': 'impact_factor',
                            'value': f'{result.impact_factor:.6f}'}]}]}, ts)
    return counts


def _polygon(head: Dict[str, Any], xs: np.ndarray, ws: np.ndarray) -> Dict[str, Any]:
    return {'header': head, 'polygon': {'points': [
        {'x': float(x), 'y': 0.0, 'z': float(v)} for x, v in zip(xs, ws)]}}


def iter_roles() -> Iterable[str]:
    """Roles that have at least one handler."""
    return sorted({r for r, _ in HANDLERS})
