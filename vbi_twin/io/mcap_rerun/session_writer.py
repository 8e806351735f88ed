"""A session file of the twin topics from an in-process run, positions and forces only."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Sequence, Tuple, Union

from vbi_twin import topics as T

#: Types of the topics every session written by :func:`write_session_mcap` holds.
SESSION_TOPICS = {topic: T.topic_type(topic) for topic in (
    T.CLOCK, T.AXLES, T.SURFACE, T.MIDSPAN, *(T.shape_topic(s) for s in T.STRUCTURES),
    T.IMPACT, T.IMPACT_CROSSING, T.DIAGNOSTICS)}


def write_session_mcap(path: Union[str, Path], result: Any, model: Any, *,
                       repeats: int = 1, shape_rate_hz: float = 50.0,
                       epoch_s: float = 1.7e9,
                       extra: Sequence[Tuple[str, str, float, Dict[str, Any]]] = (),
                       **writer_kwargs: Any) -> Dict[str, int]:
    """
    Write an MCAP session of the twin topics from an in-process run, without axle velocities.

    The session of :func:`~vbi_twin.io.resimulate.write_twin_session` (``result`` with
    snapshots at every step) with ``/vbi/axles`` holding positions and contact forces only,
    shapes at ``shape_rate_hz``, log times ``epoch_s`` + sim time; the crossing repeated
    ``repeats`` times back to back; ``extra`` adds messages ``(topic, type, t, fields)`` of
    other topics.  Returns the messages written per topic.
    """
    from vbi_twin.io.resimulate.twin_session import write_twin_session
    return write_twin_session(path, model, result, log_start_ns=int(round(epoch_s * 1e9)),
                              shape_period=1.0 / float(shape_rate_hz), axle_velocities=False,
                              repeats=repeats, extra=extra, **writer_kwargs)
