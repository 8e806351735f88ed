"""
What a 3D view (Foxglove, RViz) shows of the twin: ``/vbi/markers`` from the bridge node.

One ``visualization_msgs/MarkerArray`` every ``1 / marker_rate`` s of sim time, published only
while something reads it, in the frame ``road`` (x along the road, z up) with the stamp of its
step.  Display coordinates: ``z = w * marker_exaggeration`` for the structures and the ground
(w from the design level, up +, m); the vehicles are drawn to scale on that exaggerated road.

=============  ==============  ====================================================
namespace      type            content
=============  ==============  ====================================================
``deck``,      LINE_STRIP      deflected shape (static level of a settled slab + u)
``slab1``, ..
``supports``   CUBE_LIST       nodes whose deflection is held (bearings)
``joints``     SPHERE_LIST     ends where two structures meet
``ground``     LINE_STRIP      settled road beyond the slabs and the soil surface
                               under them (:class:`~vbi_twin.io.rerun_sink.ground.Ground`)
``voids``      CUBE            the void under a slab (``soilN.void_length``)
``axles``      SPHERE          one per axle, coloured by contact force / static load
                               (blue 0, green 1, red 2 and more)
``bodies``     CUBE            one per vehicle over its axles; a rigid-body vehicle
                               (a traffic slot's: as announced on
                               ``/vbi/traffic/vehicles``) one per body, pitched by the
                               body's pitch of ``/vbi/trucks/<name>/state`` (display
                               angle ``atan(marker_exaggeration tan(pitch))``, rear up
                               +) (:mod:`vbi_twin.nodes.marker_vehicles`)
``text``       TEXT            the exaggeration and the running 1+IM
=============  ==============  ====================================================

The running 1+IM is the monitor's (``/vbi/impact_factor``, the one evaluator
:mod:`vbi_twin.core.crossings`): the text shows the last value received, which in a lockstep
run lags the drawn step by the monitor's delay.
"""

from __future__ import annotations

import json
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Float64, String
from visualization_msgs.msg import Marker, MarkerArray

from vbi_twin import topics as tp
from vbi_twin.nodes import messages as m
from vbi_twin.nodes.marker_vehicles import AXLE_D, axle_bodies, BODY_H, VehicleBoxes
from vbi_twin.nodes.params import number, Setting
from vbi_twin.protocol.blocks import SLOT_NAME

#: The bridge node's settings of the markers.
MARKER_SETTINGS = (
    Setting('marker_exaggeration', 200.0, 'display factor of the deflections and the ground '
            'levels on /vbi/markers (shown in the marker text)', number(1.0, 1.0e6)),
    Setting('marker_rate', 25.0, 'sim Hz of /vbi/markers messages (0: none)',
            number(0.0, 1000.0)),
)

_COLOURS = {'deck': (0.12, 0.47, 0.71), 'slab1': (1.0, 0.5, 0.05), 'slab2': (0.17, 0.63, 0.17),
            'supports': (0.3, 0.3, 0.3), 'joints': (0.6, 0.0, 0.6), 'ground': (0.55, 0.39, 0.24),
            'voids': (0.9, 0.31, 0.08), 'bodies': (0.5, 0.5, 0.55), 'text': (0.1, 0.1, 0.1)}


def force_colour(ratio: float) -> Tuple[float, float, float]:
    """
    RGB (0..1) of a contact force / static load ``ratio``: blue 0, green 1, red >= 2.

    A negative ratio (lift-off, tension) is blue; NaN (no force) grey.
    """
    if not np.isfinite(ratio):
        return (0.5, 0.5, 0.5)
    r = min(max(float(ratio), 0.0), 2.0)
    if r <= 1.0:
        return (0.0, r, 1.0 - r)
    return (r - 1.0, 2.0 - r, 0.0)


