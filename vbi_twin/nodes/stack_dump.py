"""
A node's Python stacks on request: ``kill -USR1 <pid>`` prints those of all its threads.

Every node process registers :mod:`faulthandler` for :data:`STACK_SIGNAL` on its stderr (under
``vbi-twin launch``, the launcher's stderr: the nodes' log).  The stacks are written from the
signal handler itself, in C, so they come even when the main thread is blocked in a call into
DDS or holds the GIL; the node then goes on as before.  The launcher asks a node it finds hung
for them before stopping it (:func:`vbi_twin.commands.launch_supervise.ask_stacks`).

This module imports neither rclpy nor numpy: the launcher reads :data:`STACK_SIGNAL` here.
"""

from __future__ import annotations

import faulthandler
import signal
import sys
from typing import IO, Optional

#: The signal on which a node writes its threads' Python stacks to its stderr.
STACK_SIGNAL = getattr(signal, 'SIGUSR1', None)


def enable_stack_dump(file: Optional[IO] = None) -> bool:
    """
    Write all threads' Python stacks to ``file`` (default stderr) on :data:`STACK_SIGNAL`.

    Returns
    -------
    bool
        Whether the handler is registered (not where there is no SIGUSR1, or when ``file``
        has no file descriptor, as under some test harnesses).

    """
    if STACK_SIGNAL is None:
        return False
    try:
        faulthandler.register(STACK_SIGNAL, file=file or sys.stderr, all_threads=True)
    except (AttributeError, OSError, RuntimeError, ValueError):
        return False
    return True
