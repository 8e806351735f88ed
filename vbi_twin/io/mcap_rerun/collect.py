"""A recording's twin topics decoded into histories (:class:`Session`); its axle history."""

from __future__ import annotations

from dataclasses import dataclass
import logging
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.io.mcap_rosbag2 import Recording
from vbi_twin import topics as T
from vbi_twin.io.mcap_rerun import blocks as bk
from vbi_twin.io.mcap_rerun.roles import _stamp, decoder_for, topic_role
from vbi_twin.io.mcap_rerun.session import Session
from vbi_twin.protocol.blocks import Rejected

_LOG = logging.getLogger(__name__)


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
    _add_shape(s, name, t, xyz[:, 0], w)


def _add_shape(s: Session, name: str, t: float, x: np.ndarray, w: np.ndarray) -> None:
    """Append one shape (positions ``x`` m, deflections ``w`` m) at ``t`` to ``name``'s."""
    ts, xs, ws = s.shapes.setdefault(name, ([], [], []))
    ts.append(t)
    xs.append(x)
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
    _add_shape(s, arg or 'deck', t, data[:n], data[n:])


def _on_midspan_js(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    _check_joint_state(msg, effort=False)
    for n, w in zip(msg.name, msg.position):
        s.add_midspan(n, t, w)


def _on_contact_js(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    _check_joint_state(msg)
    sup = list(msg.effort) or [np.nan] * len(msg.position)
    for n, c, full in zip(msg.name, msg.position, sup):
        ts, cs, fs = s.contact.setdefault(n, ([], [], []))
        ts.append(t)
        cs.append(float(c))
        fs.append(float(full))


def _add_positions(series: dict, msg: Any, t: float) -> None:
    """Append each named position of a JointState at ``t`` to its ``(times, values)``."""
    _check_joint_state(msg, effort=False)
    for n, v in zip(msg.name, msg.position):
        ts, vs = series.setdefault(n, ([], []))
        ts.append(t)
        vs.append(float(v))


def _on_sensors_js(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    _add_positions(s.sensors, msg, t)


def _on_measured_js(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    _add_positions(s.measured, msg, t)


def _on_estimate(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
    import json
    try:
        doc = json.loads(msg.data)
    except ValueError as exc:
        raise MalformedMessage(f'estimate that is not JSON: {exc}') from None
    params = doc.get('parameters') if isinstance(doc, dict) else None
    if not isinstance(params, dict):
        raise MalformedMessage('estimate without a "parameters" object')
    t_s = doc.get('t_s')
    s.estimates.append((float(t_s) if isinstance(t_s, (int, float)) else t, params))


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


def _expanded(expand: Callable[[Any, bk.BlockContext], List[Any]], per_step: Handler
              ) -> Handler:
    """Return the handler of a block topic: ``per_step`` on each message ``expand`` makes."""
    def handle(s: Session, msg: Any, t: float, arg: Optional[str]) -> None:
        if s.blocks is None:
            raise MalformedMessage('a block topic with no axle names and time step')
        try:
            steps = expand(msg, s.blocks)
        except Rejected as exc:
            raise MalformedMessage(str(exc)) from None
        for one in steps:
            per_step(s, one, _stamp(one), arg)
    return handle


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
    ('contact_length', 'sensor_msgs/msg/JointState'): _on_contact_js,
    ('midspan', 'geometry_msgs/msg/PointStamped'): _on_midspan_point,
    ('impact_running', 'std_msgs/msg/Float64'): _on_running,
    ('impact_crossing', 'std_msgs/msg/Float64'): _on_crossing,
    ('diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'): _on_diagnostics,
    ('sensors', 'sensor_msgs/msg/JointState'): _on_sensors_js,
    ('measured', 'sensor_msgs/msg/JointState'): _on_measured_js,
    ('estimate', 'std_msgs/msg/String'): _on_estimate,
    ('axles_block', bk._ARRAY): _expanded(bk.expand_axles, _on_axles),
    ('surface_block', bk._ARRAY): _expanded(bk.expand_surface, _on_surface_js),
    ('steps', bk._ARRAY): _expanded(bk.expand_midspan, _on_midspan_js),
    ('sensors_block', bk._ARRAY): _expanded(bk.expand_sensors, _on_sensors_js),
}
#: Block role -> the per-step topic whose values it holds (read instead when recorded).
_PER_STEP_OF = {'axles_block': T.AXLES, 'surface_block': T.SURFACE, 'steps': T.MIDSPAN,
                'sensors_block': T.SENSORS}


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
        per_step = _PER_STEP_OF.get(r[0])
        if per_step is not None and bk.source_of(recording, per_step) == per_step:
            ignored[topic] = f'{info.type}; its values are read from {per_step}'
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
    if any(r.partition(':')[0] in _PER_STEP_OF for r in used.values()):
        s.blocks = bk.block_context(recording)
    for topic, why in skipped.items():
        _LOG.warning('skipping %s: %s', topic, why)
    for topic, typ in ignored.items():
        skipped[topic] = f'not drawn ({typ})'
    t_first: Optional[int] = None
    # a message with no stamp takes the last /clock before it; one logged before the first
    # /clock takes that first clock (the same whichever other topics the file holds)
    early = _first_clock(recording, [t for t in plan if plan[t][1] is _on_clock])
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
                t = s.clock if s.clock is not None else (
                    early if early is not None else (m.log_time_ns - t_first) * 1e-9)
            handler(s, msg, t, arg)
        except (ValueError, TypeError, AttributeError) as exc:
            bad.malformed += 1
            if bad.malformed == 1:
                bad.first_malformed = f'{m.topic} at log time {m.log_time_ns} ns: {exc}'
            if bad.malformed <= 5:
                _LOG.warning('skipping a malformed message on %s at %d ns: %s', m.topic,
                             m.log_time_ns, exc)
    s.sort_by_time()
    return s, used, skipped, bad.decode_errors


def _first_clock(recording: Recording, topics: List[str]) -> Optional[float]:
    """Return the sim time (s) of the first readable clock message of ``topics`` (or None)."""
    for m in recording.messages(topics) if topics else ():
        try:
            msg = decoder_for(recording, m.topic)(m.data)
            return float(msg.clock.sec) + 1e-9 * float(msg.clock.nanosec)
        except Exception:  # noqa: BLE001 - a clock that does not decode: the next one
            continue
    return None


def axle_history(recording: Recording, topic: str = T.AXLES) -> Dict[str, Any]:
    """
    Return the recorded axle states as arrays (for a replay that re-simulates the bridge).

    The states of ``topic``, or, when it is not recorded, those of ``/vbi/axles/block``
    (:func:`vbi_twin.io.mcap_rerun.blocks.per_step_messages`).  Returns ``t`` (n,) stamps
    (s), ``names`` (axle names, in order of first appearance), ``x``, ``xdot``, ``force``
    (n, n_axles) with NaN where an axle is absent from a message, and ``log_time_ns`` (n,).
    Messages in log-time order; a truncated file gives what is readable.
    """
    rows = []
    index: Dict[str, int] = {}
    for log_ns, msg in bk.per_step_messages(recording, topic):
        for n in msg.name:
            index.setdefault(n, len(index))
        t = _stamp(msg)
        rows.append((log_ns, t if t is not None else np.nan, list(msg.name),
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


def iter_roles() -> Iterable[str]:
    """Roles that have at least one handler."""
    return sorted({r for r, _ in HANDLERS})
