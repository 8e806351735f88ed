"""
When a recording of the live twin is complete: the end-of-run rule of the recorder node.

ROS-free, so that it is tested in memory.  The recorder feeds :class:`RunEnd` with what it
sees every poll: the node names on the graph, the bridge's last state on ``/diagnostics`` and
how long ago the last message was recorded.  The run is *over* once the bridge, seen before,
has left the graph, or has reported ``finished`` / ``failed``.  The recording is *complete*
once the run is over, no truck node or monitor is left on the graph (nor the bridge, unless it
has reported the end) and nothing new has arrived for ``settle_s``: each writer waits until its
reliable readers have acknowledged every sample before it exits, so what is left in flight is
at most what the executor has not yet handed over.  ``timeout_s`` after the run is over the
recording is closed whatever is still on the graph (a node that hangs, or one killed, which
the graph forgets only after its DDS lease).
"""

from __future__ import annotations

from dataclasses import dataclass
import fnmatch
from typing import Iterable, Optional

#: Node names of the twin whose departure ends a recording (``fnmatch`` patterns).
BRIDGE = 'vbi_bridge'
PEERS = (BRIDGE, 'vbi_truck_*', 'vbi_monitor')
#: Bridge states on ``/diagnostics`` that end the run.
FINAL_STATES = ('finished', 'failed')
#: Verdicts of :meth:`RunEnd.update`.
COMPLETE, TIMED_OUT = 'complete', 'timed out'


def is_peer(name: str) -> bool:
    """Whether ``name`` is one of the twin nodes a recording waits for."""
    return any(fnmatch.fnmatchcase(name, p) for p in PEERS)


@dataclass(frozen=True)
class EndRule:
    """
    Settle time and timeout of the end of a recording.

    Parameters
    ----------
    settle_s : float
        Wall s without a new message, once the peers have left, before the recording closes.
    timeout_s : float
        Wall s after the end of the run after which it closes anyway.

    """

    settle_s: float = 0.25
    timeout_s: float = 30.0

    def __post_init__(self) -> None:
        for name in ('settle_s', 'timeout_s'):
            value = getattr(self, name)
            if not value >= 0.0:
                raise ValueError(f'{name} must be >= 0, got {value!r}')


class RunEnd:
    """The end-of-run decision (see the module docstring); one instance per recording."""

    def __init__(self, rule: EndRule = EndRule()) -> None:
        self.rule = rule
        self.seen_bridge = False
        self.bridge_final = ''
        self.t_over: Optional[float] = None

    def bridge_state(self, state: str) -> None:
        """Take the ``state`` value of a bridge status on ``/diagnostics``."""
        if state in FINAL_STATES and not self.bridge_final:
            self.bridge_final = state

    def update(self, now: float, nodes: Iterable[str], idle_s: float) -> Optional[str]:
        """
        Judge the recording at wall time ``now`` (s, monotonic).

        Parameters
        ----------
        now : float
            Monotonic wall time (s).
        nodes : iterable of str
            Names of the nodes on the graph now.
        idle_s : float
            Wall s since the last recorded message.

        Returns
        -------
        str or None
            :data:`COMPLETE`, :data:`TIMED_OUT`, or None while the recording goes on.

        """
        peers = {n for n in nodes if is_peer(n)}
        bridge_here = BRIDGE in peers
        self.seen_bridge = self.seen_bridge or bridge_here
        if not (self.bridge_final or (self.seen_bridge and not bridge_here)):
            return None
        if self.t_over is None:
            self.t_over = now
        others = peers - {BRIDGE}
        if not others and (self.bridge_final or not bridge_here) \
                and idle_s >= self.rule.settle_s:
            return COMPLETE
        if now - self.t_over >= self.rule.timeout_s:
            return TIMED_OUT
        return None

    def waiting_for(self, nodes: Iterable[str]) -> str:
        """Name the peers still on the graph (for the timeout's warning)."""
        return ', '.join(sorted(n for n in nodes if is_peer(n))) or 'nothing'


__all__ = ['BRIDGE', 'COMPLETE', 'EndRule', 'FINAL_STATES', 'PEERS', 'RunEnd', 'TIMED_OUT',
           'is_peer']