class MarkerScene:
    """
    The markers of one model (static geometry kept, one :class:`MarkerArray` per call).

    Parameters
    ----------
    shapes : dict
        Structure name -> ``(x, dof, w0)``: node road coordinates (m), free-DOF index of w per
        node (-1: held), static level (m, up +).
    ground : Ground or None
        The approaches' ground (:class:`vbi_twin.io.rerun_sink.ground.Ground`).
    vehicle : ndarray of int (n_axles,)
        Vehicle index of each axle.
    names : sequence of str
        Vehicle names.
    loads : ndarray (n_axles,)
        Static axle loads (N).
    exaggeration : float
        Display factor of the deflections.
    axle_bodies : dict, optional
        Vehicle index -> the body of each of its axles (front to back), for the vehicles
        drawn body by body (rigid-body models); the others are one box.

    """

    def __init__(self, shapes: Dict[str, Tuple[np.ndarray, np.ndarray, np.ndarray]],
                 ground: Any, vehicle: np.ndarray, names: Sequence[str], loads: np.ndarray,
                 exaggeration: float,
                 axle_bodies: Optional[Dict[int, Sequence[int]]] = None) -> None:
        self.shapes = shapes
        self.names = list(names)
        self.vehicles = VehicleBoxes(vehicle, names, axle_bodies)
        self.loads = np.asarray(loads, dtype=float)
        self.f = float(exaggeration)
        held = [x[dof < 0] for x, dof, _ in shapes.values()]
        self.supports = np.unique(np.concatenate(held)) if held else np.zeros(0)
        ends = [v for x, _, _ in shapes.values() for v in (x[0], x[-1])]
        self.joints = np.array(sorted({e for e in ends if ends.count(e) > 1}))
        self.ground = self._ground(ground)
        x_all = np.concatenate([x for x, _, _ in shapes.values()])
        self.mid = (float(x_all.min()) + float(x_all.max())) / 2.0 if len(x_all) else 0.0

    def _ground(self, ground: Any) -> List[Tuple[str, List[Tuple[float, float]]]]:
        """Return the static ground lines and voids as ``(kind, [(x, level m), ...])``."""
        out: List[Tuple[str, List[Tuple[float, float]]]] = []
        for s in () if ground is None else ground.slabs:
            far = s.outer_x - 20.0 if s.outer_x <= s.joint_x else s.outer_x + 20.0
            out.append(('ground', [(far, -s.settlement), (s.outer_x, -s.settlement)]))
            order = np.argsort(s.x)
            out.append(('ground', list(zip(s.x[order].tolist(), s.soil[order].tolist()))))
            if s.void is not None:
                a, b = s.void
                out.append(('voids', [(a, float(np.interp(a, s.x[order], s.soil[order]))),
                                      (b, float(np.interp(b, s.x[order], s.soil[order])))]))
        return out

    def levels(self, u: np.ndarray) -> Dict[str, Tuple[np.ndarray, np.ndarray]]:
        """Deflected shape ``(x, w)`` (m, up +) of each structure at the free DOFs ``u``."""
        return {name: (x, np.where(dof >= 0, u[np.maximum(dof, 0)], 0.0) + w0)
                for name, (x, dof, w0) in self.shapes.items()}

    def markers(self, k: int, dt: float, u: np.ndarray, xs: np.ndarray, fs: np.ndarray,
                impact: Optional[float]) -> MarkerArray:
        """Return the markers of step ``k`` (u free DOFs, xs axle positions m, fs forces N)."""
        stamp = m.step_stamp(k, dt)
        out: List[Marker] = []

        def add(ns: str, type_: int, colour: Tuple[float, ...], scale: Tuple[float, ...],
                idx: int = 0) -> Marker:
            mk = Marker(ns=ns, id=idx, type=type_, action=Marker.ADD)
            mk.header.frame_id, mk.header.stamp = tp.FRAME, stamp
            mk.pose.orientation.w = 1.0
            mk.scale.x, mk.scale.y, mk.scale.z = scale
            mk.color = ColorRGBA(r=colour[0], g=colour[1], b=colour[2], a=1.0)
            out.append(mk)
            return mk

        lines = self.levels(u)
        xw = sorted(zip(*map(np.concatenate, zip(*lines.values())))) if lines else []
        for name, (x, w) in lines.items():
            mk = add(name, Marker.LINE_STRIP, _COLOURS.get(name, (0, 0, 0)), (0.15, 0, 0))
            mk.points = [Point(x=float(a), z=float(b) * self.f) for a, b in zip(x, w)]
        if len(self.supports):
            mk = add('supports', Marker.CUBE_LIST, _COLOURS['supports'], (0.4, 0.4, 0.4))
            mk.points = [Point(x=float(a), z=-0.2) for a in self.supports]
        if len(self.joints):
            mk = add('joints', Marker.SPHERE_LIST, _COLOURS['joints'], (0.35, 0.35, 0.35))
            mk.points = [Point(x=float(a), z=float(np.interp(a, *_xw(xw))) * self.f)
                         for a in self.joints]
        for i, (kind, pts) in enumerate(self.ground):
            if kind == 'ground':
                mk = add('ground', Marker.LINE_STRIP, _COLOURS['ground'], (0.1, 0, 0), i)
                mk.points = [Point(x=a, z=b * self.f) for a, b in pts]
            else:
                (a, za), (b, zb) = pts
                mk = add('voids', Marker.CUBE, _COLOURS['voids'], (b - a, 0.5, 0.3), i)
                mk.pose.position = Point(x=(a + b) / 2, z=min(za, zb) * self.f - 0.15)
        road = np.interp(xs, *_xw(xw)) * self.f if xw else np.zeros(len(xs))
        for j, (x, f) in enumerate(zip(xs, fs)):
            mk = add('axles', Marker.SPHERE, force_colour(f / self.loads[j]),
                     (AXLE_D, AXLE_D, AXLE_D), j)
            mk.pose.position = Point(x=float(x), z=float(road[j]) + AXLE_D / 2)
        boxes, gone = self.vehicles.boxes(np.asarray(xs, dtype=float), road)
        for bx in boxes:
            mk = add('bodies', Marker.CUBE, _COLOURS['bodies'], (bx.hi - bx.lo, 2.0, BODY_H),
                     bx.idx)
            mk.pose.position = Point(x=(bx.lo + bx.hi) / 2, z=bx.z)
            if bx.pitch is not None and np.isfinite(bx.pitch):
                # rear up + (travel along +x): the front dips, a rotation +angle about +y
                half = 0.5 * float(np.arctan(self.f * np.tan(bx.pitch)))
                mk.pose.orientation.y, mk.pose.orientation.w = np.sin(half), np.cos(half)
            mk.text = bx.text
        for idx in gone:
            out.append(Marker(ns='bodies', id=idx, action=Marker.DELETE))
            out[-1].header.frame_id, out[-1].header.stamp = tp.FRAME, stamp
        mk = add('text', Marker.TEXT_VIEW_FACING, _COLOURS['text'], (0, 0, 1.0))
        mk.pose.position = Point(x=self.mid, z=BODY_H + 4.0)
        imp = 'n/a' if impact is None or not np.isfinite(impact) else f'{impact:.3f}'
        mk.text = f't = {k * dt:.2f} s  deflections x{self.f:g}  1+IM {imp}'
        return MarkerArray(markers=out)

    def take_state(self, v: int, names: Sequence[str], positions: Sequence[float]) -> None:
        """Keep the body pitches of vehicle ``v`` from its state (``<name>/body<b>/pitch``)."""
        self.vehicles.take_state(v, names, positions)


