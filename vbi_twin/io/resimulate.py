"""
What-if replays: the recorded trucks of a session on a bridge with a changed model.

``vbi-twin replay FILE.mcap --resimulate`` reads the truck inputs from the recorded axle states
(``/vbi/axles``: JointState, names ``<vehicle>/<i>``, position x (m), velocity dx/dt (m/s),
effort contact force (N), stamped with the simulation time), rebuilds each vehicle's
kinematics (direction, speed, entry time, start gap, axle offsets) and runs
:func:`~vbi_twin.core.simulate.simulate` twice: with the base configuration (the bridge of the
recording) and with the overrides applied (e.g. ``soil.modulus=1e6``).

Where the numbers come from
---------------------------
- Kinematics: from the recorded positions (and velocities when recorded; the nodes record
  them, :func:`~vbi_twin.io.mcap_rerun.write_session_mcap` does not, and then the speed is
  a least-squares fit).  The configuration's vehicles model constant speeds, so a vehicle
  whose positions are not on one straight line in time is replayed at its mean speed (and a
  note says by how much the positions differ).
- Base configuration (bridge, soil, profile, solver, and the vehicles' sprung-mass
  parameters): ``--config`` if given, else the configuration stored in the recording (the
  rosbag2 metadata ``custom_data`` key :data:`CONFIG_KEY`, or an MCAP metadata record
  :data:`METADATA_NAME` with the key ``config``: the params-file YAML of the run), else the
  built-in case study.  The source is part of the report.
- Sprung masses: the base configuration's vehicle of the same name, else one with the same
  number of axles (noted), else moving forces of the recorded static axle loads (noted).
  Recorded static loads (the efforts at t = 0) that differ from the configuration's are
  noted: the parameters are then probably not those of the recording.
- Recorded 1+IM: the monitor's per-crossing values (``/vbi/impact_factor/crossing``), and
  the recorded deck midspan (``/vbi/midspan``, entry ``deck``) over the quasi-static response
  of the base deck under the recorded axle positions (moment too, when recorded).

The resimulated session can be written in the nodes' topics and message layouts
(:func:`write_twin_session`), so that ``vbi-twin to-rrd``, ``rosbags`` and Foxglove open it.
No ROS is needed here.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import logging
import math
from pathlib import Path
import tempfile
import time
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np
import yaml

from vbi_twin.core.config import AxleConfig, VbiConfig, VehicleConfig
from vbi_twin.core.errors import VbiError
from vbi_twin.io.config import apply_overrides, dump_yaml, from_dict, load_config, to_dict
from vbi_twin.io.mcap_rosbag2 import QosProfile, Recording, Rosbag2McapWriter, cdr_encoder
from vbi_twin.io.outputs import check_output
from vbi_twin import topics as T

_LOG = logging.getLogger(__name__)

#: rosbag2 ``custom_data`` key of the run's configuration (params-file YAML text).
CONFIG_KEY = 'vbi_twin.config'
#: Name of an MCAP metadata record that may hold the configuration under the key ``config``.
METADATA_NAME = 'vbi_twin'
#: Topic of the recorded axle states.
AXLES_TOPIC = T.AXLES
#: Topic of the recorded midspan responses.
MIDSPAN_TOPIC = T.MIDSPAN
#: Positions (m) closer than this are the same; offsets within it match the configuration.
POSITION_TOL = 1e-6


class ResimulateError(VbiError):
    """The recording holds no truck input that can be re-simulated."""


# --------------------------------------------------------------------------------------------
# Vehicles from the recorded axle states
# --------------------------------------------------------------------------------------------

@dataclass
class RecordedVehicle:
    """
    One vehicle rebuilt from its recorded axle states.

    Attributes
    ----------
    name : str
        Vehicle name (the part of the axle ids before the last ``/``).
    axle_ids : tuple of str
        Its axle ids, in recorded order.
    columns : tuple of int
        Their columns in the axle history.
    offsets : tuple of float
        Distance (m) of each axle behind the front axle.
    direction : int
        +1 toward +x, -1 toward -x.
    speed : float
        Speed (m/s).
    entry_time : float
        Time (s) at which the vehicle starts moving.
    x_entry : float
        Front-axle position (m) before it starts moving.
    static_loads : tuple of float or None
        Axle loads (N) recorded at t = 0 (the registration message), if any.
    samples : int
        Recorded states of the vehicle.
    fit_residual_m : float
        Largest distance (m) of a recorded front-axle position from the constant-speed line.
    t_first, t_last : float
        First and last recorded stamps (s).
    notes : list of str
        What was assumed.

    """

    name: str
    axle_ids: Tuple[str, ...]
    columns: Tuple[int, ...]
    offsets: Tuple[float, ...]
    direction: int
    speed: float
    entry_time: float
    x_entry: float
    static_loads: Optional[Tuple[float, ...]]
    samples: int
    fit_residual_m: float
    t_first: float
    t_last: float
    notes: List[str] = field(default_factory=list)

    def start_gap(self, corridor_length: float) -> float:
        """Rigid road (m) between the front axle at rest and the corridor end it enters at."""
        return -self.x_entry if self.direction > 0 else self.x_entry - corridor_length

    def to_dict(self) -> Dict[str, Any]:
        """Return the fields as plain JSON-able values."""
        out = asdict(self)
        out.pop('columns')
        return out


def _vehicle_of(axle_id: str) -> str:
    vehicle, sep, _ = axle_id.rpartition('/')
    return vehicle if sep else 'truck'


def _axle_order(ids: List[str]) -> List[str]:
    """Axle ids of one vehicle by their index suffix (recorded order if not numeric)."""
    suffix = [i.rpartition('/')[2] for i in ids]
    if all(s.isdigit() for s in suffix):
        return [i for _, i in sorted(zip((int(s) for s in suffix), ids))]
    return list(ids)


def _line(t: np.ndarray, x: np.ndarray, xd: Optional[np.ndarray]) -> Tuple[int, float, float]:
    """
    Constant-speed line ``x = c + d v t`` through the moving samples.

    Returns ``(d, v, c)``; the speed from the recorded velocities when there are any, else a
    least-squares fit of the positions.
    """
    if xd is not None:
        vel = xd[xd != 0.0]
        d = 1 if float(np.median(vel)) > 0.0 else -1
        v = float(np.median(np.abs(vel)))
        moving = xd != 0.0
        c = float(np.mean(x[moving] - d * v * t[moving]))
        return d, v, c
    b, a = np.polyfit(t, x, 1)
    return (1 if b > 0 else -1), float(abs(b)), float(a)


def _fit_vehicle(name: str, ids: List[str], cols: List[int], hist: Dict[str, Any],
                 default_gap: Optional[float], corridor_length: float
                 ) -> Optional[RecordedVehicle]:
    """Rebuild one vehicle from its columns of the axle history (None: it never moved)."""
    t_all = hist['t']
    x_all = hist['x'][:, cols]
    rows = np.flatnonzero(np.all(np.isfinite(x_all), axis=1) & np.isfinite(t_all))
    if not len(rows):
        return None
    # one state per stamp, in time order (a file may hold repeats)
    _, first = np.unique(t_all[rows], return_index=True)
    rows = rows[first]
    t = t_all[rows]
    x = x_all[rows]
    xd_all = hist['xdot'][:, cols][rows]
    have_v = bool(np.all(np.isfinite(xd_all[:, 0])))
    notes: List[str] = []
    front0 = x[:, 0]
    if have_v:
        moving = xd_all[:, 0] != 0.0
    else:
        moving = np.abs(front0 - front0[0]) > POSITION_TOL * 1e-3
    if moving.sum() < (1 if have_v else 2):
        _LOG.warning('vehicle %s does not move in the recording: not re-simulated', name)
        return None
    d, _, _ = _line(t[moving], front0[moving], xd_all[moving, 0] if have_v else None)
    # offsets behind the front axle (the one furthest in the direction of travel)
    rel = np.median(d * (x[:, :1] - x), axis=0)
    order = np.argsort(rel, kind='stable')
    front = int(order[0])
    offsets = rel - rel[front]
    xf = x[:, front]
    xdf = xd_all[:, front] if have_v else None
    if not have_v:
        moving = np.abs(xf - xf[0]) > POSITION_TOL * 1e-3
    d, v, c = _line(t[moving], xf[moving], xdf[moving] if xdf is not None else None)
    resid = float(np.max(np.abs(xf[moving] - (c + d * v * t[moving]))))
    if resid > 1e-3:
        notes.append(f'{name}: the recorded positions are up to {resid:.3g} m off a constant '
                     f'speed; re-simulated at the mean speed {v:.6g} m/s')
    at_rest_first = (not moving[0]) if have_v else bool(
        abs(xf[0] - (c + d * v * t[0])) > max(POSITION_TOL, 10.0 * resid))
    if at_rest_first:
        x_entry = float(xf[0])
        te = (x_entry - c) / (d * v)
    elif abs(t[0]) < 1e-9:
        x_entry, te = float(xf[0]), 0.0
    else:
        gap = 5.0 if default_gap is None else default_gap
        x_entry = -gap if d > 0 else corridor_length + gap
        te = (x_entry - c) / (d * v)
        notes.append(f'{name}: the recording starts with the vehicle moving (t = {t[0]:.3f} s); '
                     f'its start is taken {gap:g} m before the corridor (start_gap of the '
                     'configuration)')
        if te < 0.0:
            x_entry, te = c, 0.0
    if te < 0.0:
        if te < -1e-6:
            notes.append(f'{name}: entry time {te:.3g} s before the start; set to 0')
        x_entry = x_entry - d * v * te if te < -1e-6 else x_entry
        te = 0.0
    loads = None
    zero = np.flatnonzero(np.abs(t) < 1e-9)
    if len(zero):
        f0 = hist['force'][rows[zero[0]], cols]
        if np.all(np.isfinite(f0)):
            loads = tuple(float(f) for f in f0)
    return RecordedVehicle(name, tuple(ids), tuple(cols), tuple(float(o) for o in offsets),
                           int(d), float(v), float(te), float(x_entry), loads, int(len(rows)),
                           resid, float(t[0]), float(t[-1]), notes)


def recorded_vehicles(recording: Recording, topic: str = AXLES_TOPIC,
                      base: Optional[VbiConfig] = None
                      ) -> Tuple[List[RecordedVehicle], Dict[str, Any]]:
    """
    Rebuild the vehicles of a recording from its axle states.

    Parameters
    ----------
    recording : Recording
        The opened MCAP file.
    topic : str
        Topic of the axle states.
    base : VbiConfig, optional
        Configuration for the corridor length and the start gap of a vehicle whose start is
        not recorded (default: the case study).

    Returns
    -------
    (vehicles, history)
        The vehicles (in order of first appearance) and the axle history of
        :func:`~vbi_twin.io.mcap_rerun.axle_history`.

    Raises
    ------
    ResimulateError
        No axle states, or no vehicle that moves.

    """
    from vbi_twin.io.mcap_rerun import axle_history
    if topic not in recording.topics or not recording.topics[topic].message_count:
        raise ResimulateError(f'{recording.path}: no {topic} messages (axle states) to take '
                              'the trucks from')
    base = base or VbiConfig()
    hist = axle_history(recording, topic)
    groups: Dict[str, List[str]] = {}
    for axle_id in hist['names']:
        groups.setdefault(_vehicle_of(axle_id), []).append(axle_id)
    gaps = {v.name: v.start_gap for v in base.vehicles}
    col = {n: i for i, n in enumerate(hist['names'])}
    out = []
    for name, ids in groups.items():
        ids = _axle_order(ids)
        rv = _fit_vehicle(name, ids, [col[i] for i in ids], hist, gaps.get(name),
                          base.corridor_length)
        if rv is not None:
            out.append(rv)
    if not out:
        raise ResimulateError(f'{recording.path}: no vehicle moves in the recorded {topic}')
    return out, hist


# --------------------------------------------------------------------------------------------
# Configurations
# --------------------------------------------------------------------------------------------

def config_from_text(text: str) -> VbiConfig:
    """
    Parse a params-file YAML text (as :func:`~vbi_twin.io.config.dump_yaml` writes).

    Raises
    ------
    ConfigError
        For a bad or incomplete configuration.

    """
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', delete=True) as f:
        f.write(text)
        f.flush()
        return load_config(f.name)


def stored_config(recording: Recording) -> Tuple[Optional[VbiConfig], str]:
    """
    Return the configuration stored in a recording and where it was found (None, '' if none).

    Looks at the rosbag2 metadata ``custom_data[CONFIG_KEY]`` and at an MCAP metadata record
    :data:`METADATA_NAME` (key ``config``).  An unparsable one is logged and ignored.
    """
    candidates = []
    meta = recording.rosbag2_metadata() or {}
    custom = meta.get('custom_data') or {}
    if isinstance(custom, dict) and custom.get(CONFIG_KEY):
        candidates.append((str(custom[CONFIG_KEY]), f'rosbag2 custom_data {CONFIG_KEY}'))
    record = recording.report.metadata.get(METADATA_NAME, {})
    if record.get('config'):
        candidates.append((record['config'], f'MCAP metadata record {METADATA_NAME}'))
    for text, where in candidates:
        try:
            return config_from_text(text), where
        except (VbiError, ValueError, yaml.YAMLError) as exc:
            _LOG.warning('%s: the configuration in the %s cannot be read (%s); ignored',
                         recording.path, where, exc)
    return None, ''


def with_override_strings(cfg: VbiConfig, overrides: Iterable[str]) -> VbiConfig:
    """
    Apply ``--set`` strings (``soil.modulus=1e6``, ``vehicles.0.speed=20``) to a config.

    Raises
    ------
    ConfigError
        For an unknown key or a bad value.

    """
    overrides = list(overrides)
    if not overrides:
        return cfg
    return from_dict(apply_overrides(to_dict(cfg), overrides))


def _fleet_names(cfg: VbiConfig) -> List[str]:
    """Names by which the fleet (and the axle ids) call the configuration's vehicles."""
    n = len(cfg.vehicles)
    return [v.name if v.name != 'truck' or n == 1 else f'truck{i}'
            for i, v in enumerate(cfg.vehicles)]


