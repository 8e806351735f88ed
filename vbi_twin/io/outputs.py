"""
Checks of an output file path before any work is done.

A command that writes a file (``to-rrd OUT.rrd``, ``view --rrd``, ``replay --record``,
``recover FIXED.mcap``) calls :func:`check_output` first, so that a path that cannot be
written, or that is one of the command's inputs, is refused with one line before anything is
read, simulated or overwritten.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Union

from vbi_twin.core.errors import VbiError

PathLike = Union[str, 'os.PathLike[str]']


class OutputPathError(VbiError, ValueError):
    """An output path is a directory, cannot be created or written, or is an input file."""


def same_file(a: PathLike, b: PathLike) -> bool:
    """
    Tell whether ``a`` and ``b`` name the same file.

    Resolved paths are compared (relative paths, ``..`` and symbolic links); when both exist,
    :func:`os.path.samefile` also catches hard links and other aliases.
    """
    pa, pb = Path(a), Path(b)
    try:
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
    except OSError:
        pass
    return os.path.realpath(pa) == os.path.realpath(pb)


def check_output(path: PathLike, inputs: Iterable[PathLike] = ()) -> Path:
    """
    Check that ``path`` can be written as a new or replaced file and is none of ``inputs``.

    Missing parent directories are created (as the writers do).  An existing file is opened
    for appending and closed, unchanged; a missing one is created and removed again.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputPathError
        ``cannot write PATH: it is the input file INPUT``, ``cannot write PATH: it is a
        directory`` or ``cannot write PATH: REASON`` (the operating system's reason).

    """
    p = Path(path)
    for item in inputs:
        if same_file(p, item):
            raise OutputPathError(f'cannot write {p}: it is the input file {item}')
    if p.is_dir():
        raise OutputPathError(f'cannot write {p}: it is a directory')
    if str(path).endswith(('/', os.sep)):
        raise OutputPathError(f'cannot write {p}: the path names a directory, not a file')
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise OutputPathError(f'cannot write {p}: {parent} is not a directory')
    try:
        if p.exists():
            with open(p, 'ab'):
                pass
        else:
            p.parent.mkdir(parents=True, exist_ok=True)
            with open(p, 'xb'):
                pass
            p.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise OutputPathError(f'cannot write {p}: {reason}') from None
    return p


__all__ = ['OutputPathError', 'check_output', 'same_file']