def _xw(xw: List[Tuple[float, float]]) -> Tuple[np.ndarray, np.ndarray]:
    a = np.asarray(xw, dtype=float).reshape(-1, 2)
    return a[:, 0], a[:, 1]


class MarkerOutputs:
    """
    The bridge node's ``/vbi/markers`` publisher, its rate and the monitor's running 1+IM.

    Parameters
    ----------
    node : rclpy Node
        The bridge node.
    scene : MarkerScene
        What to draw.
    dt : float
        Time step (s).
    rate : float
        Sim Hz of the messages (> 0).

    """

    def __init__(self, node: Any, scene: MarkerScene, dt: float, rate: float) -> None:
        self.scene, self.dt = scene, dt
        self.every = max(1, int(round(1.0 / (rate * dt))))
        self.impact: Optional[float] = None
        self.pub = node.create_publisher(MarkerArray, tp.MARKERS, m.SLOW_QOS)
        node.create_subscription(Float64, tp.IMPACT, self._on_impact, m.SLOW_QOS)
        self.node, self._reading_states = node, False
        # the bridge's run (outputs are made per run): an earlier run's late vehicles not drawn
        self.run = getattr(getattr(node, 'proto', None), 'run', 1)
        self._states: set = set()
        names = scene.names
        if names and all(SLOT_NAME.fullmatch(n) for n in names):
            # a traffic stream on slots: the bodies of each slot's vehicle as it enters
            node.create_subscription(String, tp.TRAFFIC_VEHICLES, self._on_vehicle,
                                     m.STEP_QOS)

    @classmethod
    def of_node(cls, node: Any, model: Any, settings: Dict[str, Any],
                shapes: Dict[str, Tuple[np.ndarray, np.ndarray, np.ndarray]]
                ) -> Optional['MarkerOutputs']:
        """Return the markers of a bridge node (None: ``marker_rate`` 0 or not a setting)."""
        rate = settings.get('marker_rate', 0.0)
        if not rate:
            return None
        from vbi_twin.io.rerun_sink.ground import Ground
        ground = Ground.from_config(model.config)
        fleet = model.fleet
        bodies = axle_bodies(model)
        scene = MarkerScene(shapes, ground, fleet.vehicle, fleet.names, fleet.static_loads,
                            settings['marker_exaggeration'], bodies)
        return cls(node, scene, model.dt, rate)

    def _read_states(self) -> None:
        """Subscribe to the rigid-body vehicles' states (their pitches), once drawn."""
        self._reading_states = True
        for v in list(self.scene.vehicles.axle_bodies):
            self._read_state(v)

    def _read_state(self, v: int) -> None:
        """Subscribe to the state of vehicle ``v`` (once)."""
        from sensor_msgs.msg import JointState
        if v in self._states:
            return
        self._states.add(v)
        scene = self.scene
        self.node.create_subscription(
            JointState, tp.truck_state_topic(scene.names[v]),
            lambda msg, v=v: scene.take_state(v, msg.name, msg.position), m.SLOW_QOS)

    def _on_vehicle(self, msg: String) -> None:
        """Take a slot's new vehicle: its bodies (a malformed announcement is not drawn)."""
        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        run = doc.get('run', self.run) if isinstance(doc, dict) else self.run
        if isinstance(run, int) and run < self.run:
            return
        v = self.scene.vehicles.take_admission(doc)
        if v is not None and self._reading_states:
            self._read_state(v)

    def _on_impact(self, msg: Float64) -> None:
        self.impact = float(msg.data)

    def publish(self, k0: int, us: np.ndarray, xs: np.ndarray, fs: np.ndarray) -> None:
        """Publish the markers of the steps ``k0 ..`` on the rate's grid, while read."""
        if self.pub.get_subscription_count() == 0:
            return
        if not self._reading_states:
            self._read_states()
        for i in range(us.shape[0]):
            if (k0 + i) % self.every == 0:
                self.pub.publish(self.scene.markers(k0 + i, self.dt, us[i], xs[i], fs[i],
                                                    self.impact))
