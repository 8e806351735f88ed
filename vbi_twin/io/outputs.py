"""
Checks of output paths before any work is done: the one home of them.

A command that writes a file (``to-rrd OUT.rrd``, ``view --rrd``, ``replay --record``,
``recover FIXED.mcap``) calls :func:`check_output` first, so that a path that cannot be
written, or that is one of the command's inputs, is refused with one line before anything is
read, simulated or overwritten; a command that writes into a directory (``--out DIR`` of
``crossing``, ``study``, ``traffic``, ``launch``) calls :func:`check_output_dir`.
"""

from __future__ import annotations

import os
from pathlib import Path
import tempfile
from typing import Iterable, Sequence, Union

from vbi_twin.core.errors import ConfigError, VbiError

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


def check_output_dir(option: str, path: PathLike, files: Sequence[str] = ()) -> Path:
    """
    Make sure ``path`` is a directory this process can write into, before any work is done.

    The directory (and its parents) is created if missing; ``files`` are the names the command
    will write in it, which must not be taken by something that is no file.

    Returns
    -------
    Path
        The directory.

    Raises
    ------
    ConfigError
        Naming ``option`` and the path: an existing file, a place that cannot be created or
        written to, or one of ``files`` taken by a directory.

    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(option, str(path), 'a directory (this is an existing file)')
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(option, str(path), f'a writable directory ({reason})') from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError(option, str(path), 'a writable directory (permission denied)')
    for name in files:
        if (out / name).exists() and not (out / name).is_file():
            raise ConfigError(option, str(path), f'a directory where {name} can be written '
                                                 f'({out / name} is no file)')
    return out


__all__ = ['OutputPathError', 'check_output', 'check_output_dir', 'same_file']
