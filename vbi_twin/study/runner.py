"""
Run the cases of the studies: in this process, in a local process pool, or on Dask.

Every run is independent and deterministic, so the three ways give the same rows in the same
order: work goes out in chunks of cases that share the structural model
(:func:`vbi_twin.core.parametric.plan_chunks`, so that each worker assembles and factors the
matrices of a configuration once, through the ``build_model`` cache, and advances the cases
of a chunk together in one batched run, :func:`vbi_twin.core.parametric.run_chunk`), and the
results are put back by their position in the input.

The local pool forks the workers (where the platform has ``fork``) after compiling or loading
the numba kernels once in the parent, so that no worker compiles them again; Dask workers
are separate interpreters and load the kernels themselves (from the numba on-disk cache when
``NUMBA_CACHE_DIR`` is warm, otherwise they compile, ~10-20 s each).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import csv
from dataclasses import dataclass, field
import logging
import math
import multiprocessing
import os
from pathlib import Path
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

import numpy as np

from vbi_twin.core.errors import ConfigError, VbiError
from vbi_twin.core.parametric import Case, CaseResult, plan_chunks, run_chunk, StudyPlan
from vbi_twin.core.parametric.spec import run_key
from vbi_twin.core.parametric.run import BATCH

_LOG = logging.getLogger(__name__)

Progress = Optional[Callable[[int], None]]

#: Seconds to wait for a Dask scheduler before giving up.
DASK_CONNECT_TIMEOUT_S = 20.0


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


def needs_distress_kernels(cases: Sequence[Case]) -> bool:
    """Whether some case has wheels on tyres or a tensionless slab (kernels of their own)."""
    from vbi_twin.core.parametric import any_tyres
    return any(any_tyres(c.config) or c.config.soil_of(1).tensionless
               or c.config.soil_of(2).tensionless for c in cases)


def warm_up(distress: bool = False) -> float:
    """
    Compile (or load from the numba cache) the kernels in this process; return seconds.

    ``distress`` adds the kernels of wheels on tyres and of tensionless slabs (a small
    corridor with both), so that forked workers do not each compile them.
    """
    from vbi_twin.core.config import VbiConfig, with_overrides
    from vbi_twin.core.model import build_model
    from vbi_twin.core.simulate import warm_up as warm_kernels
    from vbi_twin.core.validation import yang_config
    t0 = time.perf_counter()
    with single_threaded_blas():
        warm_kernels(build_model(yang_config('sprung_mass', n_elements=2, free_vibration=0.0)))
        if distress:
            cfg = with_overrides(VbiConfig(), {
                'deck.n_elements': 4, 'slab.n_elements': 2, 'soil.tensionless': True,
                'solver.tyres': True, 'solver.free_vibration': 0.0})
            warm_kernels(build_model(cfg))
    return time.perf_counter() - t0


def _fork_context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context('fork' if 'fork' in methods else None)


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
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError('--jobs', jobs, 'an integer >= 1')
    t0 = time.perf_counter()
    cases = list(cases)
    try:
        return _run_cases(cases, jobs, scheduler, progress, t0)
    except _WorkerConfigError as exc:
        raise _unwrap(exc) from None


def _run_cases(cases: List[Case], jobs: int, scheduler: Optional[str], progress: Progress,
               t0: float) -> tuple:
    if scheduler:
        results, workers, n_chunks, warm = _run_dask(cases, scheduler, progress)
        mode = 'dask'
    elif jobs > 1 and len(cases) > 1:
        results, n_chunks, warm = _run_pool(cases, jobs, progress)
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
    return results, info


def _place(cases: Sequence[Case], chunk: List[int], out: List[Optional[CaseResult]],
           got: List[CaseResult]) -> None:
    if len(got) != len(chunk):
        raise StudyRunError(f'a worker returned {len(got)} results for {len(chunk)} cases')
    for i, r in zip(chunk, got):
        out[i] = r


def _run_pool(cases: List[Case], jobs: int, progress: Progress) -> tuple:
    chunks = plan_chunks(cases, jobs)
    warm = warm_up(needs_distress_kernels(cases))  # the forked workers inherit them
    out: List[Optional[CaseResult]] = [None] * len(cases)
    with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=_fork_context(),
                                                initializer=_pool_worker_init) as ex:
        futs = {ex.submit(_run_chunk_guarded, [cases[i] for i in ch]): ch for ch in chunks}
        try:
            for fut in concurrent.futures.as_completed(futs):
                _place(cases, futs[fut], out, fut.result())
                if progress:
                    progress(len(futs[fut]))
        except BaseException:
            for f in futs:
                f.cancel()
            raise
    return out, len(chunks), warm


def _run_dask(cases: List[Case], scheduler: str, progress: Progress) -> tuple:
    try:
        from distributed import as_completed, Client
    except ImportError:  # pragma: no cover - declared in the study extra
        raise ConfigError('--scheduler', scheduler,
                          'dask.distributed installed (pip install -e .[study])') from None
    try:
        client = Client(scheduler, timeout=f'{DASK_CONNECT_TIMEOUT_S}s', set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise StudyRunError(f'cannot reach the Dask scheduler at {scheduler}: {exc}') from None
    try:
        workers = max(1, len(client.scheduler_info().get('workers', {})))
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
    finally:
        client.close()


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

    """

    plan: StudyPlan
    results: List[CaseResult]

    @property
    def rows(self) -> List[Dict[str, Any]]:
        """Return the CSV rows: grid cases only, in plan order."""
        return [r.row for c, r in zip(self.plan.cases, self.results) if not c.history]

    @property
    def histories(self) -> List[tuple]:
        """Return ``(case, history)`` of the history runs."""
        return [(c, r.history) for c, r in zip(self.plan.cases, self.results) if c.history]


