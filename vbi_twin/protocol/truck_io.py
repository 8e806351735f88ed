"""
What comes out of the truck's protocol machine (:mod:`vbi_twin.protocol.truck_side`).

An :class:`Outbox` per call: the axle-state blocks, the rigid bodies' states, the static slot
loads and the admissions to publish, log lines and what the node does next; the node's status
(:class:`TruckStatus`) for ``/vbi/trucks/status`` and ``/diagnostics``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Tuple

import numpy as np

from vbi_twin.protocol.truck_vehicles import Admission, BodyState


@dataclass(frozen=True)
class AxleBlockOut:
    """A ``/vbi/axles/block`` message: rows of the steps ``k0 ..`` (arrays (R, n))."""

    k0: int
    n_states: int
    x: np.ndarray
    xdot: np.ndarray
    f: np.ndarray


@dataclass(frozen=True)
class LoadsOut:
    """A ``/vbi/traffic/loads`` message: static slot loads (N) from step ``k`` on."""

    k: int
    x: np.ndarray
    xdot: np.ndarray
    loads: np.ndarray


@dataclass(frozen=True)
class Outbox:
    """
    What the node sends after a call.

    ``notes``: ``(level, text)`` log lines (level ``info``, ``warning`` or ``error``);
    ``again``: call :meth:`TruckSide.run_ahead` again soon (after the executor ran);
    ``status``: the status changed (publish it now); ``done``: the run is over for this node;
    ``restart``: the bridge started a new run (:meth:`TruckSide.restarted` for it).
    """

    blocks: Tuple[AxleBlockOut, ...] = ()
    bodies: Tuple[BodyState, ...] = ()
    loads: Tuple[LoadsOut, ...] = ()
    admissions: Tuple[Admission, ...] = ()
    notes: Tuple[Tuple[str, str], ...] = ()
    again: bool = False
    status: bool = False
    done: bool = False
    restart: bool = False


@dataclass
class OutboxDraft:
    """An :class:`Outbox` being filled by one call of the machine."""

    blocks: List[AxleBlockOut] = field(default_factory=list)
    bodies: List[BodyState] = field(default_factory=list)
    loads: List[LoadsOut] = field(default_factory=list)
    admissions: List[Admission] = field(default_factory=list)
    notes: List[Tuple[str, str]] = field(default_factory=list)
    again: bool = False
    status: bool = False
    done: bool = False
    restart: bool = False

    def freeze(self) -> Outbox:
        """Return the filled outbox."""
        return Outbox(tuple(self.blocks), tuple(self.bodies), tuple(self.loads),
                      tuple(self.admissions), tuple(self.notes), self.again, self.status,
                      self.done, self.restart)


@dataclass(frozen=True)
class TruckStatus:
    """The node's status (``/vbi/trucks/status`` and ``/diagnostics``)."""

    vehicles: Tuple[str, ...]
    axles: int
    step: int
    registered: bool
    dropped: bool
    held_back: bool
    rejected: Tuple[Tuple[str, int], ...]
    steps_ahead: int
    run: int = 1
    stale: int = 0

    def values(self) -> Dict[str, Any]:
        """Key/values: ``vehicles`` (comma list), ``step``, ``registered``, ``dropped`` ..."""
        out: Dict[str, Any] = {'vehicles': ','.join(self.vehicles), 'axles': self.axles,
                               'step': self.step, 'registered': self.registered,
                               'dropped': self.dropped, 'held_back': self.held_back,
                               'run': self.run, 'stale_run': self.stale}
        out.update({f'rejected/{r}': n for r, n in self.rejected})
        return out
