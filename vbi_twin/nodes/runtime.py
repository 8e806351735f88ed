"""
What the three nodes share: parameters, the executor loop, shutdown and exit codes.

Each node runs in the main thread with one executor, spun one callback at a time
(``spin_once``) until the node is done or the context is shut down (SIGINT/SIGTERM).
The default executor is rclpy's ``EventsExecutor`` (experimental in Jazzy, but it halves the
cross-process round trip, which bounds the lockstep speed); ``executor: single`` selects the
``SingleThreadedExecutor``.  The ``MultiThreadedExecutor`` is not offered: it collapses with a
1 kHz ``/clock`` and sim-time timers.

SIGINT and SIGTERM stop a node: its loop ends, it writes its result file and exits 0, with
at most one line of log (``stopped``).  SIGUSR1 prints all threads' Python stacks on stderr.

Exit codes: 0 done or stopped on request, 1 a failure at run time, 2 a bad parameter.
"""

from __future__ import annotations

import gc
import logging
from pathlib import Path
import signal
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.errors import ConfigError, VbiError
from vbi_twin.nodes.params import (choice, declare_config, declare_overrides, declare_settings,
                                   Setting, text, unknown_parameters)
from vbi_twin.nodes.stack_dump import enable_stack_dump
from vbi_twin.protocol.result_file import write_json
from vbi_twin.topics import nodes_in_namespace, relative, resolve, status_name

_LOG = logging.getLogger(__name__)

#: Settings of every node.
COMMON_SETTINGS = (
    Setting('executor', 'events', "rclpy executor: 'events' (EventsExecutor) or 'single' "
            '(SingleThreadedExecutor)', choice('events', 'single')),
    Setting('result_file', '', 'JSON file written at the end of the run (empty: none)', text),
    Setting('heartbeat_file', '', 'file rewritten every 0.5 s of wall time while the node '
            'runs (a supervisor watches it; empty: none)', text),
)


class TwinNode(Node):
    """
    Base class of the bridge, truck and monitor nodes.

    Attributes
    ----------
    cfg : VbiConfig
        The twin's configuration, from the node's parameters.
    settings : dict
        Checked values of the node settings.
    done : bool
        Set when the node has finished its work; the executor loop then stops.
    exit_code : int
        Process exit code once done.

    """

    #: Node-specific settings (subclasses).
    SETTINGS: Sequence[Setting] = ()

    def __init__(self, name: str) -> None:
        super().__init__(name)
        declare_overrides(self)
        settings = tuple(COMMON_SETTINGS) + tuple(self.SETTINGS)
        self.settings: Dict[str, Any] = declare_settings(self, settings)
        for unknown in unknown_parameters(self, settings):
            self.get_logger().warning(f'unknown parameter {unknown!r} ignored')
        self.cfg: VbiConfig = declare_config(self)
        self.done = False
        self.exit_code = 0
        self._cpu_ready = time.process_time()
        if self.settings['heartbeat_file']:
            self._beat('starting')
            self.create_timer(0.5, self._beat)
        from vbi_twin.nodes import messages
        messages.WAIT_HOOK[:] = [self._waiting]

    # --- names under the node's namespace ------------------------------------------------------
    def create_publisher(self, msg_type: Any, topic: str, *args: Any, **kwargs: Any) -> Any:
        """Create a publisher; a twin topic is taken relative (``topics.relative``)."""
        return super().create_publisher(msg_type, relative(topic), *args, **kwargs)

    def create_subscription(self, msg_type: Any, topic: str, *args: Any, **kwargs: Any) -> Any:
        """Create a subscription; a twin topic is taken relative (as :meth:`create_publisher`)."""
        return super().create_subscription(msg_type, relative(topic), *args, **kwargs)

    def resolved(self, topic: str) -> str:
        """Return the full name of a twin topic for this node (``/<ns>/vbi/...``)."""
        return resolve(topic, self.get_namespace())

    def peer_names(self) -> set:
        """Return the names of the nodes in this node's namespace (its twin's nodes)."""
        return nodes_in_namespace(self.get_node_names_and_namespaces(), self.get_namespace())

    def peer_on(self, topic: str, peer: str, publishes: bool = False) -> bool:
        """
        Return whether node ``peer`` of this twin subscribes to (or publishes) ``topic``.

        ``topic`` is the resolved name (a publisher's ``topic_name``).  A matched count alone
        cannot tell the peer from another reader of the topic (a viewer started first).
        """
        infos = (self.get_publishers_info_by_topic(topic) if publishes
                 else self.get_subscriptions_info_by_topic(topic))
        ns = self.get_namespace()
        return any(peer in nodes_in_namespace([(i.node_name, i.node_namespace)], ns)
                   for i in infos)

    def status_name(self) -> str:
        """Return the node part of this node's status names (with its namespace, if any)."""
        return status_name(self.get_name(), self.get_namespace())

    def warm_up(self, model: Any) -> None:
        """
        Compile the numerical kernels before the node joins the exchange.

        See :func:`vbi_twin.core.simulate.warm_up`: on a fresh install the first step would
        otherwise compile them, and a peer waiting for this node would drop it meanwhile.
        """
        from vbi_twin.core.simulate import warm_up
        wall = warm_up(model).seconds
        log = self.get_logger().info if wall >= 1.0 else self.get_logger().debug
        log(f'numerical kernels ready in {wall:.2f} s')
        self._cpu_ready = time.process_time()

    def progress_text(self) -> str:
        """Return one line on the progress, for the heartbeat file (subclasses)."""
        return 'running'

    def _beat(self, text: str = '') -> None:
        """Rewrite the heartbeat file: the executor is alive (a hang in DDS stops this)."""
        try:
            line = text or self.progress_text()
            Path(self.settings['heartbeat_file']).write_text(line + '\n')
        except OSError as exc:
            self.get_logger().warning(f'heartbeat file: {exc}')

    def _waiting(self, text: str) -> None:
        """Beat and call :meth:`while_waiting` while a publish waits for a lagging reader."""
        if self.settings['heartbeat_file']:
            self._beat(text)
        self.while_waiting(text)

    def while_waiting(self, text: str) -> None:
        """Say that the node is alive while a publish waits on flow control (subclasses)."""

    def deadline(self) -> Optional[float]:
        """Next ``time.perf_counter()`` instant the node must act at (subclasses; None: none)."""
        return None

    def on_deadline(self) -> None:
        """Act at the instant :meth:`deadline` gave (subclasses)."""

    def finish(self, interrupted: bool) -> None:
        """Write results; called once before the node is destroyed (subclasses)."""

    def write_result(self, result: Dict[str, Any]) -> None:
        """
        Write ``result`` as JSON to the ``result_file`` setting, atomically (if set).

        ``cpu_s`` is added: CPU seconds (all threads) the process used since its kernels were
        ready, i.e. the run and the waits for its peers, without the start-up.
        """
        path = self.settings.get('result_file')
        if not path:
            return
        write_json(path, {**result, 'cpu_s': time.process_time() - self._cpu_ready})


