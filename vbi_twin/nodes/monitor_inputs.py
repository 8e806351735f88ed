"""
What the monitor node takes in, decoded and checked before its state sees it.

The step blocks of ``/vbi/steps`` (:mod:`vbi_twin.nodes.step_block`: the midspan columns, the
axle positions and forces), and with traffic the vehicle announcements of
``/vbi/traffic/vehicles`` and the slot loads of ``/vbi/traffic/loads``.  A message that does not
decode is counted on the state as a rejection by reason
(:meth:`~vbi_twin.protocol.monitor_side.MonitorSide.reject`); nothing raises.  Across a reset
the gates of :mod:`vbi_twin.protocol.run_reset` keep each message to its run.
"""

from __future__ import annotations

import json
from typing import Any, Callable, Sequence

from vbi_twin.nodes import messages as m
from vbi_twin.nodes import step_block as sb
from vbi_twin.protocol import run_reset as rr

#: Columns of a /vbi/steps block the monitor reads: deck w, deck moment, slab 1 and 2 w.
MIDSPAN_COLUMNS = [sb.midspan_column('deck'), sb.midspan_column('deck') + 2,
                   sb.midspan_column('slab1'), sb.midspan_column('slab2')]


def take_steps(state: Any, gate: Any, queued: Sequence[Any], n_axles: int) -> None:
    """Decode queued ``/vbi/steps`` messages and give the blocks the run's gate admits."""
    for msg in queued:
        try:
            rows = sb.decode_block(msg, n_axles)
        except m.Rejected as err:
            state.reject(err.reason, m.STEPS, err.detail)
            continue
        k0 = int(rows[0, 0])
        block = (rows[:, MIDSPAN_COLUMNS], rows[:, sb.X0:sb.X0 + n_axles],
                 rows[:, sb.X0 + n_axles:])
        over = state.finished and rr.held(state.bridge_values)
        if gate.admit(k0, block, over):
            state.take_block(k0, *block)


def take_admission(state: Any, gate: Any, run: int, data: str) -> None:
    """
    Take a vehicle announcement (JSON: the vehicle that takes a slot, from its step on).

    ``gate`` (:class:`~vbi_twin.protocol.run_reset.TrafficGate`) keeps it to its run
    (``run``: the run of ``state``).
    """
    try:
        announcement = json.loads(data)
        now = gate.vehicle(announcement, run)
    except ValueError as exc:
        state.reject(m.MALFORMED, m.TRAFFIC_VEHICLES, f'vehicle announcement: {exc}')
    else:
        if now:
            state.on_admission(announcement)


def take_loads(state: Any, gate: Any, decode: Callable[[bytes], Any], index: Any, dt: float,
               raw: bytes) -> None:
    """Take the static axle loads of the slots (a JointState: ``effort`` N, from its step)."""
    try:
        msg = decode(raw)
        m.check_joint_state(msg, ('position', 'velocity', 'effort'))
    except m.Rejected as err:
        state.reject(err.reason, m.TRAFFIC_LOADS, err.detail)
        return
    if gate.loads(int(msg.sec) * 1_000_000_000 + int(msg.nanosec), msg):
        _apply_loads(state, msg, index, dt)


def _apply_loads(state: Any, msg: Any, index: Any, dt: float) -> None:
    """Give the loads of a decoded message to the state (on the time step ``dt`` of its run)."""
    try:
        k = m.stamp_step(msg, dt)
        g = index.group(msg.name)
    except m.Rejected as err:
        state.reject(err.reason, m.TRAFFIC_LOADS, err.detail)
    else:
        refused = state.on_loads(k, g.axles, msg.effort)
        if refused:
            state.reject(m.OUT_OF_ORDER, m.TRAFFIC_LOADS, refused)


def new_run(state: Any, steps: Any, traffic: Any, run: int, index: Any) -> None:
    """Give the new run's state what the gates kept for run ``run`` (blocks, announcements)."""
    for k0, (mid, xs, fs) in steps.new_run():
        state.take_block(k0, mid, xs, fs)
    loads, vehicles = traffic.new_run(run)
    for doc in vehicles:
        state.on_admission(doc)
    for msg in loads:
        _apply_loads(state, msg, index, state.dt)