def vehicle_configs(recorded: Sequence[RecordedVehicle], base: VbiConfig
                    ) -> Tuple[Tuple[VehicleConfig, ...], List[Dict[str, Any]]]:
    """
    Vehicle configurations of the recorded vehicles with the base configuration's axles.

    Returns the vehicles and, per vehicle, ``{'name', 'parameters_from', 'notes'}``.
    """
    from vbi_twin.core.vehicles import vehicle_axles
    g = base.solver.gravity
    names = _fleet_names(base)
    by_name = {n: v for n, v in zip(names, base.vehicles)}
    by_name.update({v.name: v for v in base.vehicles if v.name not in by_name})
    used: set = set()
    out, info = [], []
    for rv in recorded:
        notes = list(rv.notes)
        n_ax = len(rv.axle_ids)
        cand = by_name.get(rv.name)
        source = f'configuration vehicle {rv.name!r}'
        if cand is not None and len(vehicle_axles(cand)) != n_ax:
            notes.append(f'{rv.name}: the configuration\'s vehicle {rv.name!r} has '
                         f'{len(vehicle_axles(cand))} axles, the recording {n_ax}')
            cand = None
        if cand is None:
            for nm, v in zip(names, base.vehicles):
                if id(v) not in used and len(vehicle_axles(v)) == n_ax:
                    cand = v
                    source = f'configuration vehicle {nm!r} (same number of axles)'
                    notes.append(f'{rv.name}: no vehicle of that name in the configuration; '
                                 f'sprung masses of {nm!r}')
                    break
        if cand is not None:
            used.add(id(cand))
            axles = vehicle_axles(cand)
            same = all(abs(a.offset - o) <= POSITION_TOL for a, o in zip(axles, rv.offsets))
            if same:
                preset, axles_out = cand.preset, cand.axles
            else:
                preset = 'moving_force' if cand.preset == 'moving_force' else 'custom'
                axles_out = tuple(AxleConfig(**{**a.__dict__, 'offset': o})
                                  for a, o in zip(axles, rv.offsets))
                notes.append(f'{rv.name}: recorded axle offsets '
                             f'{", ".join(f"{o:.4g}" for o in rv.offsets)} m (the '
                             'configuration\'s differ)')
            if rv.static_loads is not None:
                want = np.array([a.mass * g for a in axles])
                got = np.array(rv.static_loads)
                if np.max(np.abs(got - want) / np.maximum(np.abs(want), 1.0)) > 1e-6:
                    notes.append(f'{rv.name}: recorded static axle loads '
                                 f'{", ".join(f"{x:.6g}" for x in got)} N differ from the '
                                 f'configuration\'s {", ".join(f"{x:.6g}" for x in want)} N: '
                                 'its sprung-mass parameters are probably not those of the '
                                 'recording')
        else:
            if rv.static_loads is None:
                raise ResimulateError(f'{rv.name}: no vehicle with {n_ax} axles in the '
                                      'configuration and no recorded static loads; give '
                                      '--config with this vehicle')
            preset = 'moving_force'
            axles_out = tuple(AxleConfig(offset=o, body_mass=w / g, wheel_mass=0.0,
                                         interaction=False)
                              for o, w in zip(rv.offsets, rv.static_loads))
            source = 'moving forces of the recorded static axle loads'
            notes.append(f'{rv.name}: no vehicle with {n_ax} axles in the configuration; '
                         're-simulated as moving forces of its recorded static loads')
        gap = rv.start_gap(base.corridor_length)
        if gap < -POSITION_TOL:
            raise ResimulateError(f'{rv.name}: it starts {-gap:.3f} m inside the corridor '
                                  '(a vehicle starts on the road before it)')
        out.append(VehicleConfig(preset=preset, speed=rv.speed, entry_time=rv.entry_time,
                                 direction=rv.direction, start_gap=max(gap, 0.0),
                                 axles=axles_out, name=rv.name))
        info.append({'name': rv.name, 'parameters_from': source, 'notes': notes})
    return tuple(out), info


