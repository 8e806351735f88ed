"""The rerun viewer binary, its usage-data switch, and the sink's error."""

from __future__ import annotations

import logging
from pathlib import Path
import shutil
import subprocess
from typing import Mapping, Optional

from vbi_twin.core.errors import VbiError

_LOG = logging.getLogger(__name__)


class RerunSinkError(VbiError):
    """A rerun destination cannot be opened (viewer binary missing, port busy, ...)."""


def rerun_binary() -> Path:
    """
    Path of the viewer binary shipped in the rerun-sdk wheel (``rerun_cli/rerun``).

    Raises
    ------
    RerunSinkError
        The binary is not installed.

    """
    try:
        import rerun_cli
        p = Path(rerun_cli.__file__).parent / 'rerun'
        if p.is_file():
            return p
    except ImportError:
        pass
    found = shutil.which('rerun')
    if found:
        return Path(found)
    raise RerunSinkError('the rerun viewer binary is not installed (pip install rerun-sdk)')


def disable_viewer_analytics(binary: Optional[Path] = None,
                             env: Optional[Mapping[str, str]] = None) -> bool:
    """
    Run ``rerun analytics disable`` (the viewer's documented opt-out; idempotent).

    It writes ``analytics.json`` in the rerun config directory (``$XDG_CONFIG_HOME/rerun``,
    default ``~/.config/rerun``) of ``env``.  Returns True when the command succeeded.
    """
    try:
        exe = binary or rerun_binary()
        r = subprocess.run([str(exe), 'analytics', 'disable'], capture_output=True, text=True,
                           timeout=30, env=dict(env) if env is not None else None, check=False)
    except (RerunSinkError, OSError, subprocess.TimeoutExpired) as exc:
        _LOG.warning('could not disable rerun analytics: %s', exc)
        return False
    if r.returncode != 0:
        _LOG.warning('rerun analytics disable failed: %s', (r.stderr or r.stdout).strip())
    return r.returncode == 0
