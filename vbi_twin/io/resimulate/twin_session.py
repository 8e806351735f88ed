"""A run written as the twin's nodes publish it (topics, layouts, QoS), without ROS."""

from __future__ import annotations

from pathlib import Path
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from vbi_twin.io.mcap_rosbag2 import QosProfile, Recording, Rosbag2McapWriter, cdr_encoder
from vbi_twin import topics as T
from vbi_twin.qos import OFFERED_QOS, QosSpec, SHAPE_QOS, TRUCK_STATE_QOS
from vbi_twin.io.resimulate.recorded import _vehicle_of, CONFIG_KEY, METADATA_NAME, ResimulateError
from vbi_twin.protocol.truck_states import StateReadout
from vbi_twin.protocol.truck_vehicles import BodyState


def _offer(spec: QosSpec) -> QosProfile:
    """Return the recorded form of a QoS offer of :mod:`vbi_twin.topics`."""
    return QosProfile(history=spec.history, depth=spec.depth, reliability=spec.reliability,
                      durability=spec.durability)


#: Topic -> (type, offered QoS) of the per-step and fixed topics the nodes publish.
NODE_TOPICS = {topic: (T.topic_type(topic), OFFERED_QOS[topic]) for topic in (
    T.CLOCK, T.AXLES, T.AXLES_NEXT, T.SURFACE, T.SURFACE_SLOPE, T.MIDSPAN, T.IMPACT,
    T.IMPACT_CROSSING, T.DIAGNOSTICS)}


def _owners(model: Any, vehicle_rows: Dict[str, np.ndarray]
            ) -> Tuple[Tuple[Any, ...], List[Tuple[str, np.ndarray]]]:
    """
    Return the state messages' vehicles: ``(owners, per_axle)``.

    ``owners``: the :data:`~vbi_twin.protocol.truck_vehicles.Owner` of each named vehicle
    whose axles are those of one configured vehicle (read by
    :class:`~vbi_twin.protocol.truck_states.StateReadout`, bodies and beams included);
    ``per_axle``: ``(name, axle rows)`` of the names whose axles span several configured
    vehicles (their per-axle rows only).
    """
    owners, per_axle = [], []
    which = np.asarray(model.fleet.vehicle)
    for name, rows in vehicle_rows.items():
        of = np.unique(which[rows])
        if len(of) == 1:
            owners.append((name, rows, rows, model.config.vehicles[int(of[0])]))
        else:
            per_axle.append((name, rows))
    return tuple(owners), per_axle


