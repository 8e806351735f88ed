"""
Run the cases of the studies: in this process, in a local process pool, or on Dask.

Every run is independent and deterministic, so the three ways give the same rows in the same
order: work goes out in chunks of cases that share the structural model
(:func:`vbi_twin.core.parametric.plan_chunks`, so that each worker assembles and factors the
matrices of a configuration once, through the ``build_model`` cache, and advances the cases
of a chunk together in one batched run, :func:`vbi_twin.core.parametric.run_chunk`), and the
results are put back by their position in the input.

The local pool forks the workers (where the platform has ``fork``) after compiling or loading
the numba kernels once in the parent (:mod:`vbi_twin.study.warm`), so that no worker compiles
them again; Dask workers
are separate interpreters and load the kernels themselves (from the numba on-disk cache when
``NUMBA_CACHE_DIR`` is warm, otherwise they compile, ~10-20 s each).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
from dataclasses import dataclass, field
import logging
import math
import multiprocessing
import os
import time
from typing import Any, Callable, Dict, List, Optional, Sequence

from vbi_twin.core.errors import ConfigError, VbiError
from vbi_twin.core.parametric import Case, CaseResult, plan_chunks, run_chunk, StudyPlan
from vbi_twin.core.parametric.spec import run_key
from vbi_twin.study.tables import read_csv, write_csv, write_history_csv  # noqa: F401
from vbi_twin.study.warm import needs_distress_kernels, warm_up
from vbi_twin.core.parametric.run import BATCH
from vbi_twin.study.cluster import dask_client

_LOG = logging.getLogger(__name__)

Progress = Optional[Callable[[int], None]]


class StudyRunError(VbiError):
    """The runs could not be executed (cluster unreachable, worker failure)."""


@dataclass
class RunInfo:
    """
    How a batch of cases was executed.

    Attributes
    ----------
    mode : str
        ``'serial'``, ``'processes'`` or ``'dask'``.
    workers : int
        Worker processes used (1 for serial).
    chunks : int
        Work chunks sent out.
    runs : int
        Cases run.
    wall_s : float
        Wall time of the whole batch, warm-up included (s).
    warm_up_s : float
        Time spent loading or compiling the kernels before the runs (s).
    studies : dict
        Per study name: ``runs`` (cases), ``distinct`` (the runs they need: cases with the
        same :func:`~vbi_twin.core.parametric.spec.run_key` share one, also across studies)
        and ``cpu_s`` (CPU seconds of the processes that ran them, from
        :attr:`CaseResult.cpu_s`); filled by :func:`execute`.

    """

    mode: str
    workers: int
    chunks: int
    runs: int
    wall_s: float
    warm_up_s: float
    studies: Dict[str, Dict[str, float]] = field(default_factory=dict)

    @property
    def runs_per_s(self) -> float:
        """Throughput (runs per second of wall time)."""
        return self.runs / self.wall_s if self.wall_s > 0 else math.inf


def single_threaded_blas() -> Any:
    """
    Return a context that limits BLAS (OpenBLAS) to one thread, if threadpoolctl is present.

    The runs are single-threaded numba loops on small banded systems; with several worker
    processes an idle, spinning OpenBLAS thread pool per process costs more than it gives
    (measured here: structure build 0.2 s -> 0.005 s, a case-study run 0.06 s -> 0.02 s).
    Every execution mode runs the cases under the same limit, so their numbers agree.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - declared in the study extra
        _LOG.warning('threadpoolctl is not installed: BLAS threads are not limited')
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api='blas')


class _WorkerConfigError(Exception):
    """A :class:`ConfigError` from a worker in a form that pickles (key, value, allowed)."""


def _run_chunk_guarded(cases: Sequence[Case]) -> List[CaseResult]:
    """Run a chunk of cases in this process; a ConfigError leaves it in a form that pickles."""
    try:
        return run_chunk(cases)
    except ConfigError as exc:  # its constructor signature does not survive pickling
        raise _WorkerConfigError(exc.key, exc.value, exc.allowed) from None


def run_chunk_single(cases: Sequence[Case]) -> List[CaseResult]:
    """Run a chunk of cases in this process with single-threaded BLAS (the Dask task)."""
    with single_threaded_blas():
        return _run_chunk_guarded(cases)


def _pool_worker_init() -> None:
    """Limit BLAS to one thread for the whole life of a pool worker (not once per chunk)."""
    single_threaded_blas()


