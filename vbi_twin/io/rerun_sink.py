"""
A thin rerun sink for the twin: deflected shapes, midspan histories, contact forces and 1+IM.

Everything goes to one explicit ``rr.RecordingStream`` on the ``sim_time`` timeline (a duration
in seconds), under these entity paths:

=============================  =============  ===============================================
entity                         archetype      content (units)
=============================  =============  ===============================================
``/shapes/<name>``             LineStrips2D   deflected shape of ``deck``/``slab1``/``slab2``
``/shapes/axles``              Points2D       axle positions on the deflected surface
``/shapes/reference``          LineStrips2D   undeflected road line (static)
``/shapes/supports``           Points2D       structure ends (static)
``/midspan/<name>``            Scalars        midspan deflection of ``deck``, ``deck_static``
                                              (quasi-static), ``slab1``, ``slab2`` (mm, up +)
``/contact_force/<axle>``      Scalars        tyre contact force per axle (kN, compression +)
``/impact_factor/running``     Scalars        running 1+IM (max |w| so far / max |w_static|)
``/impact_factor/crossing``    Scalars        1+IM of each finished crossing (points)
``/impact_factor/limit``       Scalars        the limit line (AASHTO 1.33)
``/events``                    TextLog        crossings, warnings
=============================  =============  ===============================================

The shape view uses display coordinates: ``x`` = road coordinate (m), ``y = -w * exaggeration``
(m), because rerun's 2D views draw ``y`` downwards: a deck deflecting down under a truck is drawn
below the undeflected line.  The exaggeration factor is logged on ``/events`` and in the view
title.  ``series_*`` methods send whole histories at once (columns, fast); ``log_*`` methods log
one sample (for a live monitor).

Destinations (:func:`open_sink`): save to an ``.rrd`` file, connect to a viewer over gRPC, or
serve gRPC on 127.0.0.1 (a ``rerun --serve-grpc --bind 127.0.0.1`` process started and owned by
the sink: the SDK's own ``serve_grpc`` listens on every interface).  The SDK does not collect
usage data; :func:`disable_viewer_analytics` runs ``rerun analytics disable`` before any rerun
binary is started here.
"""

from __future__ import annotations

from dataclasses import dataclass
import logging
import os
from pathlib import Path
import re
import shutil
import signal
import socket
import subprocess
import time
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from vbi_twin.core.errors import VbiError

_LOG = logging.getLogger(__name__)

#: AASHTO LRFD dynamic load allowance 1 + IM = 1.33.
AASHTO_LIMIT = 1.33
#: Timeline of every time-varying entity.
TIMELINE = 'sim_time'
#: Structures of the corridor, in road order.
STRUCTURES = ('slab1', 'deck', 'slab2')
#: Midspan series and their legend names.
MIDSPANS = {'deck': 'deck (dynamic)', 'deck_static': 'deck (quasi-static)',
            'slab1': 'approach slab 1', 'slab2': 'approach slab 2'}

_COLORS = {
    'deck': (31, 119, 180), 'deck_static': (150, 150, 150), 'slab1': (44, 160, 44),
    'slab2': (214, 39, 40), 'running': (255, 127, 14), 'crossing': (148, 103, 189),
    'limit': (200, 0, 0), 'reference': (120, 120, 120), 'supports': (60, 60, 60),
}
_AXLE_COLORS = ((255, 127, 14), (23, 190, 207), (188, 189, 34), (227, 119, 194),
                (140, 86, 75), (127, 127, 127))


class RerunSinkError(VbiError):
    """A rerun destination cannot be opened (viewer binary missing, port busy, ...)."""


def rerun_binary() -> Path:
    """
    Path of the viewer binary shipped in the rerun-sdk wheel (``rerun_cli/rerun``).

    Raises
    ------
    RerunSinkError
        The binary is not installed.

    """
    try:
        import rerun_cli
        p = Path(rerun_cli.__file__).parent / 'rerun'
        if p.is_file():
            return p
    except ImportError:
        pass
    found = shutil.which('rerun')
    if found:
        return Path(found)
    raise RerunSinkError('the rerun viewer binary is not installed (pip install rerun-sdk)')


def disable_viewer_analytics(binary: Optional[Path] = None,
                             env: Optional[Mapping[str, str]] = None) -> bool:
    """
    Run ``rerun analytics disable`` (the viewer's documented opt-out; idempotent).

    It writes ``analytics.json`` in the rerun config directory (``$XDG_CONFIG_HOME/rerun``,
    default ``~/.config/rerun``) of ``env``.  Returns True when the command succeeded.
    """
    try:
        exe = binary or rerun_binary()
        r = subprocess.run([str(exe), 'analytics', 'disable'], capture_output=True, text=True,
                           timeout=30, env=dict(env) if env is not None else None, check=False)
    except (RerunSinkError, OSError, subprocess.TimeoutExpired) as exc:
        _LOG.warning('could not disable rerun analytics: %s', exc)
        return False
    if r.returncode != 0:
        _LOG.warning('rerun analytics disable failed: %s', (r.stderr or r.stdout).strip())
    return r.returncode == 0


