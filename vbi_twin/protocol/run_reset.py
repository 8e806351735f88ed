"""
Runs of the live twin: the run id the bridge announces, and how the other nodes follow it.

The bridge numbers its runs ``1, 2, ...``: ``vbi/reset`` starts run ``r + 1`` from step 0 with
the structure at rest, and ``/vbi/bridge/status`` (latched) carries, besides the state::

    run            the run id (absent: run 1)
    hold           'true' while the bridge, at the end of this run, waits for a reset instead
                   of exiting (parameter ``runs``: it serves that many runs, 0: until stopped)
    config         the params file loaded with ``vbi/load_config`` that this run uses, on top
                   of the launch configuration ('' : the launch configuration itself)
    config_digest  digest of the resolved configuration of this run (:func:`config_digest`)

A truck node that sees a new run id rebuilds its vehicles from their initial state with the
run's configuration and registers again; the monitor closes the run it had (its result is
kept, per run) and starts a new crossing list; the recorder goes on recording.  A node whose
configuration for the run does not have the bridge's digest says so and takes no part in it.

No message of the exchange carries the run id: each topic has one writer and a reliable writer
delivers in order, so the new run's first message of each writer fences the old run's off:

- the bridge takes, in run ``r > 1``, nothing of a vehicle before its new registration (a block
  of step 0); the old run's blocks before it are counted ``stale_run``;
- a truck node, after a restart, takes no surface before its registration and, until the first
  surface of the new run, counts one that does not start at its next step ``stale_run``;
- the monitor takes, after a new run id, no ``/vbi/steps`` block before the new run's step 0;
  a block of step 0 that comes, once a run the bridge holds after is over, before the new run
  id (another topic) is kept until it comes;
- a traffic stream's announcements (:class:`TrafficGate`): a vehicle's names its run (``run``),
  the slot loads start again at step 1 in each run of the truck node; the monitor keeps those
  of a later run until it follows it and drops those of an earlier one.

The functions and classes here read no clock and import no ROS.
"""

from __future__ import annotations

import hashlib
from typing import Any, Dict, List, Mapping, Optional, Tuple

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.config_mapping import from_dict, to_dict
from vbi_twin.core.errors import ConfigError

RUN, HOLD, CONFIG, DIGEST = 'run', 'hold', 'config', 'config_digest'
#: Verdicts of :meth:`RunFollower.see`.
SAME, NEW, STALE = 'same', 'new', 'stale'


def exchange_steps(solver: Any) -> int:
    """
    Return K, the steps per exchange of the nodes: ``block_steps`` (``block``), 1 (``staggered``).

    Raises
    ------
    ConfigError
        For the ``iterated`` coupling (run in-process only).

    """
    if solver.coupling == 'iterated':
        raise ConfigError('solver.coupling', 'iterated', "'staggered' or 'block' for the nodes "
                          '(run the iterated scheme in-process)')
    return int(solver.block_steps) if solver.coupling == 'block' else 1


def run_of(values: Mapping[str, str]) -> Optional[int]:
    """Return the run id of a bridge status (1 when absent, None when not a positive integer)."""
    text = values.get(RUN, '1')
    try:
        run = int(text)
    except (TypeError, ValueError):
        return None
    return run if run >= 1 else None


def held(values: Mapping[str, str]) -> bool:
    """Whether the bridge waits for a reset at the end of the run of this status."""
    return str(values.get(HOLD, 'false')).lower() == 'true'


class RunFollower:
    """
    The run a node follows, from the bridge statuses it sees.

    Attributes
    ----------
    run : int
        The run followed (1 at the start).
    stale : int
        Statuses of an earlier run seen after a later one (counted, ignored).
    malformed : int
        Statuses whose ``run`` value is not a positive integer.

    """

    def __init__(self) -> None:
        self.run = 1
        self.stale = 0
        self.malformed = 0

    def see(self, values: Mapping[str, str]) -> str:
        """
        Take a bridge status: :data:`NEW` (a later run: follow it), :data:`SAME` or :data:`STALE`.

        A malformed ``run`` value counts in :attr:`malformed` and is :data:`STALE`.
        """
        run = run_of(values)
        if run is None:
            self.malformed += 1
            return STALE
        if run > self.run:
            self.run = run
            return NEW
        if run < self.run:
            self.stale += 1
            return STALE
        return SAME


