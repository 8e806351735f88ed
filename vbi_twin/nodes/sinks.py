"""
Plug-in outputs of the monitor node (recorders, viewers).

A sink receives every message the monitor handles, in arrival order, with the simulation
time of the state it carries::

    class Sink(Protocol):
        def on_message(self, topic: str, msg, t: float) -> None: ...
        def close(self) -> None: ...

Sinks are named in the monitor's ``sinks`` parameter as comma-separated ``scheme:argument``
specs (e.g. ``mcap:/tmp/run.mcap``).  A scheme maps to a factory ``factory(node, argument) ->
Sink`` registered with :func:`register_sink`, or to a ``'module:callable'`` path in
:data:`SINK_FACTORIES` imported on first use (so optional dependencies load only when used).
The factory gets the node, so a sink can create subscriptions of its own (e.g. raw ones).
A sink whose attribute ``records_raw`` is true records every topic from such subscriptions:
the monitor then neither subscribes to the per-step topics for it nor decodes them.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, Dict, List, Protocol, Union

from vbi_twin.core.errors import ConfigError


class Sink(Protocol):
    """What the monitor calls on each message it handles and at the end."""

    def on_message(self, topic: str, msg: Any, t: float) -> None:
        """Handle one message of ``topic`` carrying the state at simulation time ``t`` (s)."""

    def close(self) -> None:
        """Flush and release resources (called once, at the end of the run)."""


Factory = Callable[[Any, str], Sink]

#: scheme -> factory or 'module:callable' (imported when the scheme is used).
SINK_FACTORIES: Dict[str, Union[Factory, str]] = {}


def register_sink(scheme: str, factory: Union[Factory, str]) -> None:
    """Make ``scheme:argument`` specs build sinks with ``factory(node, argument)``."""
    SINK_FACTORIES[scheme] = factory


def _resolve(scheme: str) -> Factory:
    entry = SINK_FACTORIES.get(scheme)
    if entry is None:
        raise ConfigError('sinks', scheme, 'a known sink scheme: '
                          + (', '.join(sorted(SINK_FACTORIES)) or '(none registered)'))
    if isinstance(entry, str):
        module, _, attr = entry.partition(':')
        entry = getattr(importlib.import_module(module), attr)
        SINK_FACTORIES[scheme] = entry
    return entry


def wants_messages(sink: Any) -> bool:
    """Whether ``sink`` needs the decoded messages (a raw recorder does not)."""
    return not getattr(sink, 'records_raw', False)


def open_sinks(node: Any, specs: str) -> List[Sink]:
    """
    Build the sinks of a ``sinks`` parameter value (``''``: none).

    Raises
    ------
    ConfigError
        For an unknown scheme or a spec without ``scheme:``.

    """
    out: List[Sink] = []
    for spec in (s.strip() for s in specs.split(',')):
        if not spec:
            continue
        scheme, sep, arg = spec.partition(':')
        if not sep:
            raise ConfigError('sinks', spec, "'scheme:argument', e.g. 'mcap:/tmp/run.mcap'")
        out.append(_resolve(scheme)(node, arg))
    return out


class MemorySink:
    """A sink that keeps ``(topic, t, msg)`` in a list (for tests and as an example)."""

    def __init__(self, node: Any = None, arg: str = '') -> None:
        self.messages: List[tuple] = []
        self.closed = False

    def on_message(self, topic: str, msg: Any, t: float) -> None:
        """Keep the message."""
        self.messages.append((topic, t, msg))

    def close(self) -> None:
        """Mark the sink closed."""
        self.closed = True


register_sink('memory', MemorySink)
# the recorder and the viewer (vbi_twin.io.ros_record), imported only when a spec uses them
register_sink('mcap', 'vbi_twin.io.ros_record:mcap_sink')
register_sink('rerun', 'vbi_twin.io.ros_record:rerun_sink')
