"""
The twin's ROS interface as plain data: topic names and types, service names, status ids.

One home for these facts, with no ROS import, so that the nodes (:mod:`vbi_twin.nodes`), the
recorders, the session writers and the readers of recordings (:mod:`vbi_twin.io`) name the same
topics; the QoS each topic is offered with is in :mod:`vbi_twin.qos`.  Units and fields of each
topic: ``docs/topics.md``.  The names are those of the default namespace; :func:`relative` and
:func:`resolve` give them under a node's namespace.
"""

from __future__ import annotations

import re
from typing import Dict, Iterable, Optional, Set, Tuple

# --- topic names -------------------------------------------------------------------------------
#: Axle states from the truck nodes (JointState: x, xdot, contact force at the stamp).
AXLES = '/vbi/axles'
#: Announced axle kinematics ahead of time from the truck nodes (JointState: x, xdot).
AXLES_NEXT = '/vbi/axles/next'
#: Surface under the axles from the bridge (JointState: s, ds/dt, d2s/dt2).
SURFACE = '/vbi/surface'
#: Surface slope under the axles from the bridge (JointState: position = ds/dx), decimated.
SURFACE_SLOPE = '/vbi/surface/slope'
#: Block coupling: the truck nodes' states and kinematics of a block of steps, and the bridge's
#: surfaces of a block (std_msgs/Float64MultiArray).
AXLES_BLOCK = '/vbi/axles/block'
SURFACE_BLOCK = '/vbi/surface/block'
#: Midspan responses of deck and slabs from the bridge (JointState: w, dw/dt, moment).
MIDSPAN = '/vbi/midspan'
#: Contact length of each approach slab with the soil from the bridge (JointState: ``name``
#: ``slab1``/``slab2``, ``position`` contact length m, ``effort`` supported length m), at step 0,
#: where a length changes (with the step before it) and at the last step.
SLAB_CONTACT = '/vbi/slabs/contact'
#: Virtual sensors of the configuration (``sensors`` section) from the bridge (JointState:
#: ``name`` the sensor names, ``position`` their values in SI units of each quantity), one
#: message per step, published only while read (:data:`SENSORS_BLOCK` holds the same values).
SENSORS = '/vbi/sensors'
#: The virtual sensors of consecutive steps in one message from the bridge
#: (std_msgs/Float64MultiArray: ``k`` then one column per sensor; the column label names them),
#: one message per ``steps_period``: what a recording holds.
SENSORS_BLOCK = '/vbi/sensors/block'
#: Parameters estimated by the estimator node after each finished crossing (std_msgs/String:
#: one JSON object, the estimate and its history), transient local.
ESTIMATE = '/vbi/estimate'
#: The same estimate typed (diagnostic_msgs/DiagnosticStatus: ``values`` ``<param>``,
#: ``<param>/std``, ``<param>/lo``, ``<param>/hi`` (the band), ``crossing``, ``updates``;
#: level WARN while a parameter is out of its band), transient local.
ESTIMATE_STATUS = '/vbi/estimate/status'
#: Blocks of consecutive coupled steps from the bridge, the monitor's input
#: (std_msgs/Float64MultiArray: midspans, axle positions, contact forces).
STEPS = '/vbi/steps'
#: Running 1+IM of the current crossing from the monitor (std_msgs/Float64).
IMPACT = '/vbi/impact_factor'
#: 1+IM of each finished crossing from the monitor (std_msgs/Float64).
IMPACT_CROSSING = '/vbi/impact_factor/crossing'
#: Each finished crossing from the monitor (std_msgs/String: one JSON object).
CROSSINGS = '/vbi/crossings'
#: The same crossing typed (diagnostic_msgs/DiagnosticStatus: ``values`` one KeyValue per
#: :data:`vbi_twin.core.crossings.CROSSING_COLUMNS` key, numbers as text; level WARN when it
#: exceeds the limit or is incomplete), transient local like :data:`CROSSINGS`.
CROSSING_STATUS = '/vbi/crossings/status'
#: What a 3D view shows of the twin from the bridge (visualization_msgs/MarkerArray, frame
#: :data:`FRAME`, sim time stamps, deflections exaggerated): published only while read.
MARKERS = '/vbi/markers'
#: Vehicles of a traffic stream as they take a slot, from the truck nodes (std_msgs/String JSON).
TRAFFIC_VEHICLES = '/vbi/traffic/vehicles'
#: Static axle loads of a traffic stream's slots from the truck nodes, for the monitor
#: (JointState as on ``/vbi/axles/next``, effort: load N): the announcements at the steps where
#: a load changes, and at least every :data:`LOADS_EVERY` steps (no change up to the stamp).
TRAFFIC_LOADS = '/vbi/traffic/loads'
#: The loads are announced where they change and at least every this many steps.
LOADS_EVERY = 100
#: Default live traffic source: one vehicle record per message (std_msgs/String, a CSV line).
TRAFFIC_RECORDS = '/vbi/traffic/records'
#: Measured sensor readings in (sensor_msgs/JointState: ``name`` sensor names of the
#: ``sensors`` section, ``position`` their values in the SI unit of each quantity, header
#: stamp the time on the vehicles' clock, t = 0 when they start); any subset of the sensors
#: per message.  Read from recordings by :func:`vbi_twin.io.measurements_mcap.read_mcap`.
MEASUREMENTS = '/vbi/measurements'
#: State of the run from the bridge (diagnostic_msgs/DiagnosticStatus, transient local: a late
#: reader gets the last one).  ``values``: ``state`` (one of :data:`RUN_STATES`), ``step``,
#: ``steps_total``, ``dropped/<vehicle>`` (last step whose forces were applied),
#: ``rejected/<reason>`` counts, ``paused`` (true/false), ``run`` (the run id, 1, 2, ...),
#: ``hold`` (true/false: the bridge waits for ``vbi/reset`` at the end of the run), ``config``
#: and ``config_digest`` (the run's params file and configuration), ``stale_run`` (blocks of an
#: earlier run dropped), ``lifecycle`` (a managed bridge's state).  Published at every change of
#: state, at every drop and periodically; the control channel of the run (``/diagnostics`` is for
#: people and tools).
BRIDGE_STATUS = '/vbi/bridge/status'
#: Sign of life of the truck nodes (diagnostic_msgs/DiagnosticStatus, best effort).
#: ``values``: ``vehicles`` (comma-separated names), ``step``, ``registered``, ``dropped``,
#: ``held_back`` (``true`` while a lagging reader flow-controls the node).
TRUCK_STATUS = '/vbi/trucks/status'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'

