"""
The tasks of ``vbi-twin traffic --fleet`` and the schedulers that run them.

A task is one bridge-day (:class:`FleetTask`): the bridge's configuration, the day's feed
file, the options of the run.  :func:`run_task` reads the feed, turns its records into
vehicles and streams them over the bridge (:func:`vbi_twin.core.fleet.run_day`); it returns the
day's crossing rows (with ``bridge`` and ``day``) and its counters (:class:`TaskResult`),
never raises for a bad day (a run that stops, a feed that cannot be read any more: the reason
is in ``stopped``), and runs with one BLAS thread, the same in every mode, so every mode gives
the same numbers.

:func:`run_tasks` runs the tasks ``serial`` (in this process), on ``processes`` (a local pool
of forked workers, after loading the kernels once in this process), on ``dask-local`` (a Dask
``LocalCluster`` of worker processes on 127.0.0.1, started and closed here) or on a running Dask
scheduler (its address, ``tcp://HOST:PORT``; the workers must see the feed files at the paths
the fleet file gives).  Each result is handed over as its task completes, with the task's
index, so the caller can put it in its place and let it go.
"""

from __future__ import annotations

import concurrent.futures
from dataclasses import dataclass
import itertools
import logging
import math
import multiprocessing
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.errors import ConfigError, VbiError
from vbi_twin.core.fleet import run_day
from vbi_twin.core.traffic import vehicles_from_records
from vbi_twin.io.traffic import FeedStats, read_feed
from vbi_twin.study.cluster import dask_client

_LOG = logging.getLogger(__name__)

#: Scheduler names of ``--scheduler`` besides a Dask scheduler address.
MODES = ('serial', 'processes', 'dask-local')


class FleetRunError(VbiError):
    """The tasks could not be executed (cluster unreachable, a worker lost)."""


@dataclass(frozen=True)
class FleetOptions:
    """
    The options of every task of a fleet run (those of ``vbi-twin traffic``).

    Attributes
    ----------
    limit : int or None
        Run only the first ``limit`` vehicles of each day.
    flag_above : float
        1+IM above which a crossing is flagged.
    engine : str
        ``'compiled'`` or ``'step'``.
    headway : float
        TMG: seconds between the records of one hour.
    default_speed : float or None
        TMG: speed (m/s) of records whose open field is blank.
    start_gap : float
        Rigid road before the corridor at entry (m).
    vehicle_model : str or None
        ``model`` of :func:`vbi_twin.core.traffic.record_to_vehicle` (None: its default).

    """

    limit: Optional[int] = None
    flag_above: float = 1.33
    engine: str = 'compiled'
    headway: float = 3.6
    default_speed: Optional[float] = None
    start_gap: float = 5.0
    vehicle_model: Optional[str] = None


@dataclass(frozen=True)
class FleetTask:
    """
    One bridge-day.

    Attributes
    ----------
    bridge, day : str
        Names.
    feed : str
        The feed file.
    fmt : str
        Its format (``csv``, ``tmg``, ``tmg-pipe``).
    label : str
        The feed as written in the task table.
    config : VbiConfig
        The bridge.
    options : FleetOptions
        Options of the run.

    """

    bridge: str
    day: str
    feed: str
    fmt: str
    label: str
    config: VbiConfig
    options: FleetOptions


@dataclass(frozen=True)
class TaskResult:
    """
    What a task returns.

    Attributes
    ----------
    rows : tuple of dict
        Crossing rows: ``bridge``, ``day`` and the keys of ``CROSSING_COLUMNS``.
    summary : dict
        The task's row of the task table (keys of ``TASK_COLUMNS``).
    wall_s : float
        Wall time of the task (s).

    """

    rows: Tuple[Dict[str, Any], ...]
    summary: Dict[str, Any]
    wall_s: float


#: What :func:`run_tasks` calls with each task's index and result.
Done = Callable[[int, TaskResult], None]


def _blas_one_thread() -> Any:
    from vbi_twin.study.runner import single_threaded_blas
    return single_threaded_blas()


def run_task(task: FleetTask) -> TaskResult:
    """Run one bridge-day (see the module docstring); never raises for a bad day."""
    t0 = time.perf_counter()
    opt = task.options
    stats = FeedStats()
    reader: Dict[str, Any] = {}
    if task.fmt != 'csv':
        reader['headway'] = opt.headway
        if opt.default_speed is not None:
            reader['default_speed'] = opt.default_speed
    unusable: List[str] = []
    rows: Tuple[Dict[str, Any], ...] = ()
    stream: Dict[str, Any] = {}
    simulated, stopped, warnings = 0.0, None, ()
    try:
        with _blas_one_thread():
            records = read_feed(task.feed, task.fmt, stats, **reader)
            if opt.limit is not None:
                records = itertools.islice(records, opt.limit)
            rule: Dict[str, Any] = {} if opt.vehicle_model is None else {
                'model': opt.vehicle_model}
            vehicles = vehicles_from_records(
                records, start_gap=opt.start_gap, gravity=task.config.solver.gravity,
                on_error=lambda rec, exc: unusable.append(f'line {rec.line}: {exc}'), **rule)
            day = run_day(task.config, vehicles, engine=opt.engine, limit=opt.flag_above)
        rows = tuple(dict(bridge=task.bridge, day=task.day, **r) for r in day.rows)
        stream, simulated, stopped, warnings = (day.stream_stats, day.simulated_s, day.stopped,
                                                day.warnings)
    except (ConfigError, OSError) as exc:
        stopped = f'{task.feed}: {exc}'
    summary = {
        'bridge': task.bridge, 'day': task.day, 'feed': task.label, 'format': task.fmt,
        'lines': stats.lines, 'accepted': stats.accepted, 'rejected': stats.total_rejected,
        'skipped': stats.skipped, 'rejected_reasons': stats.reasons_text(),
        'last_rejection': stats.last_rejection or '', 'unusable': len(unusable),
        'admitted': stream.get('admitted', 0), 'late': stream.get('late', 0),
        'invalid': stream.get('invalid', 0), 'crossings': len(rows),
        'flagged': stream.get('flagged', 0), 'simulated_s': simulated,
        'stopped': stopped or '', 'warnings': ' | '.join(warnings),
    }
    return TaskResult(rows, summary, time.perf_counter() - t0)


