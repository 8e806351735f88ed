"""
Loading or compiling the numba kernels of the studies once, before the runs.

The local pool forks its workers after :func:`warm_up`, so that no worker compiles a kernel:
the one-by-one loops of every coupling and the quasi-static reference, the batched loop
(:func:`vbi_twin.core.batch.simulate_group`) and, when a case needs them, the kernels of wheels
on tyres and tensionless slabs.  With a warm on-disk cache (``NUMBA_CACHE_DIR``) this loads
them in about a second; a cold one compiles them in a minute or two of one core.  A forked
helper compiling some of them alongside gains no wall time: the loops share most of their
callees, which both processes would compile.
"""

from __future__ import annotations

import time
from typing import Callable, Dict, Sequence, Tuple

from vbi_twin.core.parametric import Case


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


def _parts(distress: bool) -> Parts:
    """Return the warm-up parts: every loop a study's run may take."""
    return (_one_by_one, _batched) + ((_distress,) if distress else ())


def _run(parts: Sequence[Callable[[], None]]) -> None:
    from vbi_twin.study.runner import single_threaded_blas
    with single_threaded_blas():
        for part in parts:
            part()


def warm_up(distress: bool = False) -> float:
    """
    Compile (or load from the numba cache) the kernels of the studies here; return seconds.

    ``distress`` adds the kernels of wheels on tyres and tensionless slabs.
    """
    t0 = time.perf_counter()
    _run(_parts(distress))
    return time.perf_counter() - t0