#: States of a run on :data:`BRIDGE_STATUS`; the last two end it.
RUN_STATES = ('registering', 'running', 'finished', 'failed')

#: Frame of the road coordinate x (m along the corridor, z up).
FRAME = 'road'

#: Structures with a shape topic and a midspan entry, in output order.
STRUCTURES = ('deck', 'slab1', 'slab2')


def shape_topic(structure: str) -> str:
    """Deflected-shape topic of ``'deck'``, ``'slab1'`` or ``'slab2'`` (PolygonStamped)."""
    return f'/vbi/{structure}/shape'


def truck_state_topic(vehicle: str) -> str:
    """Sprung-mass state topic of one vehicle (JointState: body z, dz/dt, d2z/dt2)."""
    return f'/vbi/trucks/{vehicle}/state'


# --- namespaces --------------------------------------------------------------------------------
#: Topics that stay global whatever the node's namespace (ROS tools read them there).
GLOBAL_TOPICS = (DIAGNOSTICS,)
#: Names of the twin's topics: ``/vbi/...`` and ``/clock`` (the bridge's simulation clock).
_TWIN_PREFIX = '/vbi/'
_NS_PART = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*$')


def relative(name: str) -> str:
    """
    Return the name a node of the twin uses for a topic or service: relative to its namespace.

    The constants of this module are the names in the default namespace (``/vbi/axles``, what
    recordings of an un-namespaced twin hold); a node takes them relative (``vbi/axles``,
    ``clock``), so that a node in namespace ``/a`` publishes ``/a/vbi/axles`` and ``/a/clock``.
    :data:`GLOBAL_TOPICS` and names that are not the twin's (``/other/x``, ``/a/vbi/x``)
    are returned as they are.
    """
    if name in GLOBAL_TOPICS or not name.startswith('/'):
        return name
    if name.startswith(_TWIN_PREFIX) or name == CLOCK:
        return name[1:]
    return name