def warm_up(configs: Sequence[VbiConfig]) -> float:
    """Compile (or load from the numba cache) the kernels of each bridge; return seconds."""
    from vbi_twin.core.model import build_model
    from vbi_twin.core.simulate import warm_up as warm_kernels
    t0 = time.perf_counter()
    with _blas_one_thread():
        for cfg in configs:
            warm_kernels(build_model(cfg))
    return time.perf_counter() - t0


def _pool_init() -> None:
    _blas_one_thread()


@dataclass(frozen=True)
class RunInfo:
    """
    How the tasks ran.

    Attributes
    ----------
    mode : str
        ``serial``, ``processes``, ``dask-local`` or ``dask`` (an address).
    workers : int
        Worker processes.
    tasks : int
        Bridge-days run.
    wall_s : float
        Wall time, warm-up included (s).
    warm_up_s : float
        Time spent loading or compiling the kernels before the tasks (s).

    """

    mode: str
    workers: int
    tasks: int
    wall_s: float
    warm_up_s: float

    @property
    def days_per_min(self) -> float:
        """Bridge-days per minute of wall time after the warm-up."""
        run = self.wall_s - self.warm_up_s
        return 60.0 * self.tasks / run if run > 0 else math.inf


def _distinct(tasks: Sequence[FleetTask]) -> List[VbiConfig]:
    out: List[VbiConfig] = []
    for t in tasks:
        if t.config not in out:
            out.append(t.config)
    return out


def _serial(tasks: Sequence[FleetTask], done: Done) -> None:
    for i, t in enumerate(tasks):
        done(i, run_task(t))


def _pool(tasks: Sequence[FleetTask], jobs: int, done: Done) -> None:
    methods = multiprocessing.get_all_start_methods()   # fork: the workers inherit the kernels
    context = multiprocessing.get_context('fork' if 'fork' in methods else None)
    with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=context,
                                                initializer=_pool_init) as ex:
        futs = {ex.submit(run_task, t): i for i, t in enumerate(tasks)}
        try:
            for fut in concurrent.futures.as_completed(futs):
                done(futs.pop(fut), fut.result())
        except concurrent.futures.process.BrokenProcessPool as exc:
            raise FleetRunError(f'a worker process died: {exc}') from None
        except BaseException:
            for f in futs:
                f.cancel()
            raise


def _dask(tasks: Sequence[FleetTask], address: str, done: Done) -> tuple:
    with dask_client(address, FleetRunError) as (client, workers):
        from distributed import as_completed
        t0 = time.perf_counter()
        client.run(warm_up, _distinct(tasks))
        warm = time.perf_counter() - t0
        futs = client.map(run_task, list(tasks), pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        results = as_completed(futs, with_results=True, loop=client.loop)
        del futs                     # a result leaves the cluster once it is taken
        for fut, res in results:
            done(index[fut.key], res)
        return workers, warm


def run_tasks(tasks: Sequence[FleetTask], scheduler: str = 'serial', jobs: int = 1,
              done: Optional[Done] = None) -> RunInfo:
    """
    Run the tasks; hand each result to ``done(i, result)`` (``i``: its index) as it completes.

    Parameters
    ----------
    tasks : sequence of FleetTask
        The bridge-days.
    scheduler : str
        One of :data:`MODES` or a Dask scheduler address.
    jobs : int
        Worker processes of ``processes`` and ``dask-local`` (1 with ``processes``: serial).
    done : callable, optional
        Called in this process with the index and the :class:`TaskResult` of every task, in
        the order they complete (which depends on the scheduler).

    Raises
    ------
    FleetRunError
        When the Dask scheduler cannot be reached or a worker process dies.

    """
    t0 = time.perf_counter()
    tasks = list(tasks)
    sink: Done = done if done is not None else (lambda i, res: None)
    if scheduler in ('serial', 'processes'):
        warm = warm_up(_distinct(tasks))
        if scheduler == 'processes' and jobs > 1 and len(tasks) > 1:
            _pool(tasks, jobs, sink)
            workers = jobs
        else:
            _serial(tasks, sink)
            workers, scheduler = 1, 'serial'
        mode = scheduler
    elif scheduler == 'dask-local':
        import distributed
        with distributed.LocalCluster(host='127.0.0.1', n_workers=jobs, threads_per_worker=1,
                                      processes=True, dashboard_address='127.0.0.1:0',
                                      silence_logs=logging.ERROR) as cluster:
            workers, warm = _dask(tasks, cluster.scheduler_address, sink)
        mode = 'dask-local'
    else:
        workers, warm = _dask(tasks, scheduler, sink)
        mode = 'dask'
    info = RunInfo(mode, workers, len(tasks), time.perf_counter() - t0, warm)
    _LOG.info('%d bridge-days, %s x %d, %.2f s (%.1f per minute)', info.tasks, mode, workers,
              info.wall_s, info.days_per_min)
    return info
