"""
QoS profiles as data: the policies each topic of the twin is offered with.

ROS-free (the nodes turn a :class:`QosSpec` into an rclpy profile,
:func:`vbi_twin.nodes.messages.rclpy_qos`; the recorders write it into the rosbag2 metadata).
Topic names are in :mod:`vbi_twin.topics`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict

from vbi_twin.topics import (
    AXLES, AXLES_BLOCK, AXLES_NEXT, BRIDGE_STATUS, CLOCK, CROSSING_STATUS, CROSSINGS,
    DIAGNOSTICS, ESTIMATE, ESTIMATE_STATUS, IMPACT, IMPACT_CROSSING, MARKERS, MEASUREMENTS,
    MIDSPAN, SENSORS, SENSORS_BLOCK, SLAB_CONTACT, STEPS, SURFACE, SURFACE_BLOCK, SURFACE_SLOPE,
    TRAFFIC_LOADS, TRAFFIC_VEHICLES, TRUCK_STATUS)


@dataclass(frozen=True)
class QosSpec:
    """
    A QoS profile as data (the policies by their rmw names).

    Attributes
    ----------
    history : str
        ``'keep_last'`` or ``'keep_all'``.
    depth : int
        History depth (keep last).
    reliability : str
        ``'reliable'`` or ``'best_effort'``.
    durability : str
        ``'volatile'`` or ``'transient_local'``.

    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'


#: Per-step topics that the monitor or a recorder reads (``/vbi/axles``, ``/vbi/midspan``,
#: ``/vbi/steps``, ``/clock``, the blocks from the trucks): reliable, volatile, keep all.
#: Nothing is lost: a reader that lags holds the writer back once the writer's history is full
#: (flow control), which keeps a lockstep run complete and deterministic.
STEP_QOS = QosSpec('keep_all', 1)
#: The bridge's answer to the trucks (``/vbi/surface``, ``/vbi/surface/block``): reliable,
#: volatile, keep last 1000.  The protocol never has more than two samples in flight per truck,
#: so nothing is overwritten while a reader lives; a killed truck node (whose reader stays
#: matched until its lease expires) cannot hold the bridge back.
EXCHANGE_QOS = QosSpec('keep_last', 1000)
#: Decimated topics (shapes, vehicle states, running 1+IM): reliable, volatile, keep last 1000.
#: Keep-last never holds the writer back; the depth lets a recorder that lags by up to 1000
#: samples (ten simulated seconds at 100 Hz) still take every one of them.
SLOW_QOS = QosSpec('keep_last', 1000)
#: /diagnostics: reliable, keep last 100 (bursts of events).
DIAG_QOS = QosSpec('keep_last', 100)
#: /diagnostics read as a sign of life: best effort, so that a sample being repaired does not
#: hold back the later ones (a reliable reader delivers in order).
ALIVE_QOS = QosSpec('keep_last', 100, 'best_effort')
#: /clock: like the other per-step topics (a recording holds every step); ROS 2 time sources
#: subscribe best effort, which matches a reliable offer and never holds the bridge back.
CLOCK_QOS = STEP_QOS
#: Latched results and state (:data:`BRIDGE_STATUS`, the finished crossings): reliable,
#: transient local, keep last 1 (a reader that starts late gets the last sample).
LATCHED_QOS = QosSpec('keep_last', 1, 'reliable', 'transient_local')
#: Results of each crossing (:data:`IMPACT_CROSSING`, :data:`CROSSINGS`,
#: :data:`CROSSING_STATUS`): reliable, transient local, keep last 1000, so that a reader that
#: starts late gets every crossing of the run so far (up to the last 1000).
RESULTS_QOS = QosSpec('keep_last', 1000, 'reliable', 'transient_local')
#: Liveness (:data:`TRUCK_STATUS`): best effort, so that a sample being repaired does not hold
#: back the later ones.
LIVENESS_QOS = QosSpec('keep_last', 100, 'best_effort')

#: The QoS each fixed topic is offered with by the nodes that publish it.
OFFERED_QOS: Dict[str, QosSpec] = {
    AXLES: STEP_QOS,
    AXLES_NEXT: STEP_QOS,
    SURFACE: EXCHANGE_QOS,
    SURFACE_SLOPE: SLOW_QOS,
    AXLES_BLOCK: STEP_QOS,
    SURFACE_BLOCK: EXCHANGE_QOS,
    MIDSPAN: STEP_QOS,
    SLAB_CONTACT: STEP_QOS,
    STEPS: STEP_QOS,
    SENSORS: STEP_QOS,
    SENSORS_BLOCK: STEP_QOS,
    ESTIMATE: LATCHED_QOS,
    ESTIMATE_STATUS: LATCHED_QOS,
    IMPACT: SLOW_QOS,
    IMPACT_CROSSING: RESULTS_QOS,
    CROSSINGS: RESULTS_QOS,
    CROSSING_STATUS: RESULTS_QOS,
    MARKERS: SLOW_QOS,
    TRAFFIC_VEHICLES: STEP_QOS,
    TRAFFIC_LOADS: STEP_QOS,
    MEASUREMENTS: STEP_QOS,
    CLOCK: CLOCK_QOS,
    BRIDGE_STATUS: LATCHED_QOS,
    TRUCK_STATUS: LIVENESS_QOS,
    DIAGNOSTICS: DIAG_QOS,
}
#: QoS of the shape and vehicle-state topics (decimated).
SHAPE_QOS = SLOW_QOS
TRUCK_STATE_QOS = SLOW_QOS