def check_namespace(namespace: str) -> str:
    """
    Return a ROS namespace in its absolute form (``'a'`` -> ``'/a'``, ``''`` -> ``'/'``).

    A legal namespace: ``/``-separated parts of letters, digits and underscores, none starting
    with a digit, no empty part (``//``) and no trailing ``/`` (but the root ``/``).

    Raises
    ------
    ValueError
        For anything else, naming what is wrong.

    """
    text = str(namespace).strip()
    if text in ('', '/'):
        return '/'
    parts = (text[1:] if text.startswith('/') else text).split('/')
    for part in parts:
        if not _NS_PART.match(part):
            raise ValueError(f'{namespace!r} is not a ROS namespace (parts of letters, digits '
                             'and underscores, not starting with a digit, separated by /): '
                             f'bad part {part!r}')
    return '/' + '/'.join(parts)


def resolve(name: str, namespace: str = '/') -> str:
    """
    Return the full name of a twin topic for a node in ``namespace`` (what ROS resolves).

    ``resolve('/vbi/axles', '/a')`` is ``'/a/vbi/axles'``; in the default namespace ``'/'``
    every name is the constant itself; ``/diagnostics`` stays global.  Relative names
    (``'vbi/axles'``) are taken as the node takes them.
    """
    ns = check_namespace(namespace)
    rel = relative(name) if name.startswith('/') else name
    if rel.startswith('/'):
        return rel
    return f'{ns.rstrip("/")}/{rel}'


def strip_namespace(name: str, namespace: str) -> str:
    """Return a full topic name without ``namespace`` (the name in the default namespace)."""
    ns = check_namespace(namespace)
    if ns != '/' and name.startswith(ns + '/'):
        return name[len(ns):]
    return name


def topics_namespace(names: Iterable[str]) -> str:
    """
    Return the one namespace of the twin topics among ``names`` (``'/'``: the default one).

    A twin topic is ``<ns>`` then a name of this module (:func:`topic_type` knows it); other
    topics and :data:`GLOBAL_TOPICS` are ignored.  Names of twins in two different namespaces
    (or in one and in the default namespace) give ``'/'``: nothing is stripped.
    """
    found = set()
    for name in names:
        if name not in GLOBAL_TOPICS:
            ns = _namespace_of(name)
            if ns is not None:
                found.add(ns)
    return found.pop() if len(found) == 1 else '/'


def _namespace_of(name: str) -> Optional[str]:
    """Return the namespace of a twin topic's full name (None: no twin topic)."""
    if topic_type(name) is not None:
        return '/'
    cut = [i for i in range(1, len(name)) if name[i] == '/'
           and topic_type(name[i:]) is not None]
    for i in cut:                      # the longest twin name that ends it: what precedes it
        try:
            return check_namespace(name[:i])
        except ValueError:
            continue
    return None


def nodes_in_namespace(names_and_namespaces: Iterable[Tuple[str, str]],
                       namespace: str = '/') -> Set[str]:
    """
    Return the names of the nodes in ``namespace`` among ``(name, namespace)`` pairs.

    What a node of the twin looks for its peers in (``get_node_names_and_namespaces()``): with
    two twins on one graph each sees only the nodes of its own namespace.
    """
    ns = check_namespace(namespace)
    out = set()
    for name, node_ns in names_and_namespaces:
        try:
            if check_namespace(node_ns or '/') == ns:
                out.add(name)
        except ValueError:
            continue
    return out


def status_name(node_name: str, namespace: str = '/') -> str:
    """
    Return the node part of a status name on ``/diagnostics`` (global: it names the twin).

    ``'vbi_bridge'`` in the default namespace, ``'a/vbi_bridge'`` in ``/a``.
    """
    ns = check_namespace(namespace)
    return node_name if ns == '/' else f'{ns[1:]}/{node_name}'