def duration(seconds: float) -> Duration:
    """Return a ROS duration of ``seconds``."""
    return Duration(seconds=seconds)


def make_executor(kind: str):
    """Return an executor: ``'events'`` (EventsExecutor) or ``'single'``."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def run(factory: Callable[[], TwinNode], program: str,
        args: Optional[List[str]] = None) -> int:
    """
    Initialise rclpy, build the node, spin it until done or shut down, return the exit code.

    Parameters
    ----------
    factory : callable
        Builds the node (after ``rclpy.init``).
    program : str
        Name for error messages.
    args : list of str, optional
        Command line (``sys.argv`` when None), including ``--ros-args ...``.

    """
    logger = rclpy.logging.get_logger(program)
    enable_stack_dump()
    with _StopOnSignal() as stop:
        try:
            rclpy.init(args=args if args is not None else sys.argv,
                       signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # noqa: BLE001 - rcl reports bad --ros-args as a generic error
            logger.fatal(f'cannot start: {exc}')
            return 2
        return _run_node(factory, logger, stop)


class _StopOnSignal:
    """
    SIGINT/SIGTERM end the node's loop after the callback running; it then finishes.

    The context stays valid until the node has finished (its last messages go out, no
    callback fails on a shut-down context).  A signal that comes while the node is being built
    (kernels, model) is kept: the node stops once built.  A second signal shuts the context
    down, which ends a wait for a lagging reader too.
    """

    def __enter__(self) -> '_StopOnSignal':
        self.signum = 0
        self._old = {sig: signal.signal(sig, self._handle)
                     for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum:
            rclpy.try_shutdown()
        self.signum = signum

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _run_node(factory: Callable[[], TwinNode], logger: Any, stop: _StopOnSignal) -> int:
    """Build the node and spin it (rclpy initialised) until done or stopped; exit code."""
    node: Optional[TwinNode] = None
    rc = 0
    interrupted = False
    try:
        node = factory()
        # the start-up objects (model, imports) are long-lived: keep the collector off them
        gc.collect()
        gc.freeze()
        executor = make_executor(node.settings['executor'])
        executor.add_node(node)
        while not node.done and rclpy.ok() and not stop.signum:
            # executor timers drift (the EventsExecutor's by ~0.2 %); wall-clock deadlines
            # (realtime pacing) are kept by the spin timeout instead
            due = node.deadline()
            if due is None:
                executor.spin_once(timeout_sec=0.1)
                continue
            executor.spin_once(timeout_sec=min(0.1, max(0.0, due - time.perf_counter())))
            if time.perf_counter() >= due:
                node.on_deadline()
        interrupted = not node.done
        rc = node.exit_code
        if interrupted:
            logger.info('stopped')
    except ConfigError as exc:
        logger.fatal(f'bad parameter: {exc}')
        rc = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    except VbiError as exc:
        logger.fatal(str(exc))
        rc = 1
    except Exception:
        if rclpy.ok():
            raise
        # a second signal shut the context down: rclpy raises from whatever the node was doing
        interrupted = True
        logger.info('stopped' if node is not None else 'stopped while starting')
    finally:
        if node is not None:
            try:
                node.finish(interrupted)
            except Exception as exc:  # noqa: BLE001 - report and still shut down cleanly
                if interrupted and not rclpy.ok():
                    logger.info(f'stopped: {exc}')
                else:
                    logger.error(f'while finishing: {exc}')
                    rc = rc or 1
            node.destroy_node()
        rclpy.try_shutdown()
    return rc
