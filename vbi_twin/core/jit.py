"""
Optional numba compilation of the per-step kernels.

The kernels in :mod:`vbi_twin.core.kernels` are plain Python on numpy arrays.  When numba is
importable and ``VBI_TWIN_NO_JIT`` is not set to ``1``, they are compiled with
``numba.njit(cache=True)``; otherwise they run as the pure-Python reference path, which gives
the same numbers to round-off.
"""

from __future__ import annotations

import logging
import os
from types import ModuleType
from typing import Callable

_LOG = logging.getLogger(__name__)

ENABLED = os.environ.get('VBI_TWIN_NO_JIT', '0') != '1'
if ENABLED:
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a declared dependency
        _LOG.warning('numba is not installed: the kernels run as pure Python (slow)')
        ENABLED = False


def kernel(fn: Callable) -> Callable:
    """Compile ``fn`` with numba when enabled, else return it unchanged."""
    if not ENABLED:
        return fn
    return numba.njit(cache=True, nogil=True)(fn)


def compile_misses(*modules: ModuleType) -> int:
    """
    Kernel signatures of ``modules`` that numba compiled in this process (not from its cache).

    The kernels of a package are those of its modules, each counted once.  0 when numba is
    off.  Compare the count before and after a first call to tell whether the call compiled
    kernels (seconds) or loaded them from the on-disk cache (milliseconds).
    """
    total = 0
    for module in modules:
        for obj in vars(module).values():
            if isinstance(obj, ModuleType):
                if obj.__name__.startswith(module.__name__ + '.'):  # a module of the package
                    total += compile_misses(obj)
                continue
            misses = getattr(getattr(obj, 'stats', None), 'cache_misses', None)
            if misses is not None and getattr(obj, '__module__', None) == module.__name__:
                total += sum(misses.values())
    return total
