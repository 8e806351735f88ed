"""
Message conversion shared by the bridge, truck and monitor nodes, and their rclpy QoS profiles.

The topic names, QoS specs, status ids and rejection reasons live in :mod:`vbi_twin.topics`
(re-exported here), the CDR codec of the per-step messages in :mod:`vbi_twin.cdr`.

Only standard interfaces are used (sensor_msgs, std_msgs, geometry_msgs, rosgraph_msgs,
diagnostic_msgs).  Every per-step message is stamped with the simulation time of the state it
carries, ``t_k = k dt``; the step index ``k`` is recovered from the stamp (:func:`stamp_step`).
SI units throughout; vertical displacement positive up, contact force compression positive.

Axles are named ``<vehicle>/<i>`` (vehicle name from the configuration, ``i`` the axle index
within the vehicle, front axle 0), e.g. ``hl93/0``; see :func:`axle_ids`.
"""

from __future__ import annotations

import array
import math
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PolygonStamped  # noqa: F401 - the shape topics' type
import numpy as np
import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from vbi_twin import cdr
from vbi_twin.cdr import clock_bytes, Decoded, JointStateLayout, PolygonLayout  # noqa: F401
from vbi_twin.protocol.monitor_report import crossing_values
from vbi_twin.protocol.blocks import (  # noqa: F401 - re-exported for the nodes
    AxleGroup, AxleIndex, axle_ids, Rejected, split_axle_id)
from vbi_twin.qos import (
    ALIVE_QOS as ALIVE_SPEC, CLOCK_QOS as CLOCK_SPEC, DIAG_QOS as DIAG_SPEC,
    EXCHANGE_QOS as EXCHANGE_SPEC, LATCHED_QOS as LATCHED_SPEC, LIVENESS_QOS as LIVENESS_SPEC,
    QosSpec, SLOW_QOS as SLOW_SPEC, STEP_QOS as STEP_SPEC)
from vbi_twin.topics import (  # noqa: F401 - re-exported for the nodes
    AXLES, AXLES_BLOCK, AXLES_NEXT, BRIDGE_ID, BRIDGE_STATUS, CLOCK, CROSSINGS, DIAGNOSTICS,
    DROPPED_TRUCK, FRAME, IMPACT, IMPACT_CROSSING, LOADS_EVERY, MALFORMED, MIDSPAN, MONITOR_ID,
    NEGATIVE_LOAD, NON_FINITE, OUT_OF_ORDER, REJECT_REASONS, shape_topic, STEPS, SURFACE,
    SURFACE_BLOCK, SURFACE_SLOPE, TRAFFIC_LOADS, TRAFFIC_RECORDS, TRAFFIC_VEHICLES, TRUCK_ID,
    truck_state_topic, TRUCK_STATUS, UNKNOWN_TRUCK)

RCLError = rclpy_implementation.RCLError

# --- QoS ---------------------------------------------------------------------------------------
_HISTORY = {'keep_last': HistoryPolicy.KEEP_LAST, 'keep_all': HistoryPolicy.KEEP_ALL}
_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}


def rclpy_qos(spec: QosSpec) -> QoSProfile:
    """Return the rclpy profile of a :class:`~vbi_twin.qos.QosSpec` (its four policies)."""
    return QoSProfile(history=_HISTORY[spec.history], depth=spec.depth,
                      reliability=_RELIABILITY[spec.reliability],
                      durability=_DURABILITY[spec.durability])


#: The profiles of :mod:`vbi_twin.topics` (what each one is for is documented there).
STEP_QOS = rclpy_qos(STEP_SPEC)
EXCHANGE_QOS = rclpy_qos(EXCHANGE_SPEC)
SLOW_QOS = rclpy_qos(SLOW_SPEC)
DIAG_QOS = rclpy_qos(DIAG_SPEC)
ALIVE_QOS = rclpy_qos(ALIVE_SPEC)
CLOCK_QOS = rclpy_qos(CLOCK_SPEC)
LATCHED_QOS = rclpy_qos(LATCHED_SPEC)
LIVENESS_QOS = rclpy_qos(LIVENESS_SPEC)


#: Called with a progress line while :func:`publish` waits for a lagging reader (the node's
#: heartbeat: waiting for flow control is progress, a writer blocked inside DDS is not).
WAIT_HOOK: List[Callable[[str], None]] = []


def publish(pub: Any, msg: Any, logger: Any = None) -> None:
    """
    Publish on a keep-all topic, waiting while a reader holds the writer back.

    A keep-all writer whose history is full blocks in ``publish`` for the reliability's
    maximum blocking time and then fails; this retries until the sample is taken (or the
    context shuts down), so flow control slows the twin down instead of losing data.
    """
    warned = False
    while True:
        try:
            pub.publish(msg)
            return
        except RCLError:
            if not rclpy.ok():
                raise
            if logger is not None and not warned:
                logger.warning(f'a reader of {pub.topic_name} lags: waiting for it')
                warned = True
            for hook in WAIT_HOOK:
                hook(f'waiting for a reader of {pub.topic_name}')