#: Message type of each fixed topic (``pkg/msg/Type``).
TYPES: Dict[str, str] = {
    AXLES: 'sensor_msgs/msg/JointState',
    AXLES_NEXT: 'sensor_msgs/msg/JointState',
    SURFACE: 'sensor_msgs/msg/JointState',
    SURFACE_SLOPE: 'sensor_msgs/msg/JointState',
    AXLES_BLOCK: 'std_msgs/msg/Float64MultiArray',
    SURFACE_BLOCK: 'std_msgs/msg/Float64MultiArray',
    MIDSPAN: 'sensor_msgs/msg/JointState',
    SLAB_CONTACT: 'sensor_msgs/msg/JointState',
    STEPS: 'std_msgs/msg/Float64MultiArray',
    SENSORS: 'sensor_msgs/msg/JointState',
    SENSORS_BLOCK: 'std_msgs/msg/Float64MultiArray',
    ESTIMATE: 'std_msgs/msg/String',
    ESTIMATE_STATUS: 'diagnostic_msgs/msg/DiagnosticStatus',
    IMPACT: 'std_msgs/msg/Float64',
    IMPACT_CROSSING: 'std_msgs/msg/Float64',
    CROSSINGS: 'std_msgs/msg/String',
    CROSSING_STATUS: 'diagnostic_msgs/msg/DiagnosticStatus',
    MARKERS: 'visualization_msgs/msg/MarkerArray',
    TRAFFIC_VEHICLES: 'std_msgs/msg/String',
    TRAFFIC_LOADS: 'sensor_msgs/msg/JointState',
    TRAFFIC_RECORDS: 'std_msgs/msg/String',
    MEASUREMENTS: 'sensor_msgs/msg/JointState',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    BRIDGE_STATUS: 'diagnostic_msgs/msg/DiagnosticStatus',
    TRUCK_STATUS: 'diagnostic_msgs/msg/DiagnosticStatus',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}
SHAPE_TYPE = 'geometry_msgs/msg/PolygonStamped'
TRUCK_STATE_TYPE = 'sensor_msgs/msg/JointState'


def topic_type(topic: str) -> Optional[str]:
    """Message type of a twin topic (fixed, shape or truck state), None for other topics."""
    if topic in TYPES:
        return TYPES[topic]
    parts = topic.split('/')
    if len(parts) == 4 and parts[1] == 'vbi' and parts[3] == 'shape':
        return SHAPE_TYPE
    if len(parts) == 5 and parts[1:3] == ['vbi', 'trucks'] and parts[4] == 'state':
        return TRUCK_STATE_TYPE
    return None


# --- services of the bridge (relative to its namespace) ----------------------------------------
#: std_srvs/Trigger: pause and resume a realtime run, start the next run.
PAUSE_SERVICE, RESUME_SERVICE, RESET_SERVICE = 'vbi/pause', 'vbi/resume', 'vbi/reset'
#: rcl_interfaces/srv/SetParameters with the one parameter ``config_file``: the next run's file.
LOAD_CONFIG_SERVICE = 'vbi/load_config'


# --- status ids --------------------------------------------------------------------------------
#: ``hardware_id`` of the statuses each node publishes on /diagnostics.
BRIDGE_ID = 'vbi_twin/bridge'
TRUCK_ID = 'vbi_twin/truck'
MONITOR_ID = 'vbi_twin/monitor'
ESTIMATOR_ID = 'vbi_twin/estimator'


# --- rejection reasons (counters on /diagnostics) ----------------------------------------------
NON_FINITE = 'non_finite'
NEGATIVE_LOAD = 'negative_load'
UNKNOWN_TRUCK = 'unknown_truck'
OUT_OF_ORDER = 'out_of_order'
MALFORMED = 'malformed'
DROPPED_TRUCK = 'dropped_truck'
REJECT_REASONS = (NON_FINITE, NEGATIVE_LOAD, UNKNOWN_TRUCK, OUT_OF_ORDER, MALFORMED,
                  DROPPED_TRUCK)