def _unwrap(exc: BaseException) -> BaseException:
    if isinstance(exc, _WorkerConfigError):
        return ConfigError(*exc.args)
    return exc


def _fork_context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context('fork' if 'fork' in methods else None)


#: Follow-up work of a pool run: called with the results placed so far (None: not yet), it
#: returns tasks ``(key, function, args)`` for the pool; :func:`_run_pool` returns
#: ``{key: function(*args)}``.
Follow = Optional[Callable[[Sequence[Optional[CaseResult]]], List[tuple]]]


def run_cases(cases: Sequence[Case], jobs: int = 1, scheduler: Optional[str] = None,
              progress: Progress = None) -> tuple:
    """
    Run cases and return ``(results, info)``; ``results[i]`` belongs to ``cases[i]``.

    Parameters
    ----------
    cases : sequence of Case
        The runs.
    jobs : int
        Local worker processes; 1 runs in this process.  Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://127.0.0.1:8786``).
    progress : callable, optional
        Called with the number of cases finished each time a chunk completes.

    Raises
    ------
    ConfigError
        For ``jobs < 1``.
    StudyRunError
        When the Dask cluster cannot be reached.

    """
    results, info, _ = _checked(cases, jobs, scheduler, progress)
    return results, info


def _checked(cases: Sequence[Case], jobs: int, scheduler: Optional[str], progress: Progress,
             follow: Follow = None) -> tuple:
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError('--jobs', jobs, 'an integer >= 1')
    t0 = time.perf_counter()
    try:
        return _run_cases(list(cases), jobs, scheduler, progress, t0, follow)
    except _WorkerConfigError as exc:
        raise _unwrap(exc) from None


def _run_cases(cases: List[Case], jobs: int, scheduler: Optional[str], progress: Progress,
               t0: float, follow: Follow = None) -> tuple:
    extra: Dict[Any, Any] = {}
    if scheduler:
        results, workers, n_chunks, warm = _run_dask(cases, scheduler, progress)
        mode = 'dask'
    elif jobs > 1 and len(cases) > 1:
        results, n_chunks, warm, extra = _run_pool(cases, jobs, progress, follow)
        workers, mode = jobs, 'processes'
    else:
        warm = 0.0
        results, n_chunks, workers, mode = [], 0, 1, 'serial'
        with single_threaded_blas():
            for chunk in plan_chunks(cases, 1):
                n_chunks += 1
                for k in range(0, len(chunk), BATCH):
                    part = chunk[k:k + BATCH]
                    results.extend(zip(part, _run_chunk_guarded([cases[i] for i in part])))
                    if progress:
                        progress(len(part))
        results = [r for _, r in sorted(results, key=lambda p: p[0])]
    info = RunInfo(mode, workers, n_chunks, len(cases), time.perf_counter() - t0, warm)
    _LOG.info('%d runs, %s x %d, %d chunks, %.2f s (%.1f runs/s)', info.runs, mode, workers,
              n_chunks, info.wall_s, info.runs_per_s)
    return results, info, extra


def _place(cases: Sequence[Case], chunk: List[int], out: List[Optional[CaseResult]],
           got: List[CaseResult]) -> None:
    if len(got) != len(chunk):
        raise StudyRunError(f'a worker returned {len(got)} results for {len(chunk)} cases')
    for i, r in zip(chunk, got):
        out[i] = r


def _run_pool(cases: List[Case], jobs: int, progress: Progress, follow: Follow = None) -> tuple:
    """
    Run the chunks on ``jobs`` forked workers; return ``(results, chunks, warm-up s, extra)``.

    Chunks go out as workers free up (2 per worker in flight), so that the tasks of
    ``follow`` (e.g. a finished study's figures) run as soon as it returns them, beside the
    remaining chunks.
    """
    chunks = plan_chunks(cases, jobs)
    warm = warm_up(needs_distress_kernels(cases))  # the forked workers inherit them
    out: List[Optional[CaseResult]] = [None] * len(cases)
    queue = list(reversed(chunks))
    running: Dict[concurrent.futures.Future, Any] = {}
    extra: Dict[Any, Any] = {}
    with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=_fork_context(),
                                                initializer=_pool_worker_init) as ex:
        try:
            while queue or running:
                while queue and sum(isinstance(v, list) for v in running.values()) < 2 * jobs:
                    ch = queue.pop()
                    running[ex.submit(_run_chunk_guarded, [cases[i] for i in ch])] = ch
                done, _ = concurrent.futures.wait(
                    running, return_when=concurrent.futures.FIRST_COMPLETED)
                for fut in done:
                    what = running.pop(fut)
                    if not isinstance(what, list):      # a follow-up task
                        extra[what] = fut.result()
                        continue
                    _place(cases, what, out, fut.result())
                    if progress:
                        progress(len(what))
                    for key, fn, args in (follow(out) if follow else ()):
                        running[ex.submit(fn, *args)] = ('follow', key)
        except BaseException:
            for f in running:
                f.cancel()
            raise
    return out, len(chunks), warm, {k[1]: v for k, v in extra.items()}