def _entity_name(name: str) -> str:
    """Make ``name`` one entity-path part (letters, digits, ``_``, ``-``)."""
    return re.sub(r'[^A-Za-z0-9_\-]', '_', str(name)) or '_'


@dataclass(frozen=True)
class CorridorLayout:
    """
    Road coordinates of the corridor structures (m).

    ``spans`` maps ``slab1``/``deck``/``slab2`` to ``(x_start, x_end)``; a corridor without
    approach slabs has only ``deck``.
    """

    spans: Tuple[Tuple[str, float, float], ...]

    @classmethod
    def from_config(cls, cfg: Any) -> 'CorridorLayout':
        """Layout of a :class:`~vbi_twin.core.config.VbiConfig` (slab, deck, slab)."""
        ls, span = float(cfg.slab.length), float(cfg.deck.span)
        if ls > 0.0:
            return cls((('slab1', 0.0, ls), ('deck', ls, ls + span),
                        ('slab2', ls + span, 2 * ls + span)))
        return cls((('deck', 0.0, span),))

    @classmethod
    def from_model(cls, model: Any) -> 'CorridorLayout':
        """Layout of a built :class:`~vbi_twin.core.model.Model`."""
        sm = model.structure
        return cls(tuple((n, *sm.span(n)) for n in STRUCTURES if sm.has(n)))

    @property
    def x_range(self) -> Tuple[float, float]:
        """Road coordinates of the corridor ends (m)."""
        return min(s[1] for s in self.spans), max(s[2] for s in self.spans)

    @property
    def length(self) -> float:
        """Total road distance covered by the structures (m)."""
        a, b = self.x_range
        return b - a

    def span(self, name: str) -> Optional[Tuple[float, float]]:
        """``(x_start, x_end)`` of one structure, or None."""
        for n, a, b in self.spans:
            if n == name:
                return a, b
        return None


def auto_exaggeration(layout: CorridorLayout, w_ref: float, fraction: float = 0.06) -> float:
    """
    Display factor that draws a deflection ``w_ref`` (m) as ``fraction`` of the corridor length.

    Rounded down to 1, 2 or 5 times a power of ten.
    """
    w_ref = abs(float(w_ref))
    if not np.isfinite(w_ref) or w_ref <= 0.0:
        return 100.0
    raw = fraction * layout.length / w_ref
    p = 10.0 ** np.floor(np.log10(raw))
    for m in (5.0, 2.0, 1.0):
        if raw >= m * p:
            return float(m * p)
    return float(p)