def config_digest(cfg: VbiConfig) -> str:
    """Return a short digest (16 hex) of a resolved configuration (its params-file text)."""
    from vbi_twin.io.config_files import dump_yaml
    return hashlib.sha256(dump_yaml(cfg).encode()).hexdigest()[:16]


def config_for_run(base: VbiConfig, path: str) -> VbiConfig:
    """
    Return the configuration of a run: the params file ``path`` on top of ``base``.

    As ``--config BASE --config PATH``: the file's keys win key by key; a ``vehicles`` block
    replaces the vehicles, a ``sensors`` block the sensors.  ``path`` empty: ``base``.

    Raises
    ------
    ConfigError
        A file that cannot be read or parsed, or a value out of range (naming the key).

    """
    if not path:
        return base
    from vbi_twin.io.config_files import merge_file   # the merge of the CLI's --config files
    return from_dict(merge_file(to_dict(base), path))


def run_model(base: VbiConfig, values: Mapping[str, str]) -> Tuple[VbiConfig, Any]:
    """
    Return the configuration and the model of the run a bridge status announces.

    ``values`` are the status's key/values (:data:`CONFIG` the run's params file on top of
    ``base``, :data:`DIGEST` the digest of the configuration the bridge runs).

    Raises
    ------
    ConfigError
        For a file that does not load here, or one whose configuration is not the bridge's.

    """
    from vbi_twin.core.model import build_model
    cfg = config_for_run(base, values.get(CONFIG, ''))
    if config_digest(cfg) != values.get(DIGEST, config_digest(cfg)):
        raise ConfigError(CONFIG, values.get(CONFIG, ''), 'the configuration the bridge runs '
                          "(the file's digest differs)")
    return cfg, build_model(cfg)


def check_compatible(current: Any, new: Any) -> None:
    """
    Check that a new configuration fits the running nodes (``Model`` of each, built).

    The truck nodes simulate vehicles by name and the topics carry their axles: the new
    configuration must keep the vehicle names and the axles of each, and the structures
    (deck, slabs) that have output topics; the nodes run the ``staggered`` or ``block``
    coupling only.

    Raises
    ------
    ConfigError
        Naming what differs.

    """
    exchange_steps(new.config.solver)
    old_v = [(n, int((current.fleet.vehicle == v).sum()))
             for v, n in enumerate(current.fleet.names)]
    new_v = [(n, int((new.fleet.vehicle == v).sum())) for v, n in enumerate(new.fleet.names)]
    if old_v != new_v:
        raise ConfigError('vehicles', ', '.join(f'{n} ({a} axles)' for n, a in new_v),
                          'the vehicles of the running twin (the truck nodes simulate them): '
                          + ', '.join(f'{n} ({a} axles)' for n, a in old_v))
    for name in ('slab1', 'slab2'):
        if current.structure.has(name) != new.structure.has(name):
            raise ConfigError(name, 'present' if new.structure.has(name) else 'absent',
                              'as in the running twin (its topics exist or not)')


def reset_refusal(run: int, runs: int, state: str) -> str:
    """Why a reset is refused (``''``: allowed): the last of ``runs`` runs (0: no limit)."""
    if runs and run >= runs:
        return (f'run {run} is the last of the runs = {runs} this bridge serves '
                f'({state}): no reset')
    return ''


class StepsGate:
    """
    Which ``/vbi/steps`` blocks belong to the monitor's run (see the module docstring).

    Attributes
    ----------
    stale : int
        Blocks of an earlier run dropped.
    pending : list
        Blocks of step 0 kept until the run id that they start comes (or the run ends).

    """

    def __init__(self) -> None:
        self.fenced = False         # a new run began: blocks wait for its step 0
        self.stale = 0
        self.pending: List[Tuple[int, Any]] = []

    def new_run(self) -> List[Tuple[int, Any]]:
        """Follow a new run id: return the blocks kept for it (its step 0 on), in order."""
        kept, self.pending = self.pending, []
        self.fenced = not kept
        return kept

    def admit(self, k0: int, block: Any, progressed: bool) -> bool:
        """
        Whether to take the block of steps ``k0 ..`` now; if not, it is kept or counted stale.

        ``progressed``: the run followed has taken steps, or has ended (a block of step 0 is
        then the next run's, before its run id).
        """
        if self.fenced:
            if k0 != 0:
                self.stale += 1
                return False
            self.fenced = False
            return True
        if self.pending or (k0 == 0 and progressed):
            self.pending.append((k0, block))
            return False
        return True

    def drop_pending(self) -> int:
        """Count the kept blocks stale (the run ended with no new run id); return how many."""
        n, self.pending = len(self.pending), []
        self.stale += n
        return n