def _stamp(ns: int) -> Dict[str, int]:
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def write_twin_session(path: Union[str, Path], model: Any, result: Any, *,
                       source: Optional[Recording] = None, log_start_ns: Optional[int] = None,
                       axle_ids: Optional[Sequence[str]] = None, shape_period: float = 0.02,
                       slow_period: float = 0.01,
                       custom_data: Optional[Dict[str, str]] = None,
                       axle_velocities: bool = True, repeats: int = 1,
                       extra: Sequence[Tuple[str, str, float, Dict[str, Any]]] = (),
                       **writer_kwargs: Any) -> Dict[str, int]:
    """
    Write a run as the twin's nodes publish it, in rosbag2's MCAP layout.

    Every published quantity is read from ``result``: its histories and its snapshots of the
    coupled state at every step (``simulate(cfg, model, snapshot_every=1)``), so that the
    file holds the run of ``result``'s coupling scheme:

    - every step: ``/clock``; ``/vbi/axles`` (x, dx/dt, contact force; the static loads at
      t = 0); ``/vbi/axles/next`` (kinematics two steps ahead); ``/vbi/surface`` (s, ds/dt,
      d2s/dt2 under each axle); ``/vbi/midspan`` (w, dw/dt, moment of deck and slabs);
    - every ``shape_period``: ``/vbi/<structure>/shape`` (PolygonStamped, points (x, 0, w))
      and ``/vbi/surface/slope`` (ds/dx);
    - every ``slow_period``: ``/vbi/trucks/<vehicle>/state`` (body z, dz/dt, d2z/dt2 above
      each axle, then a rigid-body vehicle's bounce and pitch of each body and of each
      walking beam, as the truck node reads them:
      :class:`~vbi_twin.protocol.truck_states.StateReadout`) and the running 1+IM
      ``/vbi/impact_factor`` (``result``'s dynamic over quasi-static maxima so far, once the
      static response reaches 10 % of its maximum);
    - at the end: ``/vbi/impact_factor/crossing`` (the run's 1+IM) and a ``/diagnostics``
      status "crossing finished" with both 1+IM values.

    Each topic is offered with the QoS of the node that publishes it.

    Parameters
    ----------
    path : path
        Output ``.mcap``.
    model : Model
        The run's model.
    result : Result
        Its :func:`~vbi_twin.core.simulate.simulate` result, with snapshots at every step.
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
    axle_velocities : bool
        False leaves the velocities out of ``/vbi/axles`` (a recorder that keeps positions
        and forces only).
    repeats : int
        The crossing written that many times back to back (sim time keeps running).
    extra : sequence of (topic, type, t, fields)
        Messages of other topics, at sim time ``t`` (s) of each crossing.
    **writer_kwargs
        Passed on to :class:`Rosbag2McapWriter`.

    Returns
    -------
    dict
        Messages written per topic.

    Raises
    ------
    ValueError
        If ``result`` has no snapshot of every step.

    """
    from vbi_twin.core.responses import midspan_operators
    from vbi_twin.core.stepper import deflected_shape, FleetStepper
    from vbi_twin.io.rerun_sink import axle_labels, running_impact_factor
    ids = list(axle_ids) if axle_ids is not None else axle_labels(model)
    fleet = model.fleet
    kinematics = FleetStepper(fleet, model.structure.nm, model.profile).kinematics
    if len(ids) != fleet.n_axles:
        raise ResimulateError(f'{len(ids)} axle names for {fleet.n_axles} axles')
    snaps = result.snapshots
    if snaps is None:
        raise ValueError('the result has no snapshots: simulate it with snapshot_every=1')
    rows = snaps.rows(1)
    dt = model.dt
    k0 = int(snaps.steps[0])
    n = int(snaps.steps[-1])
    t0 = int(log_start_ns if log_start_ns is not None else time.time_ns())
    topics = dict(NODE_TOPICS)
    structures = [s for s in T.STRUCTURES if model.structure.has(s)]
    for s in structures:
        topics[T.shape_topic(s)] = (T.SHAPE_TYPE, SHAPE_QOS)
    groups: Dict[str, List[int]] = {}
    for j, axle in enumerate(ids):
        groups.setdefault(_vehicle_of(axle), []).append(j)
    vehicle_rows = {v: np.array(r, dtype=np.int64) for v, r in groups.items()}
    for v in vehicle_rows:
        topics[T.truck_state_topic(v)] = (T.TRUCK_STATE_TYPE, TRUCK_STATE_QOS)
    owners, per_axle = _owners(model, vehicle_rows)
    readout = StateReadout(ids, model.config.solver.tyres)
    enc = {typ: cdr_encoder(typ) for typ, _ in topics.values()}
    counts = {name: 0 for name in topics}
    every_shape = max(1, int(round(shape_period / dt)))
    every_slow = max(1, int(round(slow_period / dt)))
    ops = midspan_operators(model)
    mid_names, rows_w, rows_m = list(ops.names), ops.w, ops.moment
    running = running_impact_factor(result.deck_mid, result.deck_mid_static)
    frame = T.FRAME
    custom = dict(custom_data or {})
    records = {METADATA_NAME: {'config': custom[CONFIG_KEY]}} if custom.get(CONFIG_KEY) else {}
    options = {'flush_thread': False, 'flush_interval_s': 3600.0, **writer_kwargs}
    writer = Rosbag2McapWriter(path, custom_data=custom, metadata=records, **options)
    period_ns = int(round((n - k0 + 1) * dt * 1e9))
    with writer as w:
        for name, (typ, spec) in topics.items():
            offered = source.topics[name].offered_qos_profiles if (
                source is not None and name in source.topics
                and source.topics[name].type == typ
                and source.topics[name].offered_qos_profiles) else _offer(spec)
            w.add_topic(name, typ, offered)
        for topic, typ, _, _ in extra:
            w.add_topic(topic, typ)
            enc.setdefault(typ, cdr_encoder(typ))
            topics.setdefault(topic, (typ, None))
            counts.setdefault(topic, 0)
        shift = 0

        def put(name: str, msg: Dict[str, Any], ns: int) -> None:
            w.write(name, enc[topics[name][0]](msg), t0 + shift + ns)
            counts[name] += 1

        def stamp(ns: int) -> Dict[str, int]:
            return _stamp(shift + ns)

        def js(ns: int, names: Sequence[str], pos: Any, vel: Any = (), eff: Any = ()
               ) -> Dict[str, Any]:
            return {'header': {'stamp': stamp(ns), 'frame_id': frame}, 'name': list(names),
                    'position': np.asarray(pos, dtype=float).tolist(),
                    'velocity': np.asarray(vel, dtype=float).tolist(),
                    'effort': np.asarray(eff, dtype=float).tolist()}

        def ns_of(k: int) -> int:
            return int(round(k * dt * 1e9))

        def step(k: int) -> None:
            r = k - k0
            i = rows[r]
            ns = ns_of(k)
            u, surf = snaps.u[i], snaps.surf[i]
            put(T.CLOCK, {'clock': stamp(ns)}, ns)
            if k > k0:
                put(T.SURFACE, js(ns, ids, surf[:, 0], surf[:, 1], surf[:, 2]), ns)
            _, xd = kinematics(k * dt)
            put(T.AXLES, js(ns, ids, result.x[r], xd if axle_velocities else (),
                            result.contact_force[r]), ns)
            for j in ((1, 2) if k == k0 else (2,)):
                xn, xdn = kinematics((k + j) * dt)
                put(T.AXLES_NEXT, js(ns_of(k + j), ids, xn, xdn), ns_of(k + j))
            put(T.MIDSPAN, js(ns, mid_names, rows_w @ u, rows_w @ snaps.v[i], rows_m @ u), ns)
            if k % every_shape == 0:
                for s in structures:
                    xs, ws = deflected_shape(model.structure, s, u)
                    put(T.shape_topic(s), {'header': {'stamp': stamp(ns), 'frame_id': frame},
                                           'polygon': {'points': [
                                               {'x': float(a), 'y': 0.0, 'z': float(c)}
                                               for a, c in zip(xs, ws)]}}, ns)
                if k > k0:
                    put(T.SURFACE_SLOPE, js(ns, ids, surf[:, 3]), ns)
            if k % every_slow == 0:
                z = snaps.z[i]
                for st in readout.states(BodyState(k, z, owners)):
                    put(T.truck_state_topic(st.vehicle),
                        js(ns, st.names, st.z[:, 0], st.z[:, 1], st.z[:, 2]), ns)
                for v, vr in per_axle:
                    put(T.truck_state_topic(v),
                        js(ns, [ids[q] for q in vr], z[vr, 0], z[vr, 1], z[vr, 2]), ns)
                if np.isfinite(running[r]):
                    put(T.IMPACT, {'data': float(running[r])}, ns)

        for rep in range(int(repeats)):
            shift = rep * period_ns
            for k in range(k0, n + 1):
                step(k)
            for topic, _, te, fields in extra:
                put(topic, fields, int(round(te * 1e9)))
            ns = ns_of(n)
            put(T.IMPACT_CROSSING, {'data': float(result.impact_factor)}, ns)
            put(T.DIAGNOSTICS, {'header': {'stamp': stamp(ns), 'frame_id': ''}, 'status': [{
                'level': 0, 'name': f'{T.MONITOR_ID}: impact factor',
                'message': 'crossing finished', 'hardware_id': T.MONITOR_ID,
                'values': [{'key': 'state', 'value': 'finished'},
                           {'key': 'impact_factor', 'value': repr(float(result.impact_factor))},
                           {'key': 'impact_factor_moment',
                            'value': repr(float(result.impact_factor_moment))}]}]}, ns)
    return counts