# --------------------------------------------------------------------------------------------
# Recorded 1+IM
# --------------------------------------------------------------------------------------------

def recorded_crossings(recording: Recording) -> List[Dict[str, float]]:
    """Per-crossing 1+IM values the monitor published (``impact_crossing`` topics)."""
    from vbi_twin.io.mcap_rerun import decoder_for, topic_role
    out = []
    for topic, info in recording.topics.items():
        role = topic_role(topic)
        if role is None or role[0] != 'impact_crossing' or info.type != 'std_msgs/msg/Float64':
            continue
        dec = decoder_for(recording, topic)
        t0 = recording.report.t_first_ns or 0
        for m in recording.messages([topic]):
            try:
                value = float(dec(m.data).data)
            except Exception:  # noqa: BLE001 - one undecodable message is skipped
                continue
            out.append({'topic': topic, 'log_time_s': (m.log_time_ns - t0) / 1e9,
                        'impact_factor': value})
    return out


def recorded_midspan_impact(recording: Recording, model: Any,
                            recorded: Sequence[RecordedVehicle], hist: Dict[str, Any]
                            ) -> Optional[Dict[str, Any]]:
    """
    1+IM of the recorded deck midspan over the quasi-static response of ``model``'s deck.

    The static response is that of ``model`` (its deck and static axle loads) under the
    recorded axle positions, at the steps where the midspan and every axle are recorded.
    Returns None without a recorded deck midspan.
    """
    from vbi_twin.core.impact import impact_factor
    from vbi_twin.core.responses import quasi_static
    from vbi_twin.io.mcap_rerun import decoder_for
    info = recording.topics.get(MIDSPAN_TOPIC)
    if info is None or info.type != 'sensor_msgs/msg/JointState' or not info.message_count:
        return None
    dt = model.dt
    dec = decoder_for(recording, MIDSPAN_TOPIC)
    w: Dict[int, Tuple[float, float]] = {}
    for m in recording.messages([MIDSPAN_TOPIC]):
        try:
            msg = dec(m.data)
            names = list(msg.name)
            if 'deck' not in names:
                continue
            i = names.index('deck')
            s = msg.header.stamp
            k = int(round((s.sec + 1e-9 * s.nanosec) / dt))
            mom = float(msg.effort[i]) if len(msg.effort) == len(names) else float('nan')
            w[k] = (float(msg.position[i]), mom)
        except Exception:  # noqa: BLE001 - one undecodable message is skipped
            continue
    if not w:
        return None
    cols = [c for rv in recorded for c in rv.columns]
    xs: Dict[int, np.ndarray] = {}
    for t, row in zip(hist['t'], hist['x']):
        if not np.isfinite(t):
            continue
        k = int(round(t / dt))
        cur = xs.setdefault(k, np.full(len(cols), np.nan))
        vals = row[cols]
        ok = np.isfinite(vals)
        cur[ok] = vals[ok]
    steps = sorted(k for k in w if k in xs and np.all(np.isfinite(xs[k])))
    if not steps:
        return None
    x = np.array([xs[k] for k in steps])
    ws, ms = quasi_static(model, x)
    dyn = np.array([w[k][0] for k in steps])
    mom = np.array([w[k][1] for k in steps])
    out = {'impact_factor': impact_factor(dyn, ws),
           'impact_factor_moment': (impact_factor(mom, ms) if np.all(np.isfinite(mom))
                                    else None),
           'steps': len(steps), 'midspan_messages': len(w)}
    return out


