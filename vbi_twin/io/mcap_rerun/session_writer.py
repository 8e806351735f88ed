"""A session file of the suggested twin topics from an in-process run (tests, demos)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Sequence, Tuple
from typing import Union

import numpy as np

from vbi_twin.io.mcap_rosbag2 import Rosbag2McapWriter, cdr_encoder
from vbi_twin import topics as T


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
