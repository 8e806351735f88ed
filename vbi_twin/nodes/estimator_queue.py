"""
The estimator node's crossings: the queue of updates, the update running, its worker process.

ROS-free: the node hands each message of ``/vbi/crossings`` to :meth:`UpdateQueue.offer` and
polls :meth:`UpdateQueue.finished`; the queue builds each crossing's job
(:func:`~vbi_twin.protocol.estimator_track.crossing_config`, the measurements of its window) and
runs it in one worker process (:func:`~vbi_twin.protocol.estimator_track.run_update`), one
crossing after another, each started from the last estimate.
"""

from __future__ import annotations

import json
import math
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.protocol import estimator_track as et


class UpdateQueue:
    """
    The crossings waiting for an update, and the one being updated.

    Parameters
    ----------
    base : VbiConfig
        The twin's configuration.
    vehicles : mapping
        The vehicles by name (configured, or a traffic feed's).
    block_steps : int
        Steps per exchange of the live run (the crossing's clock starts on a block boundary).
    params : sequence of str
        The parameters estimated.
    options : dict
        Keyword arguments of the estimator (``max_iterations``, ``workers``, ``noise_std``).
    measurements : callable
        Returns the measurements so far (the file's, or those taken from the topic).
    worker_nice : int
        Added to the worker process's niceness.
    log : logger
        With ``info`` and ``warning`` (the node's).

    """

    def __init__(self, base: VbiConfig, vehicles: Mapping[str, Any], block_steps: int,
                 params: Sequence[str], options: Dict[str, Any],
                 measurements: Callable[[], Any], worker_nice: int, log: Any) -> None:
        self.base, self.vehicles, self.K = base, vehicles, int(block_steps)
        self.params, self.options = tuple(params), dict(options)
        self.measurements, self.nice, self.log = measurements, int(worker_nice), log
        self.queue: List[Dict[str, Any]] = []
        self.prev_end = 0.0
        self.seen: set = set()
        self.skipped: List[Dict[str, Any]] = []
        self.rejected = 0
        self.current: Optional[Tuple[Any, et.UpdateJob]] = None   # (future, job)
        self.latest: Dict[str, float] = {}
        self.pool: Any = None

    @property
    def idle(self) -> bool:
        """Whether no update runs and none waits."""
        return self.current is None and not self.queue

    @property
    def queued(self) -> int:
        """Updates waiting or running."""
        return len(self.queue) + (self.current is not None)

    def offer(self, data: str, topic: str) -> None:
        """Take one message of ``topic`` (a crossing's JSON); queue it if complete and new."""
        try:
            entry = json.loads(data)
            key = int(entry['index'])
            if not math.isfinite(float(entry['end_s'])) or not isinstance(
                    entry['vehicles'], list):
                raise ValueError(f'end_s {entry["end_s"]!r}, vehicles {entry["vehicles"]!r}')
        except (ValueError, KeyError, TypeError) as exc:
            # not one of the monitor's crossings (a foreign or malformed message): counted,
            # and its index stays free for the monitor's crossing of that number
            self.rejected += 1
            self.log.warning(f'a crossing on {topic} that does not read '
                             f'(index, end_s, vehicles): {exc}')
            return
        if key in self.seen:
            return
        self.seen.add(key)
        if not entry.get('complete', True):
            self.skip(entry, 'incomplete crossing')
            return
        self.queue.append(entry)
        self.next()

    def skip(self, entry: Mapping[str, Any], why: str) -> None:
        """Leave a crossing out, saying why."""
        self.skipped.append({'crossing': entry.get('index'), 'reason': why})
        self.log.warning(f'crossing {entry.get("index")} not used: {why}')

    def _job(self, entry: Dict[str, Any]) -> Optional[et.UpdateJob]:
        cfg, shift = et.crossing_config(self.base, self.vehicles, entry, self.K)
        # from the vehicles' entry (their approach over slab 1 comes before the deck window),
        # but not before the previous crossing's end
        start, end = max(shift, self.prev_end), float(entry['end_s'])
        self.prev_end = max(self.prev_end, end)
        meas = et.window(self.measurements(), start, end, shift)
        if meas.t.size < 2:
            self.skip(entry, f'{meas.t.size} measurement samples in its window')
            return None
        # the first update searches around the configured values, the next ones start from
        # the last estimate (a parameter that drifts moves little between two crossings)
        options = dict(self.options, scan=not self.latest)
        return et.UpdateJob(int(entry['index']), end, et.start_values(cfg, self.latest), meas,
                            self.params, options)

    def next(self) -> None:
        """Start the next queued update if the worker is free."""
        while self.current is None and self.queue:
            entry = self.queue.pop(0)
            try:
                job = self._job(entry)
            except ConfigError as exc:
                self.skip(entry, str(exc))
                continue
            if job is None:
                continue
            self.start_pool()
            self.current = (self.pool.submit(et.run_update, job), job)
            self.log.info(f'updating from crossing {job.crossing} '
                          f'({job.measurements.t.size} samples)')

    def start_pool(self) -> None:
        """Start the worker process (it imports the estimator before the first crossing)."""
        if self.pool is None:
            import concurrent.futures as cf
            import multiprocessing as mp
            self.pool = cf.ProcessPoolExecutor(
                max_workers=1, mp_context=mp.get_context('spawn'),
                initializer=et.lower_priority, initargs=(self.nice,))
            self.pool.submit(et.warm_worker)

    def finished(self) -> Optional[Tuple[et.UpdateJob, Dict[str, Any]]]:
        """
        Return ``(job, result)`` of the update that has finished, else None.

        A failed update gives ``{'error': ...}`` (the worker starts anew for the next one);
        a result's values are the start of the next update.
        """
        if self.current is None or not self.current[0].done():
            return None
        fut, job = self.current
        self.current = None
        try:
            res = fut.result()
        except Exception as exc:  # noqa: BLE001 - a dead worker: the next one starts anew
            res = {'error': f'the worker failed: {exc}'}
            self.pool = None
        if 'error' in res:
            self.skipped.append({'crossing': job.crossing, 'reason': res['error']})
        return job, res

    def close(self) -> None:
        """Stop the worker (an update running is abandoned)."""
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = None