def wait_for_acks(pubs: Sequence[Any], timeout: float) -> bool:
    """
    Wait up to ``timeout`` wall s for every reader to acknowledge what ``pubs`` sent.

    Waits in short slices and calls :data:`WAIT_HOOK` between them (the node's heartbeat): a
    reader that is merely slow or stopped for a while (SIGSTOP) still gets every sample
    before the writer goes away.  Returns whether all were acknowledged.
    """
    from rclpy.duration import Duration
    left = list(pubs)
    end = time.monotonic() + timeout
    while left:
        left = [p for p in left if not p.wait_for_all_acked(timeout=Duration(seconds=0.25))]
        if not left or time.monotonic() >= end:
            break
        for hook in WAIT_HOOK:
            hook(f'waiting for the readers of {", ".join(p.topic_name for p in left)} to '
                 'acknowledge the last samples')
    return not left


# --- time stamps -------------------------------------------------------------------------------
def step_stamp(k: int, dt: float) -> Time:
    """Stamp of step ``k`` (time ``k dt``), exact to the nanosecond."""
    ns = int(round(k * dt * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_seconds(stamp: Time) -> float:
    """Time of a stamp (s)."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_step(stamp: Any, dt: float) -> int:
    """
    Step index of a stamp made by :func:`step_stamp` (a Time or anything with sec, nanosec).

    Raises
    ------
    Rejected
        ``out_of_order`` when the stamp is negative or not on the time grid (more than 1 ns off).

    """
    ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    dt_ns = dt * 1e9
    k = int(round(ns / dt_ns))
    if k < 0 or abs(ns - k * dt_ns) > 1.0 + 1e-9 * abs(ns):
        raise Rejected(OUT_OF_ORDER, f'stamp {stamp.sec}.{stamp.nanosec:09d} s is not on the '
                                     f'time grid of dt = {dt:g} s')
    return k


# --- arrays ------------------------------------------------------------------------------------
def as_array(values: np.ndarray) -> array.array:
    """Convert a float64 array to the ``array('d')`` that message fields take without a loop."""
    return array.array('d', np.ascontiguousarray(values, dtype=float).tobytes())


# --- CDR on the wire (vbi_twin.cdr) ------------------------------------------------------------
class JointStateReader(cdr.JointStateReader):
    """
    Decode JointState CDR bytes (:class:`vbi_twin.cdr.JointStateReader`) for a node.

    Raises
    ------
    Rejected
        ``malformed`` for bytes that are not a JointState.

    """

    def error(self, detail: str) -> Exception:
        """Return the rejection of bad bytes."""
        return Rejected(MALFORMED, detail)


# --- message builders --------------------------------------------------------------------------
def joint_state(stamp: Time, names: List[str], position: Optional[np.ndarray] = None,
                velocity: Optional[np.ndarray] = None,
                effort: Optional[np.ndarray] = None) -> JointState:
    """Build a JointState (empty fields stay empty)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME
    msg.name = names
    if position is not None:
        msg.position = as_array(position)
    if velocity is not None:
        msg.velocity = as_array(velocity)
    if effort is not None:
        msg.effort = as_array(effort)
    return msg


#: DiagnosticStatus levels by the protocol machines' names for them.
LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
          'error': DiagnosticStatus.ERROR}


def diagnostic(name: str, hardware_id: str, level: bytes, message: str,
               values: Dict[str, object]) -> DiagnosticStatus:
    """One DiagnosticStatus (``level``: ``DiagnosticStatus.OK`` ...) with text key/values."""
    st = DiagnosticStatus()
    st.level = level
    st.name = name
    st.hardware_id = hardware_id
    st.message = message
    st.values = [KeyValue(key=k, value=_text(v)) for k, v in values.items()]
    return st


def diagnostic_array(stamp: Time, statuses: List[DiagnosticStatus]) -> DiagnosticArray:
    """Wrap statuses into a DiagnosticArray."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = statuses
    return msg


def status_values(status: DiagnosticStatus) -> Dict[str, str]:
    """Key/values of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in status.values}


def _text(v: object) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return str(v)


# --- validation --------------------------------------------------------------------------------
def check_joint_state(msg: Any, need: Tuple[str, ...]) -> None:
    """
    Check the field lengths and finiteness of a JointState.

    Parameters
    ----------
    msg : JointState
        The message.
    need : tuple of str
        Fields among ``position``, ``velocity``, ``effort`` that must have one value per name.

    Raises
    ------
    Rejected
        ``malformed`` (no names, duplicate names, wrong lengths) or ``non_finite``.

    """
    n = len(msg.name)
    if n == 0:
        raise Rejected(MALFORMED, 'no axle names')
    if len(set(msg.name)) != n:
        raise Rejected(MALFORMED, 'duplicate axle names')
    for fname in need:
        values = getattr(msg, fname)
        if len(values) != n:
            raise Rejected(MALFORMED, f'{fname} has {len(values)} values for {n} names')
        total = float(values.sum()) if isinstance(values, np.ndarray) else sum(values)
        if not math.isfinite(total):  # NaN and inf propagate through the sum
            raise Rejected(NON_FINITE, f'{fname} holds NaN or inf')


def crossing_status(res: Any) -> DiagnosticStatus:
    """
    Return the typed form of a finished crossing (:data:`vbi_twin.topics.CROSSING_STATUS`).

    ``values``: one KeyValue per :data:`~vbi_twin.core.crossings.CROSSING_COLUMNS` key in that
    order (numbers as ``repr`` text, ``nan`` where none, booleans ``true``/``false``); level
    WARN when the crossing exceeds its limit or is incomplete, OK otherwise.
    """
    warn, text, values = crossing_values(res)
    return diagnostic(f'crossing {res.index}', MONITOR_ID,
                      DiagnosticStatus.WARN if warn else DiagnosticStatus.OK, text, values)
