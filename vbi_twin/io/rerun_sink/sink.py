"""The rerun sink: one recording stream, its destinations, samples and whole histories."""

from __future__ import annotations

from pathlib import Path
import subprocess
from typing import Any, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
from vbi_twin.io.rerun_sink.blueprint import (
    _AXLE_COLORS, _COLORS, _entity_name, AASHTO_LIMIT, CorridorLayout, make_blueprint, MIDSPANS,
    TIMELINE)
from vbi_twin.io.rerun_sink.ground import Ground, log_contact_styles, log_ground
from vbi_twin.io.rerun_sink.viewer import RerunSinkError, start_grpc_server, stop_server


class RerunSink:
    """
    Logs the twin's state to one rerun recording.

    Parameters
    ----------
    recording : rr.RecordingStream, optional
        The stream to log to (default: a new one for ``application_id``).
    application_id : str
        Rerun application id.
    recording_id : str, optional
        Rerun recording id (same id = same recording across processes).
    exaggeration : float
        Display factor of the deflected shapes and axle points.
    limit : float
        The 1+IM limit line (default AASHTO 1.33).
    layout : CorridorLayout, optional
        Corridor geometry for the reference line and the view range.
    w_ref : float
        Typical deflection (m) for the view range.
    ground : Ground, optional
        The approach slabs' ground (settled road and soil, voids, faulting) and the view of
        their contact lengths (:mod:`vbi_twin.io.rerun_sink.ground`).
    sensors : mapping, optional
        Virtual sensors ``{name: quantity}`` and estimated parameters ``estimates``: their
        views and styles (:mod:`vbi_twin.io.rerun_sink.sensors`).

    """

    def __init__(self, recording: Any = None, *, application_id: str = 'vbi_twin',
                 recording_id: Optional[str] = None, exaggeration: float = 100.0,
                 limit: float = AASHTO_LIMIT, layout: Optional[CorridorLayout] = None,
                 w_ref: float = 0.005, ground: Optional[Ground] = None,
                 sensors: Optional[Mapping[str, str]] = None, estimates: Sequence[str] = ()
                 ) -> None:
        import rerun as rr
        self.rr = rr
        if not (exaggeration > 0.0 and np.isfinite(exaggeration)):
            raise RerunSinkError(f'exaggeration {exaggeration!r}: expected a positive number')
        self.rec = recording if recording is not None else rr.RecordingStream(
            application_id, recording_id=recording_id)
        self.exaggeration = float(exaggeration)
        self.limit = float(limit)
        self.layout = layout
        self.w_ref = float(w_ref)
        self.ground = ground
        self.sensors, self.estimates = dict(sensors or {}), tuple(estimates)
        self._server: Optional[subprocess.Popen] = None
        self._axle_names: List[str] = []
        self._styled: set = set()
        self.url: Optional[str] = None

    # -- destinations -------------------------------------------------------------------------
    def blueprint(self) -> Any:
        """Return the default blueprint for this sink's layout and exaggeration."""
        from vbi_twin.io.rerun_sink.sensors import quantities_in
        g = self.ground
        return make_blueprint(self.layout, self.exaggeration, self.w_ref,
                              g.depth if g else 0.0, bool(g and g.slabs),
                              quantities_in(self.sensors), self.estimates)

    def save(self, path: Union[str, Path]) -> None:
        """
        Stream everything logged from now on into an ``.rrd`` file (with the blueprint).

        Raises
        ------
        OutputPathError
            ``path`` is a directory or cannot be written.
        RerunSinkError
            rerun cannot create the file.

        """
        from vbi_twin.io.outputs import check_output
        p = check_output(path)
        try:
            self.rec.save(str(p), default_blueprint=self.blueprint())
        except RuntimeError as exc:
            raise RerunSinkError(f'cannot write {p}: {exc}') from None

    def connect(self, url: Optional[str] = None) -> None:
        """Stream to a viewer or server at ``url`` (default: 127.0.0.1, port 9876)."""
        self.url = url or 'rerun+http://127.0.0.1:9876/proxy'
        self.rec.connect_grpc(self.url, default_blueprint=self.blueprint())

    def serve(self, port: int = 9876, memory_limit: str = '1GiB',
              startup_timeout_s: float = 20.0) -> str:
        """
        Serve gRPC on 127.0.0.1:``port`` and stream to it; return the URL for viewers.

        Starts ``rerun --serve-grpc --bind 127.0.0.1`` in its own process group (stopped by
        :meth:`close`); viewers connect with ``rerun <url>``.

        Raises
        ------
        RerunSinkError
            The port is taken or the server does not come up.

        """
        self._server = start_grpc_server(int(port), memory_limit, startup_timeout_s)
        self.connect(f'rerun+http://127.0.0.1:{int(port)}/proxy')
        return self.url

    @property
    def server_pid(self) -> Optional[int]:
        """PID of the gRPC server process started by :meth:`serve`, if any."""
        return self._server.pid if self._server is not None else None

    def _stop_server(self) -> None:
        if self._server is not None:
            stop_server(self._server)
            self._server = None

    def close(self) -> None:
        """Flush, disconnect and stop a server started by :meth:`serve`."""
        try:
            self.rec.flush(timeout_sec=10.0)
        except TypeError:  # pragma: no cover - older signature
            self.rec.flush()
        self.rec.disconnect()
        self._stop_server()

    def __enter__(self) -> 'RerunSink':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- static content -----------------------------------------------------------------------
    def log_static(self, axle_names: Sequence[str] = ()) -> None:
        """Log the styles and the reference geometry (once, before the data)."""
        rr = self.rr
        rec = self.rec
        for name, label in MIDSPANS.items():
            rec.log(f'/midspan/{name}', rr.SeriesLines(colors=[_COLORS[name]], names=[label],
                                                       widths=[1.5]), static=True)
        rec.log('/impact_factor/running', rr.SeriesLines(
            colors=[_COLORS['running']], names=['running 1+IM'], widths=[2.0]), static=True)
        rec.log('/impact_factor/crossing', rr.SeriesPoints(
            colors=[_COLORS['crossing']], names=['1+IM per crossing'], markers=['circle'],
            marker_sizes=[6.0]), static=True)
        rec.log('/impact_factor/limit', rr.SeriesLines(
            colors=[_COLORS['limit']], names=[f'limit {self.limit:g} (AASHTO)'], widths=[2.0]),
            static=True)
        self.set_axle_names(axle_names)
        if self.layout is not None:
            x0, x1 = self.layout.x_range
            rec.log('/shapes/reference', rr.LineStrips2D(
                [[[x0, 0.0], [x1, 0.0]]], colors=[_COLORS['reference']], radii=[0.03]),
                static=True)
            ends = sorted({p for _, a, b in self.layout.spans for p in (a, b)})
            rec.log('/shapes/supports', rr.Points2D(
                [[x, 0.0] for x in ends], colors=[_COLORS['supports']], radii=[0.25]),
                static=True)
            if self.ground is not None:
                log_ground(self, self.ground, 0.15 * self.layout.length)
        if self.ground is not None:
            log_contact_styles(self, [g.name for g in self.ground.slabs])
        from vbi_twin.io.rerun_sink.sensors import log_estimate_styles, log_sensor_styles
        log_sensor_styles(self, self.sensors)
        log_estimate_styles(self, self.estimates)
        rec.log('/events', rr.TextLog(
            f'deflections drawn x{self.exaggeration:g} (display y = -w x {self.exaggeration:g});'
            f' 1+IM limit {self.limit:g}', level='INFO'), static=True)

    def set_axle_names(self, names: Sequence[str]) -> None:
        """Style the contact-force series of these axles (new names only)."""
        rr = self.rr
        for i, name in enumerate(names):
            if name in self._styled:
                continue
            self._styled.add(name)
            self._axle_names.append(name)
            color = _AXLE_COLORS[(len(self._axle_names) - 1) % len(_AXLE_COLORS)]
            self.rec.log(f'/contact_force/{_entity_name(name)}',
                         rr.SeriesLines(colors=[color], names=[name], widths=[1.2]), static=True)

    # -- display coordinates ------------------------------------------------------------------
    def display(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``(n, 2)`` display points of road coordinates ``x`` and deflections ``w`` (m)."""
        x = np.asarray(x, dtype=float)
        w = np.asarray(w, dtype=float)
        return np.column_stack([x, -self.exaggeration * w])

    # -- one sample at a time (live) ----------------------------------------------------------
    def set_time(self, t: float) -> None:
        """Set ``sim_time`` (s) for the following ``log_*`` calls."""
        self.rec.set_time(TIMELINE, duration=float(t))

    def log_shape(self, name: str, x: np.ndarray, w: np.ndarray) -> None:
        """Deflected shape of one structure: road ``x`` (m) and deflection ``w`` (m, up +)."""
        color = _COLORS.get(name, (0, 0, 0))
        self.rec.log(f'/shapes/{_entity_name(name)}', self.rr.LineStrips2D(
            [self.display(x, w)], colors=[color], radii=[0.06]))

    def log_midspan(self, name: str, w: float) -> None:
        """Midspan deflection ``w`` (m, up +) of ``deck``/``deck_static``/``slab1``/``slab2``."""
        if np.isfinite(w):
            self.rec.log(f'/midspan/{_entity_name(name)}', self.rr.Scalars(1e3 * float(w)))

    def log_axles(self, x: Sequence[float], force: Optional[Sequence[float]] = None,
                  w: Optional[Sequence[float]] = None,
                  names: Optional[Sequence[str]] = None) -> None:
        """
        Axle positions ``x`` (m), contact forces ``force`` (N) and surface under them ``w`` (m).

        ``names`` (default ``axle0``, ``axle1``, ...) label the contact-force series.
        """
        x = np.asarray(x, dtype=float)
        if names is None:
            names = [f'axle{i}' for i in range(len(x))]
        self.set_axle_names(names)
        wy = np.zeros_like(x) if w is None else np.asarray(w, dtype=float)
        if len(x):
            self.rec.log('/shapes/axles', self.rr.Points2D(
                self.display(x, wy), radii=[0.35], colors=self._axle_colors(names)))
        if force is not None:
            for name, f in zip(names, np.asarray(force, dtype=float)):
                if np.isfinite(f):
                    self.rec.log(f'/contact_force/{_entity_name(name)}',
                                 self.rr.Scalars(1e-3 * float(f)))

    def _axle_colors(self, names: Sequence[str]) -> List[Tuple[int, int, int]]:
        idx = {n: i for i, n in enumerate(self._axle_names)}
        return [_AXLE_COLORS[idx.get(n, 0) % len(_AXLE_COLORS)] for n in names]

    def log_impact_factor(self, running: float) -> None:
        """Log the running 1+IM (and the limit line at the same time)."""
        if np.isfinite(running):
            self.rec.log('/impact_factor/running', self.rr.Scalars(float(running)))
            self.rec.log('/impact_factor/limit', self.rr.Scalars(self.limit))

    def log_crossing(self, impact_factor: float, label: str = '') -> None:
        """1+IM of a finished crossing (a point, and a line on ``/events``)."""
        if np.isfinite(impact_factor):
            self.rec.log('/impact_factor/crossing', self.rr.Scalars(float(impact_factor)))
        level = 'WARN' if impact_factor > self.limit else 'INFO'
        self.rec.log('/events', self.rr.TextLog(
            f'crossing {label}: 1+IM = {impact_factor:.4f}'
            + (f' > limit {self.limit:g}' if level == 'WARN' else ''), level=level))

    def log_event(self, text: str, level: str = 'INFO') -> None:
        """Log a line on ``/events``."""
        self.rec.log('/events', self.rr.TextLog(str(text), level=level))

    # -- whole histories (columns) ------------------------------------------------------------
    def _times(self, t: np.ndarray) -> Any:
        return [self.rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=float))]

    def series_scalar(self, entity: str, t: np.ndarray, values: np.ndarray,
                      scale: float = 1.0) -> int:
        """Send a scalar history to ``entity`` (non-finite samples dropped); return rows."""
        t = np.asarray(t, dtype=float)
        v = np.asarray(values, dtype=float) * scale
        ok = np.isfinite(v) & np.isfinite(t)
        if not ok.any():
            return 0
        self.rec.send_columns(entity, indexes=self._times(t[ok]),
                              columns=self.rr.Scalars.columns(scalars=v[ok]))
        return int(ok.sum())

    def series_midspan(self, name: str, t: np.ndarray, w: np.ndarray) -> int:
        """Midspan deflection history (m, up +; shown in mm)."""
        return self.series_scalar(f'/midspan/{_entity_name(name)}', t, w, 1e3)

    def series_contact_force(self, name: str, t: np.ndarray, f: np.ndarray) -> int:
        """Contact force history of one axle (N; shown in kN)."""
        self.set_axle_names([name])
        return self.series_scalar(f'/contact_force/{_entity_name(name)}', t, f, 1e-3)

    def series_impact_factor(self, t: np.ndarray, running: np.ndarray) -> int:
        """Send the running 1+IM history and the limit line over the same times."""
        n = self.series_scalar('/impact_factor/running', t, running)
        t = np.asarray(t, dtype=float)
        if len(t):
            self.series_scalar('/impact_factor/limit', [t[0], t[-1]], [self.limit] * 2)
        return n

    def series_crossings(self, t: np.ndarray, values: np.ndarray) -> int:
        """1+IM per finished crossing at the times ``t`` (s)."""
        return self.series_scalar('/impact_factor/crossing', t, values)

    def series_shapes(self, name: str, t: np.ndarray, x: Sequence[np.ndarray],
                      w: Sequence[np.ndarray]) -> int:
        """Deflected shapes of one structure at times ``t``: ``x[k]``, ``w[k]`` (m)."""
        if not len(t):
            return 0
        strips = [self.display(xk, wk) for xk, wk in zip(x, w)]
        cols = self.rr.LineStrips2D.columns(strips=strips).partition([1] * len(strips))
        self.rec.send_columns(f'/shapes/{_entity_name(name)}', indexes=self._times(t),
                              columns=cols)
        color = _COLORS.get(name, (0, 0, 0))
        self.rec.log(f'/shapes/{_entity_name(name)}',
                     self.rr.LineStrips2D.from_fields(colors=[color], radii=[0.06]), static=True)
        return len(strips)

    def series_axles(self, t: np.ndarray, x: Sequence[np.ndarray],
                     w: Optional[Sequence[np.ndarray]] = None,
                     names: Optional[Sequence[Sequence[str]]] = None) -> int:
        """Axle points at times ``t``: positions ``x[k]`` (m), surface ``w[k]`` (m)."""
        if not len(t):
            return 0
        pts, colors, lengths = [], [], []
        for k, xk in enumerate(x):
            xk = np.asarray(xk, dtype=float)
            wk = np.zeros_like(xk) if w is None else np.asarray(w[k], dtype=float)
            pts.append(self.display(xk, wk))
            nk = names[k] if names is not None else [f'axle{i}' for i in range(len(xk))]
            colors.extend(self._axle_colors(nk))
            lengths.append(len(xk))
        cols = self.rr.Points2D.columns(
            positions=np.concatenate(pts) if pts else np.zeros((0, 2)),
            colors=np.array(colors, dtype=np.uint8).reshape(-1, 3)).partition(lengths)
        self.rec.send_columns('/shapes/axles', indexes=self._times(t), columns=cols)
        self.rec.log('/shapes/axles', self.rr.Points2D.from_fields(radii=[0.35]), static=True)
        return len(lengths)


def open_sink(*, rrd: Optional[Union[str, Path]] = None, connect: Optional[str] = None,
              serve: bool = False, port: int = 9876, **kwargs: Any) -> RerunSink:
    """
    Make a :class:`RerunSink` with one destination.

    Parameters
    ----------
    rrd : path, optional
        Save to this ``.rrd`` file.
    connect : str, optional
        Connect to a viewer at this gRPC URL (``rerun+http://127.0.0.1:9876/proxy``).
    serve : bool
        Serve gRPC on 127.0.0.1:``port`` (the URL is in ``sink.url``).
    port : int
        Port of the server (``serve`` only).
    **kwargs
        Passed to :class:`RerunSink`.

    Raises
    ------
    RerunSinkError
        None or more than one destination given, or the destination fails.

    """
    chosen = [d for d in (rrd is not None, connect is not None, bool(serve)) if d]
    if len(chosen) != 1:
        raise RerunSinkError('give exactly one destination: an .rrd file, a viewer URL to '
                             'connect to, or serve')
    sink = RerunSink(**kwargs)
    if rrd is not None:
        sink.save(rrd)
    elif connect is not None:
        sink.connect(connect)
    else:
        sink.serve(port)
    return sink