# --------------------------------------------------------------------------------------------
# The what-if run
# --------------------------------------------------------------------------------------------

@dataclass
class ResimulationReport:
    """Outcome of :func:`resimulate` (JSON-able with :meth:`to_dict`)."""

    file: str
    complete: bool
    problem: Optional[str]
    config_source: str
    config_stored: bool
    overrides: List[str]
    vehicles: List[Dict[str, Any]]
    notes: List[str]
    recorded: Dict[str, Any]
    before: Dict[str, Any]
    after: Dict[str, Any]
    base_config: VbiConfig
    changed_config: VbiConfig
    record: Optional[Dict[str, Any]] = None
    wall_s: float = 0.0

    def to_dict(self) -> Dict[str, Any]:
        """Return a JSON-able mapping (configurations as params mappings)."""
        out = {k: v for k, v in self.__dict__.items()
               if k not in ('base_config', 'changed_config')}
        out['change'] = {k: self.after[k] - self.before[k]
                         for k in ('impact_factor', 'impact_factor_moment')}
        out['base_config'] = to_dict(self.base_config)
        out['changed_config'] = to_dict(self.changed_config)
        return out

    def describe(self) -> str:
        """Lines for users."""
        state = ('complete' if self.complete
                 else f'NOT complete ({self.problem}); used what is readable')
        lines = [f'{self.file}: {state}']
        lines.append(f'base configuration: {self.config_source}')
        for v in self.vehicles:
            lines.append(f'  {v["name"]}: {len(v["axle_ids"])} axles, {v["speed"]:.4f} m/s '
                         f'({v["speed"] * 3.6:.2f} km/h), direction {v["direction"]:+d}, '
                         f'entry {v["entry_time"]:.3f} s, start gap {v["start_gap"]:.3f} m; '
                         f'sprung masses: {v["parameters_from"]}')
        for n in self.notes:
            lines.append(f'  note: {n}')
        label = ', '.join(self.overrides) if self.overrides else '(no overrides)'
        rows = []
        for c in self.recorded.get('crossings', []):
            rows.append((f'recorded crossing ({c["topic"]})', c['impact_factor'], None))
        mid = self.recorded.get('midspan')
        if mid:
            rows.append(('recorded deck midspan / base static', mid['impact_factor'],
                         mid['impact_factor_moment']))
        rows.append(('before: base model', self.before['impact_factor'],
                     self.before['impact_factor_moment']))
        rows.append((f'after: {label}', self.after['impact_factor'],
                     self.after['impact_factor_moment']))
        w = max(len(r[0]) for r in rows)
        lines.append(f'  {"":{w}}  1+IM deflection  1+IM moment')

        def fmt(v: Optional[float]) -> str:
            return '-' if v is None or not math.isfinite(v) else f'{v:.6f}'
        for name, a, b in rows:
            lines.append(f'  {name:{w}}  {fmt(a):>15}  {fmt(b):>11}')
        d = self.after['impact_factor'] - self.before['impact_factor']
        dm = self.after['impact_factor_moment'] - self.before['impact_factor_moment']
        lines.append(f'  change of 1+IM: {d:+.6f} (deflection), {dm:+.6f} (moment)')
        if self.record:
            lines.append(f'wrote the resimulated session to {self.record["path"]} '
                         f'({self.record["messages"]} messages)')
        return '\n'.join(lines)


