"""Twin messages as a node receives them, straight to a rerun sink."""

from __future__ import annotations

from collections import OrderedDict
import json
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from vbi_twin import topics as T
from vbi_twin.io.rerun_sink import RerunSink
from vbi_twin.io.rerun_sink.ground import log_contact_length
from vbi_twin.io.mcap_rerun.collect import _level, _LEVELS
from vbi_twin.io.mcap_rerun.roles import _pattern, topic_role

#: A truck state topic (``/vbi/trucks/<name>/state``); the name is the vehicle or the slot.
_TRUCK_STATE = _pattern(T.truck_state_topic('{name}'))
#: Axle position samples kept to pair with the truck states of the same stamp.
AXLE_SAMPLES = 256
#: Announcements kept per traffic slot.
SLOT_ANNOUNCEMENTS = 8


class RerunTopicSink:
    """
    Log twin messages to a :class:`RerunSink` as they arrive (the monitor's sink protocol).

    ``on_message(topic, msg, t)`` takes a decoded message (rclpy message objects work: only
    attributes are read) and its sim time ``t`` (s).  The roles are those of
    :data:`TOPIC_ROLES`; per-step roles (axles, midspan, running 1+IM, sensors; the rows of a
    ``/vbi/sensors/block``) are logged at most ``rate_hz`` times per second of sim time,
    shapes, crossings, estimates and diagnostics always.

    Parameters
    ----------
    sink : RerunSink
        The destination (already saving, connected or serving).
    rate_hz : float
        Decimation of the per-step topics (sim time); 0 logs every message.
    roles : mapping, optional
        Extra ``{topic: 'role[:arg]'}``.
    dt : float
        Time step (s) of the steps of a ``/vbi/sensors/block`` and of the traffic
        announcements.
    config : VbiConfig, optional
        The twin's configuration: its rigid-body vehicles' bodies are drawn from their truck
        state topics (:mod:`vbi_twin.io.mcap_rerun.bodies`).

    Rigid bodies go to ``/shapes/bodies/<name>`` as pitched outlines above the axles (the
    ``to-rrd`` drawing, :mod:`vbi_twin.io.rerun_sink.bodies`), at most ``rate_hz`` times per
    second: a configured vehicle's from the per-axle rows of ``/vbi/trucks/<name>/state``
    through its readout, a traffic slot's from the state's ``<slot>/body<b>/bounce`` and
    ``/pitch`` rows with the bodies of the slot's last ``/vbi/traffic/vehicles``
    announcement at or before the state's step (``axle_bodies``, ``body_x_cg``,
    ``hinges``; of the latest ``run`` announced: a reset's new run forgets the old one's);
    each at the axle positions of ``/vbi/axles`` of the same stamp (the latest ones when that
    stamp is not seen).

    """

    _DECIMATED = ('axles', 'midspan', 'impact_running', 'surface', 'sensors')

    def __init__(self, sink: RerunSink, rate_hz: float = 100.0,
                 roles: Optional[Mapping[str, str]] = None, dt: float = 0.001,
                 config: Optional[Any] = None) -> None:
        from vbi_twin.io.mcap_rerun.bodies import config_bodies
        self.sink = sink
        self.dt = float(dt)
        self.period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self.roles = dict(roles or {})
        self._role: Dict[str, Optional[Tuple[str, Optional[str]]]] = {}
        self._last: Dict[str, float] = {}
        self._surface: Dict[str, float] = {}
        self.logged = 0
        self.skipped: Dict[str, int] = {}
        built = config_bodies(config) if config is not None else None
        self._bodies = {vb.vehicle: vb for vb in built[1]} if built is not None else {}
        self._axle_x: 'OrderedDict[float, Dict[str, float]]' = OrderedDict()
        self._slots: Dict[str, List[Tuple[int, Dict[str, Any]]]] = {}
        self._run = 1               # the run of the announcements kept (vbi/reset: 2, 3, ...)
        self._drawn: Dict[str, bool] = {}
        sink.log_static(())

    def on_message(self, topic: str, msg: Any, t: float) -> None:
        """Log one message of ``topic`` at sim time ``t`` (s)."""
        if topic == T.TRAFFIC_VEHICLES:
            self._announce(topic, msg)
            return
        state = _TRUCK_STATE.match(topic)
        if state is not None:
            self._truck_state(topic, state.group('name'), msg, t)
            return
        if topic not in self._role:
            self._role[topic] = topic_role(topic, self.roles)
        r = self._role[topic]
        if r is None or r[0] in ('ignore', 'clock'):
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return
        role, arg = r
        if role == 'sensors_block':
            from vbi_twin.io.mcap_rerun.blocks import sensor_rows
            names, rows = sensor_rows(msg)
            for row in rows:
                self._sensors(topic, names, row[1:], row[0] * self.dt)
            return
        if role in ('sensors', 'measured'):
            self._sensors(topic, list(msg.name), msg.position, t, role == 'measured')
            return
        if role == 'surface':
            self._surface = {n: float(w) for n, w in zip(msg.name, msg.position)}
            return
        if role == 'axles':
            self._axle_x[round(t, 9)] = dict(zip(msg.name, np.asarray(msg.position, float)))
            if len(self._axle_x) > AXLE_SAMPLES:
                self._axle_x.popitem(last=False)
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
        elif role == 'contact_length':
            n = len(msg.position)
            log_contact_length(sink, list(msg.name), np.asarray(msg.position, dtype=float),
                               np.asarray(msg.effort, dtype=float) if len(msg.effort)
                               else np.full(n, np.nan))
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
        elif role == 'estimate':          # at the end of its crossing
            import json
            from vbi_twin.io.rerun_sink.sensors import log_estimate
            doc = json.loads(msg.data)
            if isinstance(doc.get('t_s'), (int, float)):
                sink.set_time(float(doc['t_s']))
            log_estimate(sink, doc.get('parameters', {}))
        elif role == 'diagnostics':
            for st in msg.status:
                lvl = _level(st.level)
                if lvl > 0:
                    sink.log_event(f'{st.name}: {st.message}', _LEVELS.get(lvl, 'WARN'))
        self.logged += 1

    def _sensors(self, topic: str, names: Any, values: Any, t: float,
                 measured: bool = False) -> None:
        """Log one step of the virtual (or measured) sensors, decimated to ``rate_hz``."""
        from vbi_twin.io.rerun_sink.sensors import log_sensors
        last = self._last.get(topic)
        if self.period and last is not None and t - last < self.period - 1e-9:
            return
        self._last[topic] = t
        self.sink.set_time(t)
        log_sensors(self.sink, self.sink.sensors, names, np.asarray(values, dtype=float),
                    measured)
        self.logged += 1

    def _announce(self, topic: str, msg: Any) -> None:
        """Keep a traffic vehicle's announcement for its slot's state messages."""
        from vbi_twin.core.slots import slot_name
        try:
            doc = json.loads(msg.data)
            entry = (int(doc['step']), doc)
            slot = slot_name(int(doc['slot']))
            run = int(doc.get('run', self._run))
        except Exception:  # noqa: BLE001 - a malformed announcement is not drawn
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return
        if run < self._run:         # (a late one of the run before a reset)
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return
        if run > self._run:         # vbi/reset: the steps start again, so do the slots
            self._run = run
            self._slots.clear()
        anns = self._slots.setdefault(slot, [])
        anns.append(entry)
        anns.sort(key=lambda e: e[0])
        del anns[:-SLOT_ANNOUNCEMENTS]

    def _truck_state(self, topic: str, name: str, msg: Any, t: float) -> None:
        """Draw the bodies of one truck state message (nothing for a per-axle vehicle)."""
        from vbi_twin.io.rerun_sink.bodies import (announced_outlines, log_outlines,
                                                   vehicle_outlines, view_amplitude)
        last = self._last.get(topic)
        if self.period and last is not None and t - last < self.period - 1e-9:
            return
        here = self._axle_x.get(round(t, 9))
        if here is None and self._axle_x:
            here = next(reversed(self._axle_x.values()))
        vb = self._bodies.get(name)
        anns = self._slots.get(name, ())
        k = int(round(t / self.dt))
        doc = next((d for step, d in reversed(anns) if step <= k), None)
        if here is None or (vb is None and doc is None):
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return
        sink = self.sink
        amp = view_amplitude(sink)
        joints = dict(zip(msg.name, msg.position))
        try:
            if vb is not None:
                ids = [f'{name}/{i}' for i in range(len(vb.axles))]
                strips = vehicle_outlines(sink, vb, np.array([here[i] for i in ids]),
                                          np.array([joints[i] for i in ids], dtype=float), amp)
            else:
                n = len(doc.get('axle_bodies') or ())
                x = np.array([here[f'{name}/{j}'] for j in range(n)])
                strips = announced_outlines(sink, name, doc, x, joints, amp)
        except (KeyError, TypeError, ValueError):   # joints or axles missing: not drawn
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return
        if not strips and not self._drawn.get(name):
            return
        self._last[topic] = t
        self._drawn[name] = bool(strips)    # (a sprung vehicle on the slot clears its bodies)
        sink.set_time(t)
        log_outlines(sink, strips, f'/shapes/bodies/{name}')
        self.logged += 1

    def close(self) -> None:
        """Flush and close the rerun destination."""
        self.sink.close()