def make_blueprint(layout: Optional[CorridorLayout] = None, exaggeration: float = 100.0,
                   w_ref: float = 0.005) -> Any:
    """
    Build the default layout: the deflected-shape view on top, the time series below.

    Parameters
    ----------
    layout : CorridorLayout, optional
        Sets the visible road range of the shape view.
    exaggeration : float
        Display factor of the deflections (for the title and the visible range).
    w_ref : float
        Deflection (m) the visible range is made for.

    """
    import rerun.blueprint as rrb
    bounds = None
    if layout is not None:
        x0, x1 = layout.x_range
        pad = 0.03 * layout.length
        amp = max(abs(w_ref) * exaggeration, 0.02 * layout.length)
        bounds = rrb.VisualBounds2D(x_range=[x0 - pad, x1 + pad], y_range=[-0.8 * amp, 1.6 * amp])
    shapes = rrb.Spatial2DView(
        origin='/shapes', name=f'Deflected shape (road x in m, deflection x{exaggeration:g})',
        visual_bounds=bounds, background=(255, 255, 255))
    series = rrb.Horizontal(
        rrb.TimeSeriesView(origin='/midspan', name='Midspan deflection (mm, up +)',
                           plot_legend=rrb.PlotLegend('RightBottom', visible=True)),
        rrb.TimeSeriesView(origin='/contact_force', name='Contact force per axle (kN)',
                           plot_legend=rrb.PlotLegend('RightBottom', visible=True)),
        rrb.TimeSeriesView(origin='/impact_factor', name='1+IM (running, per crossing, limit)',
                           plot_legend=rrb.PlotLegend('RightBottom', visible=True)),
    )
    return rrb.Blueprint(
        rrb.Vertical(shapes, series, row_shares=[1.0, 1.0]),
        rrb.TimePanel(timeline=TIMELINE, state='collapsed'),
        collapse_panels=True,
    )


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

    """

    def __init__(self, recording: Any = None, *, application_id: str = 'vbi_twin',
                 recording_id: Optional[str] = None, exaggeration: float = 100.0,
                 limit: float = AASHTO_LIMIT, layout: Optional[CorridorLayout] = None,
                 w_ref: float = 0.005) -> None:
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
        self._server: Optional[subprocess.Popen] = None
        self._axle_names: List[str] = []
        self._styled: set = set()
        self.url: Optional[str] = None

    # -- destinations -------------------------------------------------------------------------
    def blueprint(self) -> Any:
        """Return the default blueprint for this sink's layout and exaggeration."""
        return make_blueprint(self.layout, self.exaggeration, self.w_ref)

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
        exe = rerun_binary()
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            if s.connect_ex(('127.0.0.1', int(port))) == 0:
                raise RerunSinkError(f'port {port} on 127.0.0.1 is already in use')
        disable_viewer_analytics(exe)
        cmd = [str(exe), '--serve-grpc', '--bind', '127.0.0.1', '--port', str(int(port)),
               '--server-memory-limit', memory_limit]
        self._server = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, start_new_session=True)
        deadline = time.monotonic() + startup_timeout_s
        while time.monotonic() < deadline:
            if self._server.poll() is not None:
                err = self._server.stderr.read().decode('utf-8', 'replace') if \
                    self._server.stderr else ''
                self._server = None
                raise RerunSinkError(f'rerun server exited at start: {err.strip()[-500:]}')
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                if s.connect_ex(('127.0.0.1', int(port))) == 0:
                    break
            time.sleep(0.05)
        else:
            self._stop_server()
            raise RerunSinkError(f'rerun server did not listen on 127.0.0.1:{port} within '
                                 f'{startup_timeout_s:g} s')
        self.connect(f'rerun+http://127.0.0.1:{int(port)}/proxy')
        return self.url

    @property
    def server_pid(self) -> Optional[int]:
        """PID of the gRPC server process started by :meth:`serve`, if any."""
        return self._server.pid if self._server is not None else None

    def _stop_server(self) -> None:
        if self._server is None:
            return
        try:
            os.killpg(self._server.pid, signal.SIGTERM)
            self._server.wait(timeout=5.0)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(self._server.pid, signal.SIGKILL)
                self._server.wait(timeout=5.0)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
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


# --------------------------------------------------------------------------------------------
# A whole in-process run
# --------------------------------------------------------------------------------------------

def running_impact_factor(dyn: np.ndarray, static: np.ndarray, threshold: float = 0.1
                          ) -> np.ndarray:
    """
    Return the running 1+IM: ``max |dyn|`` so far over ``max |static|`` so far.

    NaN while the static maximum so far is below ``threshold`` times its final value (the
    ratio of two near-zero numbers before the truck reaches the deck is meaningless).
    """
    d = np.maximum.accumulate(np.abs(np.asarray(dyn, dtype=float)))
    s = np.maximum.accumulate(np.abs(np.asarray(static, dtype=float)))
    out = np.full(d.shape, np.nan)
    if not len(s) or s[-1] <= 0.0:
        return out
    ok = s >= threshold * s[-1]
    out[ok] = d[ok] / s[ok]
    return out


def sample_shapes(model: Any, every: int, n_steps: Optional[int] = None) -> Dict[str, Any]:
    """
    Re-run a model with :class:`~vbi_twin.core.stepper.CoupledStepper` and sample its state.

    Parameters
    ----------
    model : Model
        The built model (the staggered scheme: shapes of an ``iterated`` run are those of the
        staggered run, which differ by the coupling error only).
    every : int
        Sample every ``every`` steps (and at the last step).
    n_steps : int, optional
        Steps to run (default ``model.n_steps``).

    Returns
    -------
    dict
        ``t`` (n,), ``shapes`` {name: (x, [w_k])}, ``axle_x`` (n, nax), ``axle_w`` (n, nax)
        (surface under each axle, m).

    """
    from vbi_twin.core.stepper import CoupledStepper
    n_steps = int(model.n_steps if n_steps is None else n_steps)
    every = max(1, int(every))
    cs = CoupledStepper(model)
    names = [n for n in STRUCTURES if model.structure.has(n)]
    xs: Dict[str, np.ndarray] = {}
    ws: Dict[str, List[np.ndarray]] = {n: [] for n in names}
    ts, ax, aw = [], [], []

    def sample() -> None:
        ts.append(cs.t)
        for n in names:
            x, w = cs.bridge.shape(n)
            xs.setdefault(n, x)
            ws[n].append(w)
        ax.append(np.array(cs.x, dtype=float))
        aw.append(np.array(cs.surf[:, 0], dtype=float))

    sample()
    for k in range(1, n_steps + 1):
        cs.step()
        if k % every == 0 or k == n_steps:
            sample()
    return {'t': np.array(ts), 'shapes': {n: (xs[n], ws[n]) for n in names},
            'axle_x': np.array(ax), 'axle_w': np.array(aw)}