def _summary(res: Any) -> Dict[str, Any]:
    s = dict(res.summary())
    s['duration_s'] = float(res.t[-1])
    return s


def resimulate(path: Union[str, Path], *, config: Optional[VbiConfig] = None,
               config_label: str = '', overrides: Sequence[str] = (),
               record: Optional[Union[str, Path]] = None,
               recording: Optional[Recording] = None) -> ResimulationReport:
    """
    Re-simulate the recorded trucks on the base bridge and on the changed bridge.

    Parameters
    ----------
    path : path
        The ``.mcap`` recording.
    config : VbiConfig, optional
        Base configuration (``--config``); default the recording's stored one, else the
        built-in case study.
    config_label : str
        How to name ``config`` in the report (e.g. the file names).
    overrides : sequence of str
        ``KEY=VALUE`` changes of the bridge (or anything else) for the "after" run.
    record : path, optional
        Write the "after" session there (:func:`write_twin_session`).
    recording : Recording, optional
        The file already opened.

    Raises
    ------
    NotMcapError
        Not an MCAP file.
    ResimulateError
        No usable truck input.
    ConfigError
        Bad overrides.
    OutputPathError
        ``record`` cannot be written or is the input file.

    """
    from vbi_twin.core.model import build_model
    from vbi_twin.core.simulate import simulate
    t_wall = time.perf_counter()
    if record is not None:
        check_output(record, [path])
    rec = recording if recording is not None else Recording(path)
    stored, where = stored_config(rec)
    if config is not None:
        base, source = config, config_label or '--config'
        if stored is not None:
            source += f' (the recording also stores one, in the {where}: not used)'
    elif stored is not None:
        base, source = stored, f'stored in the recording ({where})'
    else:
        base = VbiConfig()
        source = ('the built-in case study (the recording does not store its configuration; '
                  'give --config for the vehicle parameters and the bridge of the recording)')
    recorded, hist = recorded_vehicles(rec, AXLES_TOPIC, base)
    vehicles, info = vehicle_configs(recorded, base)
    cfg_before = VbiConfig(deck=base.deck, slab=base.slab, soil=base.soil, vehicles=vehicles,
                           profile=base.profile, solver=base.solver)
    cfg_after = with_override_strings(cfg_before, overrides)
    model_b = build_model(cfg_before)
    res_b = simulate(cfg_before, model_b)
    model_a = build_model(cfg_after)
    res_a = simulate(cfg_after, model_a)
    vdicts, notes = [], []
    for rv, inf, vc in zip(recorded, info, vehicles):
        d = rv.to_dict()
        d['start_gap'] = vc.start_gap
        d['parameters_from'] = inf['parameters_from']
        d['preset'] = vc.preset
        vdicts.append(d)
        notes.extend(inf['notes'])
    for n in notes:
        _LOG.warning('%s', n)
    recorded_out: Dict[str, Any] = {
        'crossings': recorded_crossings(rec),
        'midspan': recorded_midspan_impact(rec, model_b, recorded, hist),
        'duration_s': float(np.nanmax(hist['t']) - np.nanmin(hist['t'])),
    }
    report = ResimulationReport(
        str(rec.path), rec.complete, rec.report.problem, source, stored is not None,
        list(overrides), vdicts, notes, recorded_out, _summary(res_b), _summary(res_a),
        cfg_before, cfg_after)
    if record is not None:
        custom = {CONFIG_KEY: dump_yaml(cfg_after), 'vbi_twin.resimulated_from': rec.path.name,
                  'vbi_twin.overrides': ' '.join(overrides)}
        t0 = rec.report.t_first_ns if rec.report.t_first_ns is not None else time.time_ns()
        ids = [i for rv in recorded for i in rv.axle_ids]
        counts = write_twin_session(record, model_a, res_a, source=rec, log_start_ns=t0,
                                    axle_ids=ids if len(ids) == model_a.fleet.n_axles else None,
                                    custom_data=custom)
        report.record = {'path': str(record), 'messages': int(sum(counts.values())),
                         'topics': counts}
    report.wall_s = time.perf_counter() - t_wall
    return report


# --------------------------------------------------------------------------------------------
# A session in the nodes' topics and layouts, from an in-process run
# --------------------------------------------------------------------------------------------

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
