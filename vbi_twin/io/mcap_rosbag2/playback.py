"""Timing of a replay: wall-clock offsets of recorded messages."""

from __future__ import annotations

from typing import Iterable, Iterator, Optional, Tuple

from vbi_twin.io.mcap_rosbag2.reader import RecordedMessage


def playback_schedule(messages: Iterable[RecordedMessage], rate: float = 1.0,
                      start_s: float = 0.0) -> Iterator[Tuple[float, RecordedMessage]]:
    """
    Pair each message with its wall-clock offset (s) from the start of a replay.

    Parameters
    ----------
    messages : iterable of RecordedMessage
        In log-time order (as :meth:`Recording.messages` gives them).
    rate : float
        Replay speed factor (2 = twice as fast).
    start_s : float
        Skip the first ``start_s`` seconds (log time) of the recording.

    Yields
    ------
    (offset_s, message)
        ``offset_s = (log_time - t_first - start_s) / rate``; a replayer sleeps until
        ``t0 + offset_s`` and publishes ``message.data``.

    """
    if not rate > 0.0:
        raise ValueError(f'rate {rate!r}: expected > 0')
    t0: Optional[int] = None
    skip = int(round(start_s * 1e9))
    for m in messages:
        if t0 is None:
            t0 = m.log_time_ns
        dt = m.log_time_ns - t0 - skip
        if dt < 0:
            continue
        yield dt / 1e9 / rate, m
