"""
Optional numba compilation of the per-step kernels.

The kernels in :mod:`vbi_twin.core.kernels` are plain Python on numpy arrays.  When numba is
importable and ``VBI_TWIN_NO_JIT`` is not set to ``1``, they are compiled with
``numba.njit(cache=True)``; otherwise they run as the pure-Python reference path, which gives
the same numbers to round-off.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path
from types import ModuleType
from typing import Callable, Optional

_LOG = logging.getLogger(__name__)

ENABLED = os.environ.get('VBI_TWIN_NO_JIT', '0') != '1'
if ENABLED:
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a declared dependency
        _LOG.warning('numba is not installed: the kernels run as pure Python (slow)')
        ENABLED = False


#: What marks a source file whose code is compiled into the kernels.
_KERNEL_MARKS = (b'@kernel', b'@intrinsic')


def kernel_sources_digest(root: Optional[Path] = None) -> str:
    """
    Return a digest (12 hex digits) of the sources of every module that defines kernels.

    A module defines kernels when it holds a :func:`kernel` or a numba extension compiled
    into them (``@intrinsic``, as :mod:`vbi_twin.core.kernels.borrow`).

    ``root`` is the tree searched (default :mod:`vbi_twin.core`).

    numba's on-disk cache checks only the source file of the compiled function, not those of
    the kernels it calls in other files; a cache directory per digest keeps a kernel from
    running its callees' old code after an update.
    """
    root = Path(__file__).resolve().parent if root is None else Path(root)
    digest = hashlib.sha1()
    for path in sorted(root.rglob('*.py')):
        text = path.read_bytes()
        if any(mark in text for mark in _KERNEL_MARKS):
            digest.update(path.relative_to(root).as_posix().encode() + b'\0' + text)
    return digest.hexdigest()[:12]


def cache_dir(base: Optional[str] = None) -> str:
    """
    Return the directory of the compiled kernels: ``<base>/<digest>``.

    ``base`` defaults to ``NUMBA_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/vbi_twin/numba``
    (``~/.cache/vbi_twin/numba``).
    """
    if not base:
        base = os.environ.get('NUMBA_CACHE_DIR') or os.path.join(
            os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache'),
            'vbi_twin', 'numba')
    return os.path.join(base, kernel_sources_digest())


if ENABLED:
    numba.config.CACHE_DIR = cache_dir()


def kernel(fn: Optional[Callable] = None, *, inline: bool = False) -> Callable:
    """
    Compile ``fn`` with numba when enabled, else return it unchanged.

    ``@kernel(inline=True)`` has numba inline the function into its compiled callers (its
    body becomes part of theirs: no call, no passing of array structures), for small
    kernels called in the innermost loops.
    """
    if fn is None:
        return lambda f: kernel(f, inline=inline)
    if not ENABLED:
        return fn
    if inline:
        return numba.njit(cache=True, nogil=True, inline='always')(fn)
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