def _run_dask(cases: List[Case], scheduler: str, progress: Progress) -> tuple:
    with dask_client(scheduler, StudyRunError) as (client, workers):
        from distributed import as_completed
        t0 = time.perf_counter()
        client.run(warm_up, needs_distress_kernels(cases))
        warm = time.perf_counter() - t0
        chunks = plan_chunks(cases, workers)
        futs = client.map(run_chunk_single, [[cases[i] for i in ch] for ch in chunks],
                          pure=False)
        index = {f.key: ch for f, ch in zip(futs, chunks)}
        out: List[Optional[CaseResult]] = [None] * len(cases)
        for fut in as_completed(futs, loop=client.loop):
            if progress:
                progress(len(index[fut.key]))
        for ch, got in zip(chunks, client.gather(futs)):
            _place(cases, ch, out, got)
        return out, workers, len(chunks), warm


# --------------------------------------------------------------------------- whole studies

@dataclass
class StudyRun:
    """
    A study with its results.

    Attributes
    ----------
    plan : StudyPlan
        What was run.
    results : list of CaseResult
        One per case of the plan, in plan order.
    finished : object
        What the ``finish`` of :func:`execute` returned for the study (None without).

    """

    plan: StudyPlan
    results: List[CaseResult]
    finished: Any = None

    @property
    def rows(self) -> List[Dict[str, Any]]:
        """Return the CSV rows: grid cases only, in plan order."""
        return [r.row for c, r in zip(self.plan.cases, self.results) if not c.history]

    @property
    def histories(self) -> List[tuple]:
        """Return ``(case, history)`` of the history runs."""
        return [(c, r.history) for c, r in zip(self.plan.cases, self.results) if c.history]


def execute(plans: Sequence[StudyPlan], jobs: int = 1, scheduler: Optional[str] = None,
            progress: Progress = None,
            finish: Optional[Callable[[StudyRun], Any]] = None) -> tuple:
    """
    Run several studies as one batch (one pool); return ``([StudyRun], RunInfo)``.

    ``finish`` (a module-level function, for the pool) is called with each study once its
    runs are done, its value kept in :attr:`StudyRun.finished`: on the local pool's workers
    beside the remaining runs, else in this process after the runs.
    """
    bounds, k = [], 0
    for p in plans:
        bounds.append((k, k + len(p.cases)))
        k += len(p.cases)
    sent: set = set()

    def follow(out: Sequence[Optional[CaseResult]]) -> List[tuple]:
        tasks = []
        for n, (a, b) in enumerate(bounds):
            if n not in sent and all(r is not None for r in out[a:b]):
                sent.add(n)
                tasks.append((n, finish, (StudyRun(plans[n], list(out[a:b])),)))
        return tasks

    flat = [c for p in plans for c in p.cases]
    results, info, extra = _checked(flat, jobs, scheduler, progress,
                                    follow if finish is not None else None)
    runs = []
    for n, (p, (a, b)) in enumerate(zip(plans, bounds)):
        run = StudyRun(p, results[a:b])
        if finish is not None:
            run.finished = extra[n] if n in extra else finish(run)
        runs.append(run)
        entry = info.studies.setdefault(p.spec.name, {'runs': 0, 'distinct': 0, 'cpu_s': 0.0})
        entry['runs'] += len(p.cases)
        entry['distinct'] += len({run_key(c) for c in p.cases})
        entry['cpu_s'] += sum(r.cpu_s for r in run.results)
    return runs, info


def default_jobs() -> int:
    """Local worker processes by default: the usable CPUs."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)
