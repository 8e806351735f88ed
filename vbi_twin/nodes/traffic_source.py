"""
Traffic of a truck node: vehicles from a feed file or a live topic, on the slot layout.

The ROS shell around :class:`vbi_twin.protocol.traffic_feed.TrafficFeed` (the feed's vehicles
on the :class:`~vbi_twin.core.slots.SlotFleet` the truck's protocol machine steps, run by run):
it subscribes to the topic of a live source (one CSV line per ``std_msgs/String`` message) and
logs what the feed skips; the counters go to ``/diagnostics``.  At a reset :meth:`restart`
gives the new run's slots (a feed file again from its start, a live source going on).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Tuple

from std_msgs.msg import String

from vbi_twin.core.slots import SlotFleet
from vbi_twin.nodes import messages as m
from vbi_twin.protocol.traffic_feed import TrafficFeed


class TrafficSource:
    """
    The stream of vehicles of one truck node.

    Parameters
    ----------
    node : TruckNode
        The node (its subscriptions and logger).
    model : Model
        The twin's model; its vehicles are the slots.
    settings : dict
        The node's ``traffic_*`` settings.
    block_steps : int
        Steps per exchange (the vehicles enter and leave at block boundaries).
    earliest_step : callable
        Returns the first step at which a vehicle added now can still enter.

    """

    def __init__(self, node: Any, model: Any, settings: Dict[str, Any], block_steps: int,
                 earliest_step: Callable[[], int]) -> None:
        self.node = node
        self.earliest_step = earliest_step
        self.feed = TrafficFeed(model, settings, block_steps)
        self.topic = self.feed.topic
        if self.topic:
            node.create_subscription(String, self.topic, self._on_record, m.DIAG_QOS)

    @property
    def fleet(self) -> SlotFleet:
        """The slots of the run followed."""
        return self.feed.fleet

    def _on_record(self, msg: String) -> None:
        """Take one live record; whatever it holds, a bad one is counted and logged."""
        skipped = self.feed.take_line(msg.data, self.earliest_step)
        if skipped:
            self.node.get_logger().warning(skipped)

    def restart(self, model: Any, block_steps: int, run: int) -> SlotFleet:
        """
        Return the slots of run ``run`` on ``model`` (logged: what the stream does).

        Raises
        ------
        ConfigError
            If the run's slot layout is not the running one, or the feed file is gone.

        """
        fleet, notes = self.feed.restart(model, block_steps, run)
        self._log(notes)
        return fleet

    def _log(self, notes: List[Tuple[str, str]]) -> None:
        log = self.node.get_logger()
        for level, text in notes:
            # (one call site per severity: rclpy's logger keeps the severity of a call site)
            if level == 'warning':
                log.warning(text)
            else:
                log.info(text)

    def values(self) -> Dict[str, Any]:
        """Feed and stream counters of the run for ``/diagnostics``."""
        return self.feed.values()

    @property
    def rejected(self) -> int:
        """Records and vehicles of the run skipped so far."""
        return self.feed.rejected
