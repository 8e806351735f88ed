"""
The live twin in Foxglove without ROS on the viewer's side: a WebSocket server on 127.0.0.1.

:class:`FoxgloveForwarder` subscribes raw (the CDR bytes as they arrive) to the twin's topics on
a node's graph and logs each message, unchanged, on a Foxglove SDK channel of the same name with
message encoding ``cdr`` and the ``ros2msg`` schema of its type (the concatenated ``.msg``
definitions rosbag2 stores, :class:`~vbi_twin.io.mcap_rosbag2.definitions.DefinitionResolver`);
the Foxglove app connected to ``ws://127.0.0.1:PORT`` decodes them as it decodes a ROS 2
recording.  The log time is the receive time (system clock, ns), as in a recording.

A viewer must not hold the twin back: the per-step and decimated topics are read best effort
(a best-effort reader matches a reliable writer and never flow-controls it), the latched and
result topics reliable and transient local (a viewer that connects late gets the run's state
and the crossings so far).  Reading ``/vbi/markers``, ``/vbi/midspan``, ``/vbi/axles`` and
``/vbi/sensors`` makes the nodes publish them while the forwarder runs.

The SDK (``foxglove-sdk`` on PyPI, the ``foxglove`` extra of ``setup.py``) is imported only here.
"""

from __future__ import annotations

import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from vbi_twin import topics as tp
from vbi_twin.qos import OFFERED_QOS, QosSpec
from vbi_twin.io.mcap_rosbag2.definitions import default_resolver
from vbi_twin.io.ros_record import message_class, twin_topics

#: History of the best-effort viewer subscriptions.
VIEW_DEPTH = 100


def viewer_topics(vehicles: Sequence[str] = ()) -> List[Tuple[str, str, QosSpec]]:
    """
    Return the topics a viewer reads, as ``(name, type, the QoS to read it with)``.

    The twin's topics (:func:`vbi_twin.io.ros_record.twin_topics`, per-step ones included) and
    the markers; transient-local offers read reliable transient local, the others best effort.
    """
    out = []
    for name, typ, offer in twin_topics(vehicles, per_step=True) + [
            (tp.MARKERS, tp.TYPES[tp.MARKERS], OFFERED_QOS[tp.MARKERS])]:
        if offer.durability == 'transient_local':
            qos = QosSpec('keep_last', max(offer.depth, 1), 'reliable', 'transient_local')
        else:
            qos = QosSpec('keep_last', VIEW_DEPTH, 'best_effort', 'volatile')
        out.append((name, typ, qos))
    return out


class FoxgloveForwarder:
    """
    Forwards the twin's topics of a node's graph to Foxglove SDK channels.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the subscriptions (spun by its owner).
    topics : sequence of (name, type, QosSpec)
        What to forward (default :func:`viewer_topics`).
    context : foxglove.Context, optional
        The SDK context of the channels (default the SDK's global one, which
        :func:`foxglove.start_server` serves).

    """

    def __init__(self, node: Any, topics: Optional[Sequence[Tuple[str, str, QosSpec]]] = None,
                 context: Any = None) -> None:
        import foxglove
        from vbi_twin.nodes.messages import rclpy_qos
        self.foxglove, self.context = foxglove, context
        self.resolver = default_resolver()
        self.channels: Dict[str, Any] = {}
        self.counts: Dict[str, int] = {}
        self._subs = []
        for name, typ, qos in (viewer_topics() if topics is None else topics):
            self._subs.append(node.create_subscription(
                message_class(typ), name, self._forward(name, typ), rclpy_qos(qos), raw=True))

    def _channel(self, name: str, typ: str) -> Any:
        ch = self.channels.get(name)
        if ch is None:
            schema = self.foxglove.Schema(name=typ, encoding='ros2msg',
                                          data=self.resolver.definition(typ).encode())
            kw = {} if self.context is None else {'context': self.context}
            ch = self.foxglove.Channel(name, schema=schema, message_encoding='cdr', **kw)
            self.channels[name] = ch
        return ch

    def _forward(self, name: str, typ: str):
        def take(raw: bytes) -> None:
            self._channel(name, typ).log(bytes(raw), log_time=time.time_ns())
            self.counts[name] = self.counts.get(name, 0) + 1
        return take


def start_server(port: int, host: str = '127.0.0.1') -> Any:
    """Start the SDK's WebSocket server on ``host:port`` (the global context's channels)."""
    import foxglove
    return foxglove.start_server(name='vbi_twin', host=host, port=port)
