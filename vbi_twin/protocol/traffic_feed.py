"""
The traffic stream of a truck node, run by run, without ROS.

:class:`TrafficFeed` turns a feed file (:func:`vbi_twin.io.traffic.read_feed`) or the records
of a live source (one CSV line each, :class:`vbi_twin.io.traffic.LiveCsvRecords`) into vehicles
(:func:`vbi_twin.core.traffic.record_to_vehicle`, sprung masses or rigid bodies as
``traffic_vehicle_model`` says) on the :class:`~vbi_twin.core.slots.SlotFleet` the truck's
protocol machine steps.  Bad records are counted (``feed/*``), as are the vehicles the slots
could not take (``traffic/*``).

At a reset (:mod:`vbi_twin.protocol.run_reset`) :meth:`TrafficFeed.restart` gives the slot fleet
of the new run, on the new run's model (its time step, gravity and block length; the slot layout
must stay):

- a feed file is read again from its start: the new run carries the same vehicles from its
  t = 0, and the same configuration gives the same run to the last bit;
- a live source goes on: the vehicles it announced that had not entered by the reset are
  dropped (``traffic/dropped_at_reset``), those on the road leave with the old run, and the
  records that come from now on are the new run's, their ``time_s`` on its clock.

The counters are those of the run followed: they start again from 0 at each reset (a feed file
counts its records once per run), as the monitor's result is that of its last run.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
import re
from typing import Any, Callable, Dict, Iterator, List, Optional, Tuple

import numpy as np

from vbi_twin.core.config import VehicleConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.slots import SlotFleet, SlotTable
from vbi_twin.core.traffic import record_to_vehicle, vehicles_from_records
from vbi_twin.io.feed_lines import TimeOrder
from vbi_twin.io.traffic import FeedStats, LiveCsvRecords, read_feed

_SLOT = re.compile(r'^slot\d+$')
#: A log line: ``(level, text)``, level ``'info'`` or ``'warning'``.
Note = Tuple[str, str]


def slot_layout(names: List[str], vehicle: np.ndarray) -> Tuple[int, int]:
    """
    ``(n_slots, max_axles)`` of a configuration whose vehicles are slots (``slotNN``).

    Raises
    ------
    ConfigError
        If a vehicle is no slot or the slots differ in their number of axles.

    """
    bad = [n for n in names if not _SLOT.match(n)]
    counts = np.bincount(vehicle, minlength=len(names))
    if bad or len(set(counts.tolist())) != 1:
        raise ConfigError('vehicles.names', names, 'slots slot00, slot01, ... of equal axle '
                          'counts for a traffic feed (vbi-twin launch --traffic writes them)')
    return len(names), int(counts[0])


def model_layout(model: Any) -> Tuple[int, int]:
    """Return the slot layout ``(n_slots, max_axles)`` of a model (:func:`slot_layout`)."""
    return slot_layout(list(model.fleet.names), model.fleet.vehicle)


class TrafficFeed:
    """
    The vehicles of one truck node's traffic stream (module docstring).

    Parameters
    ----------
    model : Model
        The model of the first run; its vehicles are the slots.
    settings : dict
        The node's ``traffic_file``, ``traffic_format``, ``traffic_topic``,
        ``traffic_start_gap`` and ``traffic_vehicle_model``.
    block_steps : int
        Steps per exchange (the vehicles enter and leave at block boundaries).

    Attributes
    ----------
    fleet : SlotFleet
        The slots of the run followed.
    run : int
        That run's id.

    Raises
    ------
    ConfigError
        If the model's vehicles are no slot layout, or the feed file does not exist.

    """

    def __init__(self, model: Any, settings: Dict[str, Any], block_steps: int) -> None:
        self.path = str(settings['traffic_file'] or '')
        self.fmt = str(settings.get('traffic_format', 'auto'))
        self.start_gap = float(settings['traffic_start_gap'])
        self.vehicle_model = str(settings.get('traffic_vehicle_model', 'sprung'))
        self.topic = str(settings.get('traffic_topic') or '')
        self.live: Optional[LiveCsvRecords] = LiveCsvRecords() if self.topic else None
        self.layout = model_layout(model)
        self.run = 1
        self.dropped_at_reset = 0
        self.fleet = self._fleet(model, block_steps)

    def _fleet(self, model: Any, block_steps: int) -> SlotFleet:
        """Return the slots of a run on ``model``, its counters from 0, the file from its start."""
        stats = FeedStats()
        vehicles: Iterator[VehicleConfig] = iter(())
        gravity = model.config.solver.gravity
        if self.path:
            if not Path(self.path).is_file():
                raise ConfigError('traffic_file', self.path, 'an existing feed file')
            records = read_feed(self.path, self.fmt, stats)
            vehicles = vehicles_from_records(records, start_gap=self.start_gap, gravity=gravity,
                                             model=self.vehicle_model, on_error=self._unusable)
        fleet = SlotFleet(model, SlotTable(*self.layout), vehicles, block_steps=block_steps)
        # (nothing raises from here: the run's counters start at 0)
        self.dt, self.gravity, self.stats = model.dt, gravity, stats
        self.unusable = self.live_retimed = 0
        if self.live is not None:
            # the new run's clock starts at 0: the records' times start again too
            self.live.stats, self.live.order = stats, TimeOrder()
        return fleet

    def restart(self, model: Any, block_steps: int, run: int) -> Tuple[SlotFleet, List[Note]]:
        """
        Return the slots of run ``run`` on ``model`` and what to log about them.

        Nothing changes when it raises (the node then takes no part in the run).

        Raises
        ------
        ConfigError
            If the new model's slots are not the layout of the first run, or the feed file is
            no longer there (or no longer a feed).

        """
        layout = model_layout(model)
        if layout != self.layout:
            raise ConfigError('vehicles', f'{layout[0]} slots of {layout[1]} axles',
                              f'the slot layout of the running twin: {self.layout[0]} slots of '
                              f'{self.layout[1]} axles')
        old = self.fleet
        fleet = self._fleet(model, block_steps)
        pending = old.drop_pending() if self.live is not None else 0
        on_road = len(old.schedule.present)
        self.fleet, self.run, self.dropped_at_reset = fleet, run, pending
        if self.path:
            return fleet, [('info', f'run {run}: the feed {self.path} again from its start')]
        text = (f'run {run}: the live feed goes on; {pending} vehicle(s) announced that had '
                f'not entered by the reset dropped, {on_road} on the road left with the run '
                'before')
        return fleet, [('warning' if pending else 'info', text)]

    def _unusable(self, rec: Any, exc: Exception) -> None:
        self.unusable += 1

    def take_line(self, line: Any, earliest_step: Callable[[], int]) -> Optional[str]:
        """
        Take one live record (a CSV line); return why it was skipped, to log (None: taken).

        A bad record is counted (``feed/rejected``) and logged by the parser; one that makes
        no vehicle is counted ``feed/unusable``.  A vehicle due before ``earliest_step()``
        (steps already announced) enters at once (``feed/live_retimed``).
        """
        live = self.live
        if live is None:
            return 'no live source'
        try:
            rec = live.parse(line)
        except Exception as exc:  # parse does not raise: a last guard keeps the node alive
            live.stats.reject(live.number, 'format', f'{type(exc).__name__}: {exc}')
            return f'record {live.number} on {self.topic} skipped: {type(exc).__name__}: {exc}'
        if rec is None:
            return None
        try:
            v = record_to_vehicle(rec, start_gap=self.start_gap, gravity=self.gravity,
                                  model=self.vehicle_model)
            earliest = earliest_step() * self.dt
            if v.entry_time < earliest:
                v = replace(v, entry_time=earliest)
                self.live_retimed += 1
        except Exception as exc:  # ConfigError, or anything else: the record only is lost
            self.unusable += 1
            return f'record {rec.line} on {self.topic} skipped: {exc}'
        self.fleet.extend([v])
        return None

    def values(self) -> Dict[str, Any]:
        """Feed and stream counters of the run followed (``feed/*``, ``traffic/*``)."""
        st = self.stats.as_dict()
        out: Dict[str, Any] = {f'feed/{k}': v for k, v in st.items()
                               if k not in ('rejected_by_reason', 'origin')}
        for reason, count in st['rejected_by_reason'].items():
            out[f'feed/rejected/{reason}'] = count
        out['feed/unusable'] = self.unusable
        out['feed/live_retimed'] = self.live_retimed
        for key, value in self.fleet.counters().items():
            out[f'traffic/{key}'] = value
        out['traffic/dropped_at_reset'] = self.dropped_at_reset
        return out

    @property
    def rejected(self) -> int:
        """Records and vehicles of the run skipped so far."""
        c = self.fleet.counters()
        return (self.stats.total_rejected + self.unusable + c['no_slot'] + c['too_many_axles']
                + c['late'] + c['invalid'])