def run_values(run: int, hold: bool, config: str, digest: str) -> Dict[str, object]:
    """Return the run keys of a bridge status."""
    return {RUN: run, HOLD: 'true' if hold else 'false', CONFIG: config, DIGEST: digest}


class TrafficGate:
    """
    Which traffic announcements belong to the monitor's run (see the module docstring).

    The truck node of a traffic stream announces, on two topics in order, the vehicles that
    take a slot (``/vbi/traffic/vehicles``, with their ``run``) and the slot loads
    (``/vbi/traffic/loads``, a stamp of step ``k`` each, rising within a run and starting again
    at the next: a message not after the one before starts the truck's next run).  The monitor
    learns of a new run on another topic, before or after these:

    - a vehicle of the run followed is taken; one of an earlier run is stale; one of a later
      run is kept until the monitor follows that run (no ``run``: the run followed);
    - after a new run id, loads before the truck's next start are stale (the old run's); a
      start that comes while the run followed has had loads is the next run's: it is kept,
      with what follows it, until that run's id comes.

    Attributes
    ----------
    stale : int
        Announcements of an earlier run dropped.

    """

    def __init__(self) -> None:
        self.stale = 0
        self._fenced = False            # a new run began: loads wait for the truck's start
        self._took = False              # the run followed has had loads
        self._last: Optional[int] = None
        self._loads: List[Tuple[bool, Any]] = []     # kept: (starts a run, message)
        self._vehicles: Dict[int, List[Any]] = {}    # kept, by run

    def vehicle(self, doc: Any, followed: int) -> bool:
        """
        Whether to take a vehicle announcement (decoded JSON) now, in run ``followed``.

        Raises
        ------
        ValueError
            For a ``run`` that is not a positive integer.

        """
        run = doc.get('run', followed) if isinstance(doc, dict) else followed
        if isinstance(run, bool) or not isinstance(run, int) or run < 1:
            raise ValueError(f'run {run!r}')
        if run < followed:
            self.stale += 1
            return False
        if run > followed:
            self._vehicles.setdefault(run, []).append(doc)
            return False
        return True

    def loads(self, stamp_ns: int, msg: Any) -> bool:
        """Whether to take a loads message stamped ``stamp_ns`` (ns) now; else kept or stale."""
        start = self._last is None or stamp_ns <= self._last
        self._last = stamp_ns
        if self._fenced:
            if not start:
                self.stale += 1
                return False
            self._fenced = False
        elif self._loads or (start and self._took):
            self._loads.append((start, msg))
            return False
        self._took = True
        return True

    def new_run(self, run: int) -> Tuple[List[Any], List[Any]]:
        """
        Follow run ``run``: return the loads messages and vehicle announcements kept for it.

        The loads are those of the truck's first run kept (a later one stays kept).
        """
        cut = next((i for i, (start, _) in enumerate(self._loads) if start and i), None)
        mine, self._loads = (self._loads, []) if cut is None else (self._loads[:cut],
                                                                   self._loads[cut:])
        self._took, self._fenced = bool(mine), not mine
        for r in [r for r in self._vehicles if r < run]:
            self.stale += len(self._vehicles.pop(r))
        return [msg for _, msg in mine], self._vehicles.pop(run, [])

    def drop_pending(self) -> int:
        """Count what is kept stale (the twin ends with no further run); return how many."""
        n = len(self._loads) + sum(len(v) for v in self._vehicles.values())
        self._loads, self._vehicles = [], {}
        self.stale += n
        return n
