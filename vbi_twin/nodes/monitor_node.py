"""
Monitor node: the running and per-crossing impact factor 1+IM, lift-off and faults.

It reads, in blocks of consecutive steps from the bridge (``/vbi/steps``,
:mod:`vbi_twin.nodes.step_block`), the deck midspan response with the axle positions and
contact forces that produced it, and evaluates the quasi-static midspan deflection and moment
of the same deck model under the static axle loads at the same positions (influence vectors of
:func:`vbi_twin.core.responses.influence_vectors`).  It does not read the per-step topics
(``/vbi/midspan``, ``/vbi/axles``); recording is the recorder node's
(:mod:`vbi_twin.nodes.recorder_node`).

- Running 1+IM = max |dynamic| / max |quasi-static| since the start of the current crossing,
  on ``/vbi/impact_factor`` every ``publish_period`` (sim s).
- A crossing lasts from the first step with an axle on the deck until no axle has been on it
  for ``solver.free_vibration`` seconds; its 1+IM goes to ``/vbi/impact_factor/crossing``.
- ``/diagnostics``: WARN when a crossing's 1+IM exceeds ``impact_limit`` (default 1.33, the
  AASHTO allowance), on wheel lift-off (negative contact force), when a crossing is incomplete
  (a truck was dropped by the bridge, or steps are missing), and with the rejection counters
  and dropped trucks reported by the bridge.
- A ``/vbi/steps`` block that starts later than the next step expected is taken: the steps in
  between are a gap (``gap_steps``).  A crossing open at a gap or at a truck's drop keeps the
  steps before it (:mod:`vbi_twin.nodes.crossing_state`): incomplete, never an exceedance.
  A run with a problem (:meth:`MonitorNode.problems`) has ``complete: false`` in its result.

At the end of the run (the bridge reports 'finished') the monitor writes ``result_file``: the
same keys as ``vbi-twin crossing --json`` for the whole run, plus the crossings and the faults.

Each finished crossing also goes to ``/vbi/crossings`` (one JSON object) and, with
``crossings_csv``, to a CSV summary (a row per crossing, written as it ends).  With ``traffic``
the vehicles are slots of a traffic stream: the static loads of the slot axles come with the
announced kinematics (``/vbi/axles/next``, ``effort``), step by step, and the name of the
vehicle in each slot from the truck nodes' ``/vbi/traffic/vehicles`` announcements.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String

import json

from vbi_twin.core import kernels
from vbi_twin.core.model import build_model
from vbi_twin.core.responses import influence_vectors
from vbi_twin.core.slots import PARK
from vbi_twin.nodes import messages as m
from vbi_twin.nodes import monitor_report as mr
from vbi_twin.nodes import step_block as sb
from vbi_twin.nodes.crossing_state import BlockSequence, Extremes, GAP, gap_reason, LATE
from vbi_twin.nodes.params import flag, number, Setting, text
from vbi_twin.nodes.runtime import duration, run, TwinNode

HARDWARE_ID = 'vbi_twin/monitor'
#: Positions (m) below which a slot axle counts as parked (:data:`vbi_twin.core.slots.PARK`).
PARK_BELOW = 0.5 * PARK
#: Queued messages that trigger a drain (besides the 10 ms timer).
QUEUE = 256


class MonitorNode(TwinNode):
    """Impact factor, lift-off and fault monitor of the twin."""

    SETTINGS = (
        Setting('impact_limit', 1.33, 'crossing 1+IM above which /diagnostics warns',
                number(0.0, lo_open=True)),
        Setting('publish_period', 0.01, 'sim s between running 1+IM messages', number(0.0)),
        Setting('diagnostics_period', 1.0, 'wall s between /diagnostics messages',
                number(0.0, lo_open=True)),
        Setting('history_dir', '', 'directory for midspans.csv and histories.npz of the run '
                '(empty: none)', text),
        Setting('finish_grace', 30.0, "wall s without progress, once the bridge has reported "
                "'finished', after which the missing steps are given up", number(0.0)),
        Setting('exit_when_done', True, 'exit once the run is finished', flag),
        Setting('crossings_csv', '', 'CSV file to append a row to at the end of every crossing '
                '(empty: none)', text),
        Setting('traffic', False, 'the vehicles are the slots of a traffic stream (loads and '
                'names from /vbi/traffic/vehicles)', flag),
    )

    def __init__(self) -> None:
        super().__init__('vbi_monitor')
        s = self.settings
        model = build_model(self.cfg)
        self.model = model
        self.warm_up(model)
        self.dt = model.dt
        fleet = model.fleet
        self.index = m.AxleIndex(fleet)
        self.names = list(fleet.names)
        self.ids = self.index.ids
        self.vehicle_of = self.index.vehicle_of
        self.axles_of = [np.flatnonzero(fleet.vehicle == v) for v in range(len(self.names))]
        self.index_of = {name: v for v, name in enumerate(self.names)}
        self.loads = np.ascontiguousarray(fleet.static_loads, dtype=float)
        self.traffic = bool(s['traffic'])
        # traffic: the static loads from step -> loads (where they change), the last step
        # announced, and per slot the vehicles in it: [(first step, name)]
        self.load_changes: Dict[int, np.ndarray] = {}
        self.plan_k = -1
        self._plan_last: Optional[np.ndarray] = None
        self.slot_history: List[List[tuple]] = [[] for _ in self.names]
        if self.traffic:
            self.loads[:] = 0.0
        self.gw, self.gm = influence_vectors(model)
        asm = model.structure.asm
        self._geo, self._edofs = asm.geo, asm.edofs
        self._patch = float(model.profile.prof[4])
        self.deck = model.structure.span('deck')
        self.fv = self.cfg.solver.free_vibration
        self.limit = s['impact_limit']
        self._publish_every = max(1, int(round(s['publish_period'] / self.dt)))

        self.mid: Dict[int, tuple] = {}
        # /vbi/steps blocks are queued by the callback and handled by the drain
        self.q_steps: List[Float64MultiArray] = []
        self.blocks = BlockSequence(model.n_steps)    # the next step expected, the gaps
        # step -> [x, f (all axles, NaN: not in the model), number of vehicles in the model]
        self.ax: Dict[int, list] = {}
        self.next_k = 0
        self.dropped: Dict[int, int] = {}
        self.run_x = Extremes(0)
        self.f_min = np.inf
        self.f_max = -np.inf
        self.slab_min = [np.inf, np.inf]
        self.lift_off: List[dict] = []
        self.crossing: Optional[Extremes] = None
        self.crossings: List[dict] = []
        # faults by the first step they touch (a truck dropped), the reasons that make the next
        # crossing incomplete, and the first step after the last gap
        self.faults: Dict[int, List[str]] = {}
        self._pending: List[str] = []
        self._resume_k = -1
        self.gap_steps = 0
        self.rejected = {r: 0 for r in m.REJECT_REASONS}
        self.bridge_values: Dict[str, str] = {}
        self.bridge_final: Optional[int] = None
        self.bridge_failed = ''
        self.t_bridge_final = 0.0
        self.t_progress = 0.0
        self._k_seen = 0
        self.finished = False
        self.history: Optional[Dict[str, list]] = {} if s['history_dir'] else None
        if self.history is not None:
            for key in ('t', 'deck_mid', 'deck_mid_static', 'deck_moment', 'deck_moment_static',
                        'slab1_mid', 'slab2_mid', 'x', 'contact_force'):
                self.history[key] = []

        self.pub_if = self.create_publisher(Float64, m.IMPACT, m.SLOW_QOS)
        self.pub_if_crossing = self.create_publisher(Float64, m.IMPACT_CROSSING, m.SLOW_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, m.DIAGNOSTICS, m.DIAG_QOS)
        self.pub_crossings = self.create_publisher(String, m.CROSSINGS, m.SLOW_QOS)
        self.crossings_csv = None
        if s['crossings_csv']:
            from vbi_twin.io.traffic import CrossingCsv
            self.crossings_csv = CrossingCsv(s['crossings_csv'], mr.CROSSING_CSV_COLUMNS)
        if self.traffic:
            self.create_subscription(String, m.TRAFFIC_VEHICLES, self._on_admission,
                                     m.STEP_QOS)
            self.create_subscription(JointState, m.TRAFFIC_LOADS, self._on_plan, m.STEP_QOS,
                                     raw=True)
        self.reader = m.JointStateReader()
        self.create_subscription(Float64MultiArray, m.STEPS, self._on_steps, m.STEP_QOS)
        self.create_subscription(DiagnosticArray, m.DIAGNOSTICS, self._on_diagnostics,
                                 m.DIAG_QOS)
        self.create_timer(0.1, self._poll)
        self.create_timer(0.01, self._drain)
        self.create_timer(s['diagnostics_period'], self._periodic_diagnostics)
        self.get_logger().info(f'monitoring {len(self.names)} trucks, 1+IM limit {self.limit:g}')

    # --- incoming ------------------------------------------------------------------------------
    def _reject(self, err: m.Rejected, topic: str) -> None:
        self.rejected[err.reason] += 1
        n = sum(self.rejected.values())
        if n <= 20 or n % 1000 == 0:
            self.get_logger().warning(f'rejected a message on {topic}: {err} ({n} so far)')

    def _on_steps(self, msg: Float64MultiArray) -> None:
        self.q_steps.append(msg)
        if len(self.q_steps) >= QUEUE:
            self._drain()

    def _drain(self) -> None:
        """Take the queued step blocks and process the steps now complete."""
        if not self.q_steps:
            return
        queued, self.q_steps = self.q_steps, []
        for msg in queued:
            self._take_block(msg)
        self._process()

    def _take_block(self, msg: Float64MultiArray) -> None:
        """Enter the steps of one ``/vbi/steps`` block (the next ones expected, or rejected)."""
        n = len(self.ids)
        try:
            rows = sb.decode_block(msg, n)
            k0 = int(rows[0, 0])
            verdict, expected = self.blocks.take(k0, len(rows))
            if verdict == LATE:
                raise m.Rejected(m.OUT_OF_ORDER, f'steps {k0}..{k0 + len(rows) - 1}, expected '
                                                 f'{expected} or later, up to {self.blocks.last}')
        except m.Rejected as err:
            self._reject(err, m.STEPS)
            return
        if verdict == GAP:
            self.get_logger().warning(f'{m.STEPS}: {gap_reason(expected, k0)}, taking the '
                                      'steps after them')
        deck, slab1, slab2 = (sb.midspan_column(name) for name in sb.STRUCTURES)
        w, mom = rows[:, deck], rows[:, deck + 2]
        s1 = np.nan_to_num(rows[:, slab1], nan=0.0)   # 0: no such slab (as simulate())
        s2 = np.nan_to_num(rows[:, slab2], nan=0.0)
        xs, fs = rows[:, sb.X0:sb.X0 + n], rows[:, sb.X0 + n:]
        present = ~np.isnan(xs)
        for r, k in enumerate(range(k0, k0 + len(rows))):
            x = xs[r].copy()
            f = fs[r].copy()
            count = len(self.names)
            if not present[r].all():     # a truck no longer in the model: dropped
                for v in sorted(set(self.vehicle_of[~present[r]].tolist())):
                    count -= 1
                    if v not in self.dropped:
                        self._on_drop(v, k - 1)
            if self.traffic:             # a parked slot axle carries nothing
                f[x <= PARK_BELOW] = np.nan
            self.mid[k] = (float(w[r]), float(mom[r]), float(s1[r]), float(s2[r]))
            self.ax[k] = [x, f, count]

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self._drain()
        for st in msg.status:
            if st.hardware_id != m.BRIDGE_ID:
                continue
            values = m.status_values(st)
            self.bridge_values = values
            for key, value in values.items():
                if key.startswith('dropped/'):
                    name = key.split('/', 1)[1]
                    v = self.index_of.get(name)
                    if v is not None and v not in self.dropped:
                        self._on_drop(v, int(value))
            state = values.get('state')
            if state in ('finished', 'failed') and self.bridge_final is None:
                self.bridge_final = int(values.get('step', '0'))
                self.bridge_failed = st.message if state == 'failed' else ''
                self.t_bridge_final = time.monotonic()
        self._process()

    def _on_admission(self, msg: String) -> None:
        """Remember the name of a vehicle that takes a slot, from its step on (traffic)."""
        try:
            a = json.loads(msg.data)
            k, slot, name = int(a['step']), int(a['slot']), str(a['vehicle'])
            if not 0 <= slot < len(self.names):
                raise ValueError(f'slot {slot}')
        except (ValueError, KeyError, TypeError) as exc:
            self._reject(m.Rejected(m.MALFORMED, f'vehicle announcement: {exc}'),
                         m.TRAFFIC_VEHICLES)
            return
        hist = self.slot_history[slot]
        hist.append((k, name))
        hist.sort()
        del hist[:-64]                   # the recent occupants are enough to name crossings

    def _on_plan(self, raw: bytes) -> None:
        """
        Take the static axle loads of the slots (traffic), announced when they change.

        A message for step ``k`` gives the loads from ``k`` on, and says that they have not
        changed since the previous message: the steps up to ``k`` can be processed.
        """
        try:
            msg = self.reader.decode(raw)
            m.check_joint_state(msg, ('position', 'velocity', 'effort'))
            k = m.stamp_step(msg, self.dt)
            g = self.index.group(msg.name)
            if k <= self.plan_k:
                raise m.Rejected(m.OUT_OF_ORDER, f'loads for step {k}, after step '
                                                 f'{self.plan_k}')
        except m.Rejected as err:
            self._reject(err, m.TRAFFIC_LOADS)
            return
        loads = np.zeros(len(self.ids)) if self._plan_last is None else self._plan_last.copy()
        loads[g.axles] = msg.effort
        if self._plan_last is None or not np.array_equal(loads, self._plan_last):
            self.load_changes[k] = loads
            self._plan_last = loads
        if self.plan_k < 0:
            self.plan_k = k - 1          # steps before the first announcement carry no load
            self.load_changes.setdefault(0, loads)
        self.plan_k = k

    def _vehicle_name(self, v: int, k: int) -> str:
        """Name of the vehicle of axle group (slot) ``v`` at step ``k``."""
        if not self.traffic:
            return self.names[v]
        name = ''
        for since, who in self.slot_history[v]:
            if since <= k:
                name = who
        return name or f'{self.names[v]}@{k * self.dt:.3f}s'

    def _on_drop(self, v: int, last: int) -> None:
        self.dropped[v] = last
        self.get_logger().warning(f'the bridge dropped truck {self.names[v]!r} after step '
                                  f'{last}: the crossing is incomplete')
        # the crossing open at step last + 1 (the first without the truck) keeps what came before
        k = max(last + 1, self.next_k)
        self.faults.setdefault(k, []).append(f'truck {self.names[v]} dropped after step {last}')
        self._publish_diagnostics()

    def _fault(self, k: int, reasons: List[str]) -> None:
        """Take a fault at step ``k``: the open crossing stops there, or the next one is marked."""
        if self.crossing is not None:
            for reason in reasons:
                self.crossing.freeze(k, reason)
        else:
            self._pending += reasons

    def _skip_gap(self, k: int, after: int) -> None:
        """Pass the missing steps ``k .. after - 1`` (counted; the open crossing stops)."""
        self.gap_steps += after - k
        if self.crossing is not None:    # (one that starts with step `after` is marked)
            self.crossing.freeze(k, gap_reason(k, after))
        for j in [j for j in self.faults if j < after]:      # drops inside the gap
            self.faults.setdefault(after, []).extend(self.faults.pop(j))
        for j in sorted(j for j in self.load_changes if j < after):
            self.loads = self.load_changes.pop(j)
        self._resume_k = after
        self.next_k = after

    def _new_crossing(self, k: int) -> Extremes:
        c = self.crossing = Extremes(k)
        for reason in self._pending:
            c.mark(reason)
        self._pending = []
        if k == self._resume_k:
            c.mark('started in missing steps')
        return c

    # --- processing ----------------------------------------------------------------------------
    def _process(self, force: bool = False) -> None:
        nv = len(self.names)
        block: List[int] = []
        while True:
            k = self.next_k
            if k not in self.mid:
                after = self.blocks.gaps.get(k)
                if after is None or (self.traffic and after - 1 > self.plan_k and not force):
                    break
                after = self.blocks.passable(k, final=force or self.bridge_final is not None)
                if after is None:
                    break                # (until a further block confirms the gap)
                if block:
                    self._block(block)
                    block = []
                self._skip_gap(k, after)
                continue
            if self.traffic:
                if k > self.plan_k and not force:
                    break                    # the loads of step k are not announced yet
                if k in self.load_changes:
                    if block:
                        self._block(block)
                        block = []
                    self.loads = self.load_changes.pop(k)
            if k in self.faults:
                if block:
                    self._block(block)
                    block = []
                self._fault(k, self.faults.pop(k))
            if self.ax[k][2] == nv and not self._frozen():
                block.append(k)          # every truck in the model: the common case
                self.next_k = k + 1
                continue
            if block:
                self._block(block)
                block = []
            self._step(k)
            self.next_k = k + 1
        if block:
            self._block(block)
        if self.next_k != self._k_seen:
            self._k_seen = self.next_k
            self.t_progress = time.monotonic()
        if self.bridge_final is not None and self.next_k > self.bridge_final:
            self._finalize()

    def _frozen(self) -> bool:
        """Whether the open crossing takes no more steps (they do not count for the run)."""
        return self.crossing is not None and self.crossing.frozen

    def _block(self, ks: List[int]) -> None:
        """Process consecutive steps with every truck's state, vectorised (as :meth:`_step`)."""
        mids = np.array([self.mid.pop(k) for k in ks])
        ents = [self.ax.pop(k) for k in ks]
        w, mom, s1, s2 = mids.T
        xs = np.ascontiguousarray(np.stack([e[0] for e in ents]))
        fs = np.stack([e[1] for e in ents])
        kk = np.array(ks, dtype=np.int64)
        t = kk * self.dt
        ws = kernels.influence_series(self._geo, self._edofs, self._patch, self.gw, xs,
                                      self.loads)
        ms = kernels.influence_series(self._geo, self._edofs, self._patch, self.gm, xs,
                                      self.loads)
        d0, d1 = self.deck
        inside = (xs >= d0) & (xs <= d1)
        on = inside.any(axis=1)
        self.run_x.add_block(kk, t, w, ws, mom, ms)
        self.slab_min[0] = min(self.slab_min[0], float(s1.min()))
        self.slab_min[1] = min(self.slab_min[1], float(s2.min()))
        later = kk >= 1
        if later.any():
            fk = fs[later]
            row_min = np.fmin.reduce(fk, axis=1)   # NaN: a parked slot axle
            self.f_min = min(self.f_min, float(np.fmin.reduce(row_min)))
            self.f_max = max(self.f_max, float(np.fmax.reduce(fk, axis=None)))
            for r in np.flatnonzero(row_min < 0.0):
                row = np.flatnonzero(later)[r]
                self._lift_off(int(kk[row]), xs[row], fs[row], None)
        self._crossing_block(kk, t, on, inside, w, ws, mom, ms, fs)
        if self.history is not None:
            h = self.history
            for key, value in (('t', t), ('deck_mid', w), ('deck_mid_static', ws),
                               ('deck_moment', mom), ('deck_moment_static', ms),
                               ('slab1_mid', s1), ('slab2_mid', s2), ('x', xs),
                               ('contact_force', fs)):
                h[key].append(value)

    def _crossing_block(self, kk: np.ndarray, t: np.ndarray, on: np.ndarray,
                        inside: np.ndarray, w: np.ndarray, ws: np.ndarray, mom: np.ndarray,
                        ms: np.ndarray, fs: np.ndarray) -> None:
        """:meth:`_crossing` over consecutive steps: the same crossings and running values."""
        i, n = 0, len(kk)
        while i < n:
            c = self.crossing
            if c is None:
                nz = np.flatnonzero(on[i:])
                if not len(nz):
                    return
                i += int(nz[0])
                c = self._new_crossing(int(kk[i]))
            seg_k = kk[i:]
            last_on = np.maximum.accumulate(np.where(on[i:], seg_k, c.last_on))
            ends = np.flatnonzero(~on[i:] & ((seg_k - last_on) * self.dt
                                             >= self.fv - 0.5 * self.dt))
            stop = i + int(ends[0]) + 1 if len(ends) else n
            sl = slice(i, stop)
            c.last_on = int(last_on[stop - 1 - i])
            on_axles = np.flatnonzero(inside[sl].any(axis=0))
            for v in set(self.vehicle_of[on_axles].tolist()):
                rows = np.flatnonzero(inside[sl][:, self.axles_of[v]].any(axis=1))
                c.vehicles.add((v, int(kk[i + rows[0]])))
                c.vehicles.add((v, int(kk[i + rows[-1]])))
            pub = np.flatnonzero(kk[sl] % self._publish_every == 0)
            if len(pub):
                dyn = np.maximum(c.dyn_abs, np.maximum.accumulate(np.abs(w[sl])))
                sta = np.maximum(c.sta_abs, np.maximum.accumulate(np.abs(ws[sl])))
                for r in pub:
                    value = dyn[r] / sta[r] if sta[r] > 0.0 else float('nan')
                    self._publish(self.pub_if, m.IMPACT, float(value), float(t[i + r]))
            c.add_block(kk[sl], t[sl], w[sl], ws[sl], mom[sl], ms[sl])
            later = kk[sl] >= 1
            if later.any():
                c.add_force(float(np.fmin.reduce(fs[sl][later], axis=None)))
            if len(ends):
                self._end_crossing(truncated=False)
            i = stop

    def _step(self, k: int) -> None:
        w, mom, s1, s2 = self.mid.pop(k)
        entry = self.ax.pop(k)
        t = k * self.dt
        idx = None
        if entry[2] == len(self.names):
            xs, fs = entry[0], entry[1]
        else:
            idx = np.flatnonzero(~np.isnan(entry[0]))
            xs, fs = entry[0][idx], entry[1][idx]
        if len(xs):
            loads = self.loads if idx is None else np.ascontiguousarray(self.loads[idx])
            row = xs.reshape(1, -1)
            ws = float(kernels.influence_series(self._geo, self._edofs, self._patch, self.gw,
                                                row, loads)[0])
            ms = float(kernels.influence_series(self._geo, self._edofs, self._patch, self.gm,
                                                row, loads)[0])
            d0, d1 = self.deck
            inside = (xs >= d0) & (xs <= d1)
            on_deck = bool(inside.any())
        else:
            ws = ms = 0.0
            inside = np.zeros(0, dtype=bool)
            on_deck = False
        applied = not self._frozen()     # (after a fault in the open crossing: not applied)
        if applied:
            self.run_x.add(k, t, w, ws, mom, ms)
            self.slab_min[0] = min(self.slab_min[0], s1)
            self.slab_min[1] = min(self.slab_min[1], s2)
        if applied and k >= 1 and len(fs):
            fmin, fmax = float(np.fmin.reduce(fs)), float(np.fmax.reduce(fs))
            self.f_min = min(self.f_min, fmin)
            self.f_max = max(self.f_max, fmax)
            if fmin < 0.0:
                self._lift_off(k, xs, fs, idx)
        self._crossing(k, t, on_deck, w, ws, mom, ms, inside, idx, fs)
        if self.history is not None:
            h = self.history
            for key, value in (('t', t), ('deck_mid', w), ('deck_mid_static', ws),
                               ('deck_moment', mom), ('deck_moment_static', ms),
                               ('slab1_mid', s1), ('slab2_mid', s2)):
                h[key].append(np.array([value]))
            full_x = np.full((1, len(self.ids)), np.nan)
            full_f = np.full((1, len(self.ids)), np.nan)
            if len(xs):
                where = np.arange(len(self.ids)) if idx is None else idx
                full_x[0, where] = xs
                full_f[0, where] = fs
            h['x'].append(full_x)
            h['contact_force'].append(full_f)

    def _lift_off(self, k: int, xs: np.ndarray, fs: np.ndarray, idx: Optional[np.ndarray]) -> None:
        j = int(np.nanargmin(fs))
        axle = self.ids[j if idx is None else int(idx[j])]
        first = not self.lift_off
        if len(self.lift_off) < 100:
            self.lift_off.append({'t_s': k * self.dt, 'axle': axle, 'x_m': float(xs[j]),
                                  'contact_force_N': float(fs[j])})
        if first:
            self.get_logger().warning(f'wheel lift-off: axle {axle} at t = {k * self.dt:.4f} s,'
                                      f' x = {xs[j]:.3f} m, contact force {fs[j]:.1f} N')
            self._publish_diagnostics()

    def _crossing(self, k: int, t: float, on_deck: bool, w: float, ws: float, mom: float,
                  ms: float, inside: np.ndarray, idx: Optional[np.ndarray],
                  fs: np.ndarray) -> None:
        c = self.crossing
        if on_deck:
            if c is None:
                c = self._new_crossing(k)
            c.last_on = k
            owners = self.vehicle_of[inside] if idx is None else self.vehicle_of[idx[inside]]
            for v in set(owners.tolist()):
                c.vehicles.add((v, k))
        if c is None:
            return
        c.add(k, t, w, ws, mom, ms)
        if k >= 1 and len(fs):
            c.add_force(float(np.fmin.reduce(fs)))
        if k % self._publish_every == 0:
            self._publish(self.pub_if, m.IMPACT, c.impact_factor, t)
        if not on_deck and (k - c.last_on) * self.dt >= self.fv - 0.5 * self.dt:
            self._end_crossing(truncated=False)

    def _end_crossing(self, truncated: bool) -> None:
        c = self.crossing
        self.crossing = None
        if c is None:
            return
        if truncated:
            c.mark('the run ended during the crossing')
        entry = mr.crossing_entry(c, len(self.crossings), self.dt, self.limit,
                                  (self._vehicle_name(v, k) for v, k in c.vehicles))
        self.crossings.append(entry)
        self._publish(self.pub_if_crossing, m.IMPACT_CROSSING, entry['impact_factor'],
                      c.end * self.dt)
        text_msg = String(data=json.dumps(entry))
        self._send(self.pub_crossings, text_msg)
        if self.crossings_csv is not None:
            self.crossings_csv.write(mr.csv_row(entry, self.limit))
        text = mr.crossing_text(entry, self.limit)
        # rclpy fixes the severity of each call site: one site per severity
        if entry['exceeds_limit'] or not entry['complete']:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)
        self._publish_diagnostics()

    def _send(self, pub: Any, msg: Any) -> None:
        if self.context.ok():            # (once stopped, what is still processed is only kept)
            pub.publish(msg)

    def _publish(self, pub, topic: str, value: float, t: float) -> None:
        self._send(pub, Float64(data=float(value)))

    # --- end of run ----------------------------------------------------------------------------
    def _poll(self) -> None:
        if self.finished or self.bridge_final is None:
            return
        if time.monotonic() - max(self.t_bridge_final, self.t_progress) \
                > self.settings['finish_grace']:
            self.get_logger().warning('steps missing at the end of the run: finishing without '
                                      'them')
            self._drain()
            self._process(force=True)
            self._finalize()

    def _finalize(self) -> None:
        if self.finished:
            return
        self.finished = True
        if self.bridge_final is not None and self.next_k <= self.bridge_final:
            self.gap_steps += self.bridge_final + 1 - self.next_k   # never received
            self._fault(self.next_k, [gap_reason(self.next_k, self.bridge_final + 1)])
        for k in sorted(self.faults):
            self._fault(k, self.faults.pop(k))
        if self.crossing is not None:
            c = self.crossing
            self._end_crossing(truncated=(c.end - c.last_on) * self.dt < self.fv - 0.5 * self.dt)
        res = self.result()
        text = (f'run finished: {res["steps"]} steps, 1+IM = {res["impact_factor"]:.4f} over '
                f'{len(self.crossings)} crossing(s)')
        if res['complete']:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(f'{text}, incomplete: {"; ".join(res["problems"])}')
        mr.write_history(self.settings['history_dir'], self.ids, self.history)
        self.write_result(res)
        self._publish_diagnostics()
        if self.crossings_csv is not None:
            self.crossings_csv.close()
        if self.context.ok():
            self.pub_diag.wait_for_all_acked(timeout=duration(0.5))
        if self.settings['exit_when_done']:
            self.done = True

    def progress_text(self) -> str:
        """Return the steps processed, for the heartbeat file."""
        return f'{"finished" if self.finished else "running"} step {max(self.next_k - 1, 0)}'

    def summary(self) -> Dict[str, Any]:
        """Whole-run values with the keys of ``vbi-twin crossing --json``."""
        r = self.run_x
        steps = max(self.next_k - 1, 0)
        slab = self.slab_min
        fin = (lambda v, d=0.0: float(v) if np.isfinite(v) else d)
        return {
            'impact_factor': r.impact_factor,
            'impact_factor_moment': r.impact_factor_moment,
            'deck_midspan_min_m': fin(r.w_min),
            'deck_midspan_static_min_m': fin(r.ws_min),
            't_deck_midspan_min_s': r.t_w_min,
            'deck_moment_max_Nm': fin(r.mom_max),
            'deck_moment_static_max_Nm': fin(r.smom_max),
            'slab1_midspan_min_m': fin(slab[0]),
            'slab2_midspan_min_m': fin(slab[1]),
            'contact_force_min_N': fin(self.f_min),
            'contact_force_max_N': fin(self.f_max),
            'lift_off': bool(self.f_min < 0.0),
            'steps': steps,
            # coupling exchanges, as simulate() counts them (one per block of block_steps)
            'iterations': (-(-steps // self.cfg.solver.block_steps)
                           if self.cfg.solver.coupling == 'block' else steps),
            'wall_s': _float(self.bridge_values.get('wall_s')),
        }

    def result(self) -> Dict[str, Any]:
        """Return the result file's content: summary, crossings, faults."""
        bridge_rejected = {k.split('/', 1)[1]: int(v) for k, v in self.bridge_values.items()
                           if k.startswith('rejected/')}
        return {
            **self.summary(),
            'complete': not self.problems(),
            'problems': self.problems(),
            'finished': self.finished,
            'impact_limit': self.limit,
            'crossings': self.crossings,
            'lift_off_events': self.lift_off,
            'dropped': {self.names[v]: last for v, last in self.dropped.items()},
            'gap_steps': self.gap_steps,
            'rejected': dict(self.rejected),
            'bridge_rejected': bridge_rejected,
            'bridge_failure': self.bridge_failed,
        }

    def problems(self) -> List[str]:
        """Why the run's result is incomplete or empty (empty list: it is neither)."""
        return mr.run_problems(
            bridge_failed=self.bridge_failed,
            finished=self.finished and self.bridge_final is not None, steps_taken=self.next_k,
            steps_topic=m.STEPS, gap_steps=self.gap_steps, crossings=self.crossings,
            dropped={self.names[v]: last for v, last in self.dropped.items()})

    def _periodic_diagnostics(self) -> None:
        # once finished, the last status has gone out
        if not self.finished:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        c = self.crossings[-1] if self.crossings else None
        exceeded = sum(1 for e in self.crossings if e['exceeds_limit'])
        incomplete = sum(1 for e in self.crossings if not e['complete'])
        bridge_rej = sum(int(v) for k, v in self.bridge_values.items()
                         if k.startswith('rejected/'))
        own_rej = sum(self.rejected.values())
        problems = []
        if exceeded:
            problems.append(f'1+IM above {self.limit:g} in {exceeded} crossing(s)')
        if self.lift_off:
            problems.append('wheel lift-off')
        if self.dropped:
            problems.append(f'{len(self.dropped)} truck(s) dropped')
        if incomplete or self.gap_steps:
            problems.append('incomplete crossing(s)')
        if bridge_rej or own_rej:
            problems.append(f'{bridge_rej + own_rej} message(s) rejected')
        level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        if self.bridge_failed:
            level = DiagnosticStatus.ERROR
            problems.insert(0, f'bridge failed: {self.bridge_failed}')
        head = (f'1+IM {c["impact_factor"]:.4f} (crossing {c["index"]}'
                + ('' if c['complete'] else ', incomplete') + ')' if c
                else (f'running 1+IM {self.crossing.impact_factor:.4f}' if self.crossing
                      else 'waiting for a crossing'))
        values: Dict[str, Any] = {
            'state': 'finished' if self.finished else 'running',
            'step': max(self.next_k - 1, 0),
            'impact_limit': self.limit,
            'running_impact_factor': (self.crossing.impact_factor if self.crossing
                                      else float('nan')),
            'crossings': len(self.crossings),
            'last_crossing_impact_factor': c['impact_factor'] if c else float('nan'),
            'last_crossing_complete': c['complete'] if c else True,
            'last_crossing_incomplete_reason': c['incomplete_reason'] if c else '',
            'max_crossing_impact_factor': max((e['impact_factor'] for e in self.crossings
                                               if e['complete']), default=float('nan')),
            'crossings_above_limit': exceeded,
            'incomplete_crossings': incomplete,
            'lift_off': bool(self.lift_off),
            'lift_off_first': (f'{self.lift_off[0]["axle"]} at {self.lift_off[0]["t_s"]:.4f} s'
                               if self.lift_off else ''),
            'contact_force_min_N': self.f_min if np.isfinite(self.f_min) else float('nan'),
            'dropped_trucks': ','.join(self.names[v] for v in self.dropped),
            'gap_steps': self.gap_steps,
        }
        for k, v in self.bridge_values.items():
            if k.startswith('rejected/'):
                values['bridge_' + k] = v
        for reason, count in self.rejected.items():
            values[f'rejected/{reason}'] = count
        status = m.diagnostic(f'{self.get_name()}: impact factor', HARDWARE_ID, level,
                              head + ('; ' + '; '.join(problems) if problems else ''), values)
        msg = m.diagnostic_array(m.step_stamp(max(self.next_k - 1, 0), self.dt), [status])
        self._send(self.pub_diag, msg)

    def finish(self, interrupted: bool) -> None:
        """Write what the monitor has when the run stopped early (interrupted)."""
        if not self.finished:
            try:
                self._drain()
            except Exception as exc:  # noqa: BLE001 - still write what there is
                self.get_logger().error(f'while taking the last messages: {exc}')
            mr.write_history(self.settings['history_dir'], self.ids, self.history)
            self.write_result(self.result())
        if self.crossings_csv is not None:
            self.crossings_csv.close()


def _float(text_value: Optional[str]) -> float:
    try:
        return float(text_value) if text_value is not None else float('nan')
    except ValueError:
        return float('nan')


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``monitor_node`` / ``python -m vbi_twin.nodes.monitor_node``."""
    return run(MonitorNode, 'monitor_node', args)


if __name__ == '__main__':
    sys.exit(main())
