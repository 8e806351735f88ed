"""The rerun viewer binary, its usage-data switch, its gRPC server, and the sink's error."""

from __future__ import annotations

import logging
import os
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import time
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


def start_grpc_server(port: int, memory_limit: str = '1GiB',
                      startup_timeout_s: float = 20.0) -> subprocess.Popen:
    """
    Start ``rerun --serve-grpc --bind 127.0.0.1 --port port`` and wait until it listens.

    The server runs in its own process group (:func:`stop_server` ends it).

    Raises
    ------
    RerunSinkError
        The port is taken, the server exits at start or does not listen in time.

    """
    exe = rerun_binary()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        if s.connect_ex(('127.0.0.1', port)) == 0:
            raise RerunSinkError(f'port {port} on 127.0.0.1 is already in use')
    disable_viewer_analytics(exe)
    cmd = [str(exe), '--serve-grpc', '--bind', '127.0.0.1', '--port', str(port),
           '--server-memory-limit', memory_limit]
    server = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + startup_timeout_s
    while time.monotonic() < deadline:
        if server.poll() is not None:
            err = server.stderr.read().decode('utf-8', 'replace') if server.stderr else ''
            raise RerunSinkError(f'rerun server exited at start: {err.strip()[-500:]}')
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            if s.connect_ex(('127.0.0.1', port)) == 0:
                return server
        time.sleep(0.05)
    stop_server(server)
    raise RerunSinkError(f'rerun server did not listen on 127.0.0.1:{port} within '
                         f'{startup_timeout_s:g} s')


def stop_server(server: subprocess.Popen) -> None:
    """End a server of :func:`start_grpc_server` (its process group: SIGTERM, then SIGKILL)."""
    try:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=5.0)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait(timeout=5.0)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
