"""
Rigid-body vehicles in the shape view: each body a rectangle above its axles, pitched.

A body ``b`` of a rigid-body vehicle (:mod:`vbi_twin.core.vehicle_models`) is drawn on
``/shapes/bodies`` as a closed outline between its ends (the configured ``body_fronts`` /
``body_rears`` of ``model: custom``, else its axles and hinges with :data:`OVERHANG` beyond
them), whose bottom edge follows the body's displacement ``z_b + theta_b (x - x_b)`` (m, up +,
exaggerated as the deflections) a clearance above it.  Bounce and pitch come from the body
displacements above the axles (``Result.body``) through the vehicle's readout
(:func:`vbi_twin.core.vehicle_models.body_readout`), or straight from the truck state topic's
``<vehicle>/body<b>/bounce`` and ``.../pitch`` joints.  Sprung-mass vehicles have no body to
draw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

#: Length (m) drawn beyond a body's outermost axle or hinge when its ends are not configured.
OVERHANG = 1.0
#: Clearance and height of a drawn body, as fractions of the shape view's deflection range.
CLEARANCE, HEIGHT = 0.12, 0.3
#: Outline colour of the bodies.
BODY_COLOR = (90, 90, 90)


@dataclass(frozen=True)
class BodyOutline:
    """
    One body of one vehicle for drawing.

    Attributes
    ----------
    vehicle : str
        Vehicle name.
    front, rear, x_cg : float
        Ends and centre of mass (m behind the vehicle's front axle).

    """

    vehicle: str
    front: float
    rear: float
    x_cg: float


@dataclass(frozen=True)
class VehicleBodies:
    """
    The bodies of one rigid-body vehicle and how to get their bounce and pitch.

    Attributes
    ----------
    vehicle : str
        Vehicle name.
    axles : ndarray of int
        Columns of the vehicle's axles in the fleet (``Result.x``, ``Result.body``).
    offsets : ndarray
        Axle offsets behind the front axle (m).
    direction : int
        +1 toward +x, -1 toward -x.
    outlines : tuple of BodyOutline
        Front to rear.
    readout : ndarray (2 n_bodies, n_axles)
        Bounce and pitch of every body from the body displacements above the axles.

    """

    vehicle: str
    axles: np.ndarray
    offsets: np.ndarray
    direction: int
    outlines: Tuple[BodyOutline, ...]
    readout: np.ndarray

    def front_x(self, axle_x: np.ndarray) -> float:
        """Road coordinate (m) of the vehicle's front (offset 0) from its axles' positions."""
        return float(np.mean(axle_x + self.direction * self.offsets))


def vehicle_bodies(model: Any) -> List[VehicleBodies]:
    """Return the rigid-body vehicles of a model's fleet (empty for sprung masses only)."""
    from vbi_twin.core.vehicle_models import body_readout, of_vehicle
    from vbi_twin.core.vehicles import vehicle_axles
    cfg = model.config
    fleet = model.fleet
    out = []
    for i, v in enumerate(cfg.vehicles):
        axles = vehicle_axles(v, cfg.solver.tyres)
        body = of_vehicle(v, axles)
        if body is None:
            continue
        _, readout = body_readout(v, cfg.solver.tyres)
        outlines = []
        for b, bd in enumerate(body.bodies):
            if v.model == 'custom':
                lo, hi = v.body_fronts[b], v.body_rears[b]
            else:
                lo, hi = body_extent(body.offsets, body.axle_body, body.hinges, b, bd.x_cg)
            outlines.append(BodyOutline(fleet.names[i], lo, hi, bd.x_cg))
        out.append(VehicleBodies(fleet.names[i], np.flatnonzero(fleet.vehicle == i),
                                 np.asarray(body.offsets, dtype=float), int(v.direction),
                                 tuple(outlines), readout))
    return out


def body_extent(offsets: Sequence[float], axle_body: Sequence[int], hinges: Sequence[float],
                b: int, x_cg: float) -> Tuple[float, float]:
    """Return the ends (m behind the front axle) of body ``b``: its axles, hinges +- OVERHANG."""
    xs = [x for x, ab in zip(offsets, axle_body) if ab == b]
    xs += [h for k, h in enumerate(hinges) if k in (b - 1, b)] + [x_cg]
    return min(xs) - OVERHANG, max(xs) + OVERHANG


def announced_outlines(sink: Any, name: str, doc: Any, x: np.ndarray, joints: Any,
                       amp: float) -> List[np.ndarray]:
    """
    Outlines of a traffic slot's vehicle from its announcement and its state joints.

    ``doc``: the vehicle's ``/vbi/traffic/vehicles`` announcement (``axle_bodies``,
    ``body_x_cg``, ``hinges``, ``direction``); ``x``: the road positions (m) of its axles,
    front first; ``joints``: the slot's state joints by name (``<name>/body<b>/bounce`` m,
    ``.../pitch`` rad).  Empty for a per-axle vehicle or joints missing.

    Raises
    ------
    KeyError, TypeError, ValueError
        On an announcement or joints that do not describe the bodies.

    """
    of = [int(b) for b in (doc.get('axle_bodies') or ())]
    if not of:
        return []
    x_cg = [float(c) for c in doc['body_x_cg']]
    hinges = [float(h) for h in doc.get('hinges') or ()]
    d = int(doc.get('direction', 1))
    x = np.asarray(x, dtype=float)[:len(of)]
    offsets = d * (x[0] - x)
    out = []
    for b, xc in enumerate(x_cg):
        lo, hi = body_extent(offsets, of, hinges, b, xc)
        out.append(outline_points(sink, float(x[0]), d, BodyOutline(name, lo, hi, xc),
                                  float(joints[f'{name}/body{b}/bounce']),
                                  float(joints[f'{name}/body{b}/pitch']), amp))
    return out


def outline_points(sink: Any, front_x: float, direction: int, outline: BodyOutline,
                   bounce: float, pitch: float, amp: float) -> np.ndarray:
    """
    Return the closed outline (5, 2) of one body in display coordinates.

    ``bounce`` (m, up +) of the centre of mass and ``pitch`` (rad, rear up +); ``amp`` the
    view's deflection range (display units), which sets the clearance and the height.
    """
    offs = np.array([outline.front, outline.rear])
    x = front_x - direction * offs
    z = bounce + pitch * (offs - outline.x_cg)
    bottom = sink.display(x, z)
    bottom[:, 1] -= CLEARANCE * amp
    top = bottom.copy()
    top[:, 1] -= HEIGHT * amp
    return np.array([bottom[0], bottom[1], top[1], top[0], bottom[0]])


def view_amplitude(sink: Any) -> float:
    """Return the shape view's deflection range in display units (as the blueprint sets)."""
    length = sink.layout.length if sink.layout is not None else 50.0
    return max(abs(sink.w_ref) * sink.exaggeration, 0.02 * length)


def series_bodies(sink: Any, model: Any, t: np.ndarray, axle_x: np.ndarray,
                  axle_body: np.ndarray, bodies: Optional[Sequence[VehicleBodies]] = None
                  ) -> int:
    """
    Send the bodies' outlines at times ``t`` to ``/shapes/bodies``; return the rows sent.

    ``axle_x`` and ``axle_body`` (n, n_axles): axle positions (m) and body displacements above
    the axles (m, up +) of the whole fleet at those times.
    """
    bodies = vehicle_bodies(model) if bodies is None else bodies
    if not bodies or not len(t):
        return 0
    amp = view_amplitude(sink)
    rows = []
    for k in range(len(t)):
        strips: List[np.ndarray] = []
        for vb in bodies:
            strips += vehicle_outlines(sink, vb, np.asarray(axle_x[k])[vb.axles],
                                       np.asarray(axle_body[k])[vb.axles], amp)
        rows.append(strips)
    return series_outlines(sink, t, rows)


def vehicle_outlines(sink: Any, vb: VehicleBodies, x: np.ndarray, y: np.ndarray,
                     amp: float) -> List[np.ndarray]:
    """Outlines of one vehicle's bodies from its axle positions ``x`` and bodies ``y`` (m)."""
    p = vb.readout @ y
    front = vb.front_x(x)
    return [outline_points(sink, front, vb.direction, o, p[2 * b], p[2 * b + 1], amp)
            for b, o in enumerate(vb.outlines)]


def series_outlines(sink: Any, t: Sequence[float], rows: Sequence[Sequence[np.ndarray]]
                    ) -> int:
    """Send outlines (one list of closed strips per time ``t``) to ``/shapes/bodies``."""
    if not len(t):
        return 0
    rr = sink.rr
    strips = [st for row in rows for st in row]
    cols = rr.LineStrips2D.columns(strips=strips).partition([len(r) for r in rows])
    sink.rec.send_columns('/shapes/bodies', indexes=sink._times(np.asarray(t, dtype=float)),
                          columns=cols)
    sink.rec.log('/shapes/bodies', rr.LineStrips2D.from_fields(colors=[BODY_COLOR],
                                                               radii=[0.05]), static=True)
    return len(rows)


def log_bodies(sink: Any, outlines: Sequence[Tuple[float, int, BodyOutline, float, float]]
               ) -> None:
    """
    Log the bodies of one sample: ``(front_x, direction, outline, bounce, pitch)`` each.

    For a live or recorded stream whose truck state gives bounce and pitch directly.
    """
    amp = view_amplitude(sink)
    log_outlines(sink, [outline_points(sink, fx, d, o, z, th, amp)
                        for fx, d, o, z, th in outlines])


def log_outlines(sink: Any, strips: Sequence[np.ndarray], entity: str = '/shapes/bodies'
                 ) -> None:
    """Log closed outlines (display coordinates) at the sink's current time on ``entity``."""
    sink.rec.log(entity, sink.rr.LineStrips2D(list(strips), colors=[BODY_COLOR],
                                              radii=[0.05]))
