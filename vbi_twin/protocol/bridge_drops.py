"""
When the bridge's protocol machine drops a truck, and when the run fails for it.

A truck that makes no progress for ``truck_timeout`` wall s and has not reported itself alive
for as long is dropped (its axles leave the model); one that reports itself alive is waited
for up to ``truck_wait_limit``; one whose report says it has sent what is missing (a sample
being repaired) up to :data:`REPAIR_S`.  With every truck dropped the run fails.  Pure: the
methods take ``now`` (wall s) and read no clock.
"""

from __future__ import annotations

from vbi_twin.protocol.bridge_io import Dropped, StateChanged, Waiting
from vbi_twin.topics import RUN_STATES

REGISTERING, RUNNING, FINISHED, FAILED = RUN_STATES
#: Wall s to wait for a sample a truck reports sent (DDS repairs a lost sample within a
#: heartbeat period, 3 s by default).
REPAIR_S = 10.0


class DropPolicy:
    """Mix-in of :class:`~vbi_twin.protocol.bridge_side.BridgeProtocol`: drops and failure."""

    def _check_silent(self, now: float, out: list) -> None:
        """Drop the trucks silent for too long (see the module docstring)."""
        e = self._end()
        planning = not self.planned
        last = self.last_plan if planning else self.last_state
        what = 'kinematics' if planning else 'states'
        lim = self.limits
        timeout, limit = lim.truck_timeout, lim.truck_wait_limit
        for v in range(len(self.names)):
            if not self.active[v] or last[v] >= e:
                continue
            silent = now - max(self.progress[v], self.t_phase, self.t_blocked)
            if silent <= timeout:
                continue
            # the kinematics of a block go out with the states of the one before it
            sent = self.reported[v] >= (self.b if planning else e)
            in_flight = sent and silent <= max(timeout, REPAIR_S)
            if now - self.alive[v] > timeout and not in_flight:
                self._drop(v, f'no {what} for step {e} within truck_timeout = {timeout:g} s',
                           out)
            elif silent > limit:
                self._drop(v, f'no {what} for step {e} within truck_wait_limit = {limit:g} s '
                              '(the truck node is alive)', out)
            elif self._waited.get(v) != e:
                self._waited[v] = e
                self.waits += 1
                out.append(Waiting(self.names[v], what, e, silent))
        if self.state == RUNNING and not self.n_active:
            self._fail(f'every truck was dropped by step {self.b}', out)

    def _drop(self, v: int, reason: str, out: list) -> None:
        """Take truck ``v`` out of the model (its axles leave the bridge) and say why."""
        last = min(self.last_state[v], self.b) if self.state != REGISTERING else -1
        self.dropped[v], self.drop_reason[v] = last, reason
        self.active[v] = False
        self._set_active()
        act = [u for u, a in enumerate(self.active) if a]
        for table, seen in ((self.n_state, self.last_state), (self.n_plan, self.last_plan)):
            for k in table:
                table[k] = sum(1 for u in act if seen[u] >= k)
        text = (f'dropped truck {self.names[v]!r} at step {self.b} '
                f'(t = {self.b * self.dt:.3f} s): {reason}')
        self.events.append(text)
        out.append(Dropped(self.names[v], last, self.b, reason, text))

    def _fail(self, reason: str, out: list) -> None:
        """End the run as failed, for ``reason``."""
        self.state, self.failure = FAILED, reason
        out.append(StateChanged(FAILED, self.b, reason))
