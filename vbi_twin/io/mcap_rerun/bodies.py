"""
Rigid-body vehicles of a recording drawn by ``to-rrd``: the truck state topics to outlines.

A recording whose stored configuration has rigid-body vehicles
(:mod:`vbi_twin.core.vehicle_models`) and holds their state topics
(``/vbi/trucks/<vehicle>/state``: the body displacement above each axle, joint
``<vehicle>/<i>``) gets each body drawn as in the in-process output
(:mod:`vbi_twin.io.rerun_sink.bodies`): bounce and pitch from the per-axle joints through the
vehicle's readout, the vehicle's place from the recorded axle positions of the same stamp.

A traffic recording's slots (``slotNN``) carry one vehicle after another: each slot's state
topic is drawn with the bodies of the vehicle announced last on ``/vbi/traffic/vehicles`` for
that slot at or before the state's step (its ``axle_bodies``, ``body_x_cg``, ``hinges``; a
sprung vehicle, or an announcement without them, is not drawn), bounce and pitch straight from
the state's ``slotNN/body<b>/...`` joints.
"""

from __future__ import annotations

import bisect
import json
from types import SimpleNamespace
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from vbi_twin import topics as T
from vbi_twin.io.mcap_rerun.roles import _stamp, decoder_for


def send_bodies(sink: Any, recording: Any, cfg: Optional[Any], session: Any,
                points_rate_hz: float = 50.0) -> Tuple[int, List[str]]:
    """
    Draw the recorded rigid bodies on ``sink``; return the rows and the state topics read.

    Nothing without a stored configuration, rigid-body vehicles or their state topics.
    """
    if cfg is None:
        return 0, []
    from vbi_twin.io.rerun_sink.bodies import series_outlines, vehicle_outlines, view_amplitude
    built = config_bodies(cfg)
    if built is None:
        return 0, []
    fleet, bodies = built
    axles: Dict[float, Dict[str, float]] = {}
    for t, x, names in zip(session.axle_t, session.axle_x, session.axle_names):
        axles[round(t, 9)] = dict(zip(names, np.asarray(x, dtype=float)))
    amp = view_amplitude(sink)
    rows: Dict[float, List[np.ndarray]] = {}
    step = 1.0 / points_rate_hz if points_rate_hz > 0 else 0.0
    used = _slot_bodies(sink, recording, cfg, list(fleet.names), axles, rows, step, amp)
    for vb in bodies:
        topic = T.truck_state_topic(vb.vehicle)
        if topic not in recording.topics:
            continue
        ids = [f'{vb.vehicle}/{i}' for i in range(len(vb.axles))]
        decode = decoder_for(recording, topic)
        last = -np.inf
        for m in recording.messages([topic]):
            try:
                msg = decode(m.data)
                t = _stamp(msg)
                y = dict(zip(msg.name, msg.position))
            except Exception:  # noqa: BLE001 - a bad message is not drawn
                continue
            here = axles.get(round(t, 9)) if t is not None else None
            if here is None or t - last < step - 1e-9 \
                    or not all(i in y and i in here for i in ids):
                continue
            last = t
            rows.setdefault(round(t, 9), []).extend(vehicle_outlines(
                sink, vb, np.array([here[i] for i in ids]), np.array([y[i] for i in ids]),
                amp))
        used.append(topic)
    ts = sorted(rows)
    return series_outlines(sink, ts, [rows[t] for t in ts]), used


def config_bodies(cfg: Any) -> Optional[Tuple[Any, List[Any]]]:
    """
    Return the fleet of a configuration and its rigid-body vehicles' drawing data.

    ``(fleet, [VehicleBodies, ...])``
    (:func:`~vbi_twin.io.rerun_sink.bodies.vehicle_bodies`); None when the configuration
    builds no fleet.
    """
    from vbi_twin.core.vehicles import build_fleet
    from vbi_twin.io.rerun_sink.bodies import vehicle_bodies
    try:
        fleet = build_fleet(cfg.vehicles, cfg.corridor_length, cfg.solver.gravity,
                            cfg.solver.tyres)
        return fleet, vehicle_bodies(SimpleNamespace(config=cfg, fleet=fleet))
    except Exception:  # noqa: BLE001 - a configuration that builds no fleet draws no body
        return None


def _announcements(recording: Any) -> Dict[int, List[Tuple[int, Dict[str, Any]]]]:
    """Slot -> ``(step, announcement)`` of the recorded vehicle announcements, by step."""
    out: Dict[int, List[Tuple[int, Dict[str, Any]]]] = {}
    info = recording.topics.get(T.TRAFFIC_VEHICLES)
    if info is None or info.type != 'std_msgs/msg/String':
        return out
    decode = decoder_for(recording, T.TRAFFIC_VEHICLES)
    for m in recording.messages([T.TRAFFIC_VEHICLES]):
        try:
            doc = json.loads(decode(m.data).data)
            out.setdefault(int(doc['slot']), []).append((int(doc['step']), doc))
        except Exception:  # noqa: BLE001 - a malformed announcement is not drawn
            continue
    for anns in out.values():
        anns.sort(key=lambda e: e[0])
    return out


def _slot_bodies(sink: Any, recording: Any, cfg: Any, names: List[str],
                 axles: Dict[float, Dict[str, float]], rows: Dict[float, List[np.ndarray]],
                 step: float, amp: float) -> List[str]:
    """Add the outlines of the slots' rigid-body vehicles to ``rows``; return the topics."""
    from vbi_twin.io.rerun_sink.bodies import announced_outlines
    anns = _announcements(recording)
    used = []
    dt = float(cfg.solver.dt)
    for slot, slot_anns in sorted(anns.items()):
        if not 0 <= slot < len(names):
            continue
        name = names[slot]
        topic = T.truck_state_topic(name)
        if topic not in recording.topics:
            continue
        starts = [k for k, _ in slot_anns]
        decode = decoder_for(recording, topic)
        last = -np.inf
        drawn = False
        for m in recording.messages([topic]):
            try:
                msg = decode(m.data)
                t = _stamp(msg)
                i = bisect.bisect_right(starts, int(round(t / dt))) - 1
                here = axles.get(round(t, 9))
                if i < 0 or here is None or t - last < step - 1e-9:
                    continue
                doc = slot_anns[i][1]
                n = len(doc.get('axle_bodies') or ())
                x = [here[f'{name}/{j}'] for j in range(n)]
                strips = announced_outlines(sink, name, doc, np.array(x),
                                            dict(zip(msg.name, msg.position)), amp)
            except Exception:  # noqa: BLE001 - a bad message or announcement is not drawn
                continue
            if strips:
                last, drawn = t, True
                rows.setdefault(round(t, 9), []).extend(strips)
        if drawn:
            used.append(topic)
    return used
