"""
Loading or compiling the numba kernels of the studies once, before the runs.

The local pool forks its workers after :func:`warm_up`, so that no worker compiles a kernel:
the one-by-one loops of every coupling and the quasi-static reference, the batched loop
(:func:`vbi_twin.core.batch.simulate_group`) and, when a case needs them, the kernels of wheels
on tyres and tensionless slabs.  With a warm on-disk cache (``NUMBA_CACHE_DIR``) this loads
them in about a second.  With a cold one, compiling takes a minute or two of one core; then a
forked helper process compiles the batched and distress kernels into the cache while this
process compiles the others, and this process loads the helper's from the cache afterwards.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from pathlib import Path
import time
from typing import Callable, Dict, Sequence, Tuple

from vbi_twin.core.parametric import Case

_LOG = logging.getLogger(__name__)


def needs_distress_kernels(cases: Sequence[Case]) -> bool:
    """Whether some case has wheels on tyres or a tensionless slab (kernels of their own)."""
    from vbi_twin.core.parametric import any_tyres
    return any(any_tyres(c.config) or c.config.soil_of(1).tensionless
               or c.config.soil_of(2).tensionless for c in cases)


def _tiny(overrides: Dict[str, object]):
    """Return the model of a small corridor (4 deck and 2 slab elements, no free vibration)."""
    from vbi_twin.core.config import VbiConfig, with_overrides
    from vbi_twin.core.model import build_model
    return build_model(with_overrides(VbiConfig(), dict({
        'deck.n_elements': 4, 'slab.n_elements': 2, 'solver.free_vibration': 0.0}, **overrides)))


def _one_by_one() -> None:
    """Compile the one-by-one loops of every coupling, the steppers, the quasi-static."""
    from vbi_twin.core.model import build_model
    from vbi_twin.core.simulate import warm_up as warm_kernels
    from vbi_twin.core.validation import yang_config
    warm_kernels(build_model(yang_config('sprung_mass', n_elements=2, free_vibration=0.0)))


def _distress() -> None:
    """Compile the loops of wheels on tyres on tensionless slabs."""
    from vbi_twin.core.simulate import warm_up as warm_kernels
    warm_kernels(_tiny({'soil.tensionless': True, 'solver.tyres': True}))


def _batched() -> None:
    """Compile the batched loop: two crossings of one structure at different speeds."""
    from vbi_twin.core.batch import simulate_group
    simulate_group([_tiny({}), _tiny({'vehicles.0.speed': 30.0})])


Parts = Tuple[Callable[[], None], ...]


def _parts(distress: bool) -> Tuple[Parts, Parts]:
    """Return the warm-up parts of this process and those a helper may compile beside it."""
    return (_one_by_one,), ((_distress, _batched) if distress else (_batched,))


def cache_is_cold() -> bool:
    """
    Whether numba's on-disk cache lacks the kernels of this source tree (they would compile).

    Tells by the index file of the batched loop (numba keeps one per function and source
    file), else by any index file in the cache directory of these kernels' sources.
    """
    from vbi_twin.core import jit
    if not jit.ENABLED:
        return False
    from vbi_twin.core.kernels import batched
    try:
        return not os.path.exists(batched._run._cache._cache_file._index_path)
    except AttributeError:      # another numba: any index of these kernels' sources
        root = Path(jit.cache_dir())
        return not root.is_dir() or next(root.rglob('*.nbi'), None) is None


def _run(parts: Sequence[Callable[[], None]]) -> None:
    from vbi_twin.study.runner import single_threaded_blas
    with single_threaded_blas():
        for part in parts:
            part()


def warm_up(distress: bool = False, helper: bool = True) -> float:
    """
    Compile (or load from the numba cache) the kernels of the studies here; return seconds.

    Parameters
    ----------
    distress : bool
        Also the kernels of wheels on tyres and tensionless slabs.
    helper : bool
        On a cold cache (:func:`cache_is_cold`) where processes fork (and this one is not a
        daemon), let a forked helper compile part of the kernels into the cache meanwhile.

    """
    t0 = time.perf_counter()
    mine, others = _parts(distress)
    proc = None
    if (helper and 'fork' in multiprocessing.get_all_start_methods()
            and not multiprocessing.current_process().daemon and cache_is_cold()):
        proc = multiprocessing.get_context('fork').Process(target=_run, args=(others,),
                                                           name='vbi-warm-up', daemon=True)
        proc.start()
        _LOG.info('cold kernel cache: compiling in two processes')
    _run(mine)
    if proc is not None:
        proc.join()
        if proc.exitcode != 0:
            _LOG.warning('the warm-up helper failed (exit %s): compiling here', proc.exitcode)
    _run(others)                # from the helper's cache entries, or compiled here
    return time.perf_counter() - t0