def execute(plans: Sequence[StudyPlan], jobs: int = 1, scheduler: Optional[str] = None,
            progress: Progress = None) -> tuple:
    """Run several studies as one batch (one pool); return ``([StudyRun], RunInfo)``."""
    flat = [c for p in plans for c in p.cases]
    results, info = run_cases(flat, jobs, scheduler, progress)
    out, k = [], 0
    for p in plans:
        got = results[k:k + len(p.cases)]
        out.append(StudyRun(p, got))
        k += len(p.cases)
        entry = info.studies.setdefault(p.spec.name, {'runs': 0, 'distinct': 0, 'cpu_s': 0.0})
        entry['runs'] += len(p.cases)
        entry['distinct'] += len({run_key(c) for c in p.cases})
        entry['cpu_s'] += sum(r.cpu_s for r in got)
    return out, info


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def write_csv(path: Union[str, Path], rows: Sequence[Dict[str, Any]]) -> Path:
    """Write rows (columns in order of first appearance; floats at full precision)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fields: List[str] = []
    for r in rows:
        for k in r:
            if k not in fields:
                fields.append(k)
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh, lineterminator='\n')
        w.writerow(fields)
        for r in rows:
            w.writerow([_fmt(r.get(k, '')) for k in fields])
    return path


def _parse(text: str) -> Any:
    if text in ('true', 'false'):
        return text == 'true'
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_csv(path: Union[str, Path]) -> List[Dict[str, Any]]:
    """Read a CSV written by :func:`write_csv` back into typed rows."""
    with open(path, newline='') as fh:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def write_history_csv(path: Union[str, Path], run: StudyRun) -> Optional[Path]:
    """
    Write the history runs of a study: ``t_s`` and per value the slab 1 and deck midspans.

    Columns ``slab1_mid_m@VALUE``, ``deck_mid_m@VALUE``, ``deck_mid_static_m@VALUE`` (m, up +);
    histories of different lengths are padded with empty cells.
    """
    hist = run.histories
    if not hist:
        return None
    n = max(len(h['t']) for _, h in hist)
    longest = max(hist, key=lambda ch: len(ch[1]['t']))[1]['t']
    cols = {'t_s': longest}
    for c, h in hist:
        for k in ('slab1_mid', 'deck_mid', 'deck_mid_static'):
            cols[f'{k}_m@{c.value:g}'] = h[k]
    path = Path(path)
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh, lineterminator='\n')
        w.writerow(list(cols))
        for i in range(n):
            w.writerow([repr(float(v[i])) if i < len(v) else '' for v in cols.values()])
    return path


def default_jobs() -> int:
    """Local worker processes by default: the usable CPUs."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)