def static_reference(model: Any, samples: int = 400) -> float:
    """
    Largest quasi-static deck midspan deflection (m) of a model's run (for the view range).

    The static axle loads swept along their scheduled positions at ``samples`` times.
    """
    from vbi_twin.core.responses import quasi_static
    from vbi_twin.core.stepper import FleetStepper
    fs = FleetStepper(model.fleet, model.structure.nm, model.profile)
    ts = np.linspace(0.0, model.n_steps * model.dt, int(samples))
    xs = np.array([fs.kinematics(t)[0] for t in ts])
    w, _ = quasi_static(model, xs)
    return float(np.max(np.abs(w))) if len(w) else 0.0


def axle_labels(model: Any) -> List[str]:
    """Axle names ``<vehicle>/<i>`` of a model's fleet, in fleet order."""
    fleet = model.fleet
    count: Dict[int, int] = {}
    out = []
    for v in np.asarray(fleet.vehicle, dtype=int):
        i = count.get(v, 0)
        count[v] = i + 1
        out.append(f'{fleet.names[v]}/{i}')
    return out


def log_result(sink: RerunSink, result: Any, model: Any = None, *,
               shape_rate_hz: float = 50.0, with_shapes: bool = True) -> Dict[str, int]:
    """
    Log a whole :class:`~vbi_twin.core.simulate.Result` of :func:`simulate` to ``sink``.

    Histories at every step (midspans, contact forces, running 1+IM), the crossing's 1+IM at
    the end, and (``with_shapes``) deflected shapes and axle points at ``shape_rate_hz``
    re-computed with the stepper.  Returns the rows logged per kind.
    """
    from vbi_twin.core.model import build_model
    model = model if model is not None else build_model(result.config)
    if sink.layout is None:
        sink.layout = CorridorLayout.from_model(model)
    names = axle_labels(model)
    sink.log_static(names)
    t = np.asarray(result.t, dtype=float)
    counts = {
        'deck': sink.series_midspan('deck', t, result.deck_mid),
        'deck_static': sink.series_midspan('deck_static', t, result.deck_mid_static),
    }
    if model.structure.has('slab1'):
        counts['slab1'] = sink.series_midspan('slab1', t, result.slab1_mid)
        counts['slab2'] = sink.series_midspan('slab2', t, result.slab2_mid)
    f = np.asarray(result.contact_force, dtype=float)
    counts['contact_force'] = sum(sink.series_contact_force(n, t, f[:, j])
                                  for j, n in enumerate(names))
    counts['running'] = sink.series_impact_factor(
        t, running_impact_factor(result.deck_mid, result.deck_mid_static))
    ifac = float(result.impact_factor)
    sink.rec.set_time(TIMELINE, duration=float(t[-1]))
    sink.log_crossing(ifac, ', '.join(model.fleet.names))
    counts['crossing'] = 1
    if with_shapes:
        every = max(1, int(round(1.0 / (shape_rate_hz * model.dt))))
        s = sample_shapes(model, every, len(t) - 1)
        counts['shapes'] = 0
        for n, (x, w) in s['shapes'].items():
            counts['shapes'] += sink.series_shapes(n, s['t'], [x] * len(w), w)
        counts['axles'] = sink.series_axles(s['t'], list(s['axle_x']), list(s['axle_w']),
                                            [names] * len(s['t']))
    return counts


def view_result(result: Any, model: Any = None, *, rrd: Optional[Union[str, Path]] = None,
                connect: Optional[str] = None, serve: bool = False, port: int = 9876,
                exaggeration: Optional[float] = None, shape_rate_hz: float = 50.0
                ) -> Tuple[RerunSink, Dict[str, int]]:
    """Open a sink with one destination, log a run to it and return ``(sink, counts)``."""
    from vbi_twin.core.model import build_model
    model = model if model is not None else build_model(result.config)
    layout = CorridorLayout.from_model(model)
    w_ref = float(np.max(np.abs(result.deck_mid_static))) or 0.005
    exag = exaggeration if exaggeration is not None else auto_exaggeration(layout, w_ref)
    sink = open_sink(rrd=rrd, connect=connect, serve=serve, port=port, exaggeration=exag,
                     layout=layout, w_ref=w_ref)
    counts = log_result(sink, result, model, shape_rate_hz=shape_rate_hz)
    return sink, counts


__all__ = ['AASHTO_LIMIT', 'CorridorLayout', 'RerunSink', 'RerunSinkError', 'TIMELINE',
           'auto_exaggeration', 'axle_labels', 'disable_viewer_analytics', 'log_result',
           'make_blueprint', 'open_sink', 'rerun_binary', 'running_impact_factor',
           'sample_shapes', 'static_reference', 'view_result']
