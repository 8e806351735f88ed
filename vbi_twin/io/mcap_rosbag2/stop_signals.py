"""Finishing a recording on SIGINT/SIGTERM for a process that owns its writer."""

from __future__ import annotations

import signal
from typing import Any, Callable, Sequence

from vbi_twin.io.mcap_rosbag2.writer import Rosbag2McapWriter


def close_on_signals(writer: Rosbag2McapWriter,
                     signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)
                     ) -> Callable[[], None]:
    """
    Finish ``writer`` on SIGINT/SIGTERM, then let the previous handler act.

    For a process that owns a writer and no other signal handling (a ROS node closes its
    writer in its own shutdown path instead).  The previous handler runs after the file is
    finished: the default SIGINT handler raises KeyboardInterrupt; for the default SIGTERM
    action the process exits with status 128 + 15.  A signal the process ignores (SIG_IGN,
    e.g. SIGINT in a job a shell started in the background) stays ignored and the writer goes
    on.  Call from the main thread.  Returns a function that restores the previous handlers.
    """
    previous = {}

    def act(signum: int, frame: Any) -> None:
        try:
            writer.close()
        finally:
            prev = previous.get(signum)
            if callable(prev):
                prev(signum, frame)
            elif prev != signal.SIG_IGN:
                raise SystemExit(128 + signum)

    def handler(signum: int, frame: Any) -> None:
        if getattr(writer, '_busy', False):     # inside write(): finish the message first
            writer._deferred = lambda: act(signum, frame)
            return
        act(signum, frame)

    for s in signals:
        prev = signal.getsignal(s)
        if prev == signal.SIG_IGN:
            continue        # closing the file and writing on would fail the writer
        previous[s] = prev
        signal.signal(s, handler)

    def restore() -> None:
        for s, prev in previous.items():
            signal.signal(s, prev)

    return restore
