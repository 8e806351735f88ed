"""A run written as the twin's nodes publish it (topics, layouts, QoS), without ROS."""

from __future__ import annotations

from pathlib import Path
import time
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from vbi_twin.io.mcap_rosbag2 import QosProfile, Recording, Rosbag2McapWriter, cdr_encoder
from vbi_twin import topics as T
from vbi_twin.io.resimulate.recorded import _vehicle_of, CONFIG_KEY, METADATA_NAME, ResimulateError


def _offer(spec: T.QosSpec) -> QosProfile:
    """Return the recorded form of a QoS offer of :mod:`vbi_twin.topics`."""
    return QosProfile(history=spec.history, depth=spec.depth, reliability=spec.reliability,
                      durability=spec.durability)


#: Topic -> (type, offered QoS) of the per-step and fixed topics the nodes publish.
NODE_TOPICS = {topic: (T.topic_type(topic), T.OFFERED_QOS[topic]) for topic in (
    T.CLOCK, T.AXLES, T.AXLES_NEXT, T.SURFACE, T.SURFACE_SLOPE, T.MIDSPAN, T.IMPACT,
    T.IMPACT_CROSSING, T.DIAGNOSTICS)}


def _stamp(ns: int) -> Dict[str, int]:
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def write_twin_session(path: Union[str, Path], model: Any, result: Any, *,
                       source: Optional[Recording] = None, log_start_ns: Optional[int] = None,
                       axle_ids: Optional[Sequence[str]] = None, shape_period: float = 0.02,
                       slow_period: float = 0.01,
                       custom_data: Optional[Dict[str, str]] = None) -> Dict[str, int]:
    """
    Write a run as the twin's nodes publish it, in rosbag2's MCAP layout.

    The run is stepped again with :class:`~vbi_twin.core.stepper.CoupledStepper` (the
    staggered scheme of ``simulate()``; for an ``iterated`` configuration the written states
    are those of the staggered scheme) to get every published quantity:

    - every step: ``/clock``; ``/vbi/axles`` (x, dx/dt, contact force; the static loads at
      t = 0); ``/vbi/axles/next`` (kinematics two steps ahead); ``/vbi/surface`` (s, ds/dt,
      d2s/dt2 under each axle); ``/vbi/midspan`` (w, dw/dt, moment of deck and slabs);
    - every ``shape_period``: ``/vbi/<structure>/shape`` (PolygonStamped, points (x, 0, w))
      and ``/vbi/surface/slope`` (ds/dx);
    - every ``slow_period``: ``/vbi/trucks/<vehicle>/state`` (body z, dz/dt, d2z/dt2) and the
      running 1+IM ``/vbi/impact_factor`` (``result``'s dynamic over quasi-static maxima so
      far, once the static response reaches 10 % of its maximum);
    - at the end: ``/vbi/impact_factor/crossing`` (the run's 1+IM) and a ``/diagnostics``
      status with both 1+IM values.

    Parameters
    ----------
    path : path
        Output ``.mcap``.
    model : Model
        The run's model.
    result : Result
        Its :func:`~vbi_twin.core.simulate.simulate` result (1+IM, static responses).
    source : Recording, optional
        A recording whose offered QoS profiles are reused for the topics it has.
    log_start_ns : int, optional
        Log time (ns) of step 0 (default: now); log time = start + sim time.
    axle_ids : sequence of str, optional
        Axle names (default ``<vehicle>/<i>`` of the fleet).
    shape_period, slow_period : float
        Sim seconds between shape and between truck-state / running 1+IM messages.
    custom_data : dict, optional
        rosbag2 ``custom_data`` (e.g. the configuration under :data:`CONFIG_KEY`, which is
        also written when the file opens, as the metadata record :data:`METADATA_NAME`).

    Returns
    -------
    dict
        Messages written per topic.

    """
    from vbi_twin.core.responses import midspan_operators
    from vbi_twin.core.stepper import CoupledStepper
    from vbi_twin.io.rerun_sink import axle_labels, running_impact_factor
    ids = list(axle_ids) if axle_ids is not None else axle_labels(model)
    fleet = model.fleet
    if len(ids) != fleet.n_axles:
        raise ResimulateError(f'{len(ids)} axle names for {fleet.n_axles} axles')
    dt = model.dt
    n = model.n_steps
    t0 = int(log_start_ns if log_start_ns is not None else time.time_ns())
    topics = dict(NODE_TOPICS)
    structures = [s for s in T.STRUCTURES if model.structure.has(s)]
    for s in structures:
        topics[T.shape_topic(s)] = (T.SHAPE_TYPE, T.SHAPE_QOS)
    groups: Dict[str, List[int]] = {}
    for j, axle in enumerate(ids):
        groups.setdefault(_vehicle_of(axle), []).append(j)
    vehicle_rows = {v: np.array(rows, dtype=np.int64) for v, rows in groups.items()}
    for v in vehicle_rows:
        topics[T.truck_state_topic(v)] = (T.TRUCK_STATE_TYPE, T.TRUCK_STATE_QOS)
    enc = {typ: cdr_encoder(typ) for typ, _ in topics.values()}
    counts = {name: 0 for name in topics}
    every_shape = max(1, int(round(shape_period / dt)))
    every_slow = max(1, int(round(slow_period / dt)))
    ops = midspan_operators(model)
    mid_names, rows_w, rows_m = list(ops.names), ops.w, ops.moment
    running = running_impact_factor(result.deck_mid, result.deck_mid_static)
    cs = CoupledStepper(model)
    frame = T.FRAME
    custom = dict(custom_data or {})
    records = {METADATA_NAME: {'config': custom[CONFIG_KEY]}} if custom.get(CONFIG_KEY) else {}
    writer = Rosbag2McapWriter(path, flush_thread=False, flush_interval_s=3600.0,
                               custom_data=custom, metadata=records)
    with writer as w:
        for name, (typ, spec) in topics.items():
            offered = source.topics[name].offered_qos_profiles if (
                source is not None and name in source.topics
                and source.topics[name].type == typ
                and source.topics[name].offered_qos_profiles) else _offer(spec)
            w.add_topic(name, typ, offered)

        def put(name: str, msg: Dict[str, Any], ns: int) -> None:
            w.write(name, enc[topics[name][0]](msg), t0 + ns)
            counts[name] += 1

        def js(ns: int, names: Sequence[str], pos: Any, vel: Any = (), eff: Any = ()
               ) -> Dict[str, Any]:
            return {'header': {'stamp': _stamp(ns), 'frame_id': frame}, 'name': list(names),
                    'position': np.asarray(pos, dtype=float).tolist(),
                    'velocity': np.asarray(vel, dtype=float).tolist(),
                    'effort': np.asarray(eff, dtype=float).tolist()}

        def ns_of(k: int) -> int:
            return int(round(k * dt * 1e9))

        def outputs(k: int) -> None:
            ns = ns_of(k)
            b = cs.bridge
            put(T.CLOCK, {'clock': _stamp(ns)}, ns)
            put(T.MIDSPAN, js(ns, mid_names, rows_w @ b.u, rows_w @ b.v, rows_m @ b.u),
                ns)
            if k % every_shape == 0:
                for s in structures:
                    xs, ws = b.shape(s)
                    put(T.shape_topic(s), {'header': {'stamp': _stamp(ns), 'frame_id': frame},
                                           'polygon': {'points': [
                                               {'x': float(a), 'y': 0.0, 'z': float(c)}
                                               for a, c in zip(xs, ws)]}}, ns)
                if k > 0:
                    put(T.SURFACE_SLOPE, js(ns, ids, cs.surf[:, 3]), ns)
            if k % every_slow == 0:
                z = cs.fleet.z
                for v, rows in vehicle_rows.items():
                    put(T.truck_state_topic(v),
                        js(ns, [ids[r] for r in rows], z[rows, 0], z[rows, 1], z[rows, 2]), ns)
                if np.isfinite(running[k]):
                    put(T.IMPACT, {'data': float(running[k])}, ns)

        x0, xd0 = cs.fleet.kinematics(0.0)
        put(T.AXLES, js(0, ids, x0, xd0, fleet.static_loads), 0)
        for j in (1, 2):
            xj, xdj = cs.fleet.kinematics(j * dt)
            put(T.AXLES_NEXT, js(ns_of(j), ids, xj, xdj), ns_of(j))
        outputs(0)
        for k in range(1, n + 1):
            cs.step()
            ns = ns_of(k)
            put(T.SURFACE, js(ns, ids, cs.surf[:, 0], cs.surf[:, 1], cs.surf[:, 2]), ns)
            _, xd = cs.fleet.kinematics(k * dt)
            put(T.AXLES, js(ns, ids, cs.x, xd, cs.f), ns)
            xn, xdn = cs.fleet.kinematics((k + 2) * dt)
            put(T.AXLES_NEXT, js(ns_of(k + 2), ids, xn, xdn), ns)
            outputs(k)
        ns = ns_of(n)
        put(T.IMPACT_CROSSING, {'data': float(result.impact_factor)}, ns)
        put(T.DIAGNOSTICS, {'header': {'stamp': _stamp(ns), 'frame_id': ''}, 'status': [{
            'level': 0, 'name': 'vbi_replay: impact factor', 'message': 'resimulated run',
            'hardware_id': T.MONITOR_ID,
            'values': [{'key': 'state', 'value': 'finished'},
                       {'key': 'impact_factor', 'value': repr(float(result.impact_factor))},
                       {'key': 'impact_factor_moment',
                        'value': repr(float(result.impact_factor_moment))}]}]}, ns)
    return counts
