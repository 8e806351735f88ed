"""Vehicle slots of a traffic stream on the live twin, and the live record parser."""

from pathlib import Path

import pytest

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.slots import plan_slots, QUARANTINE, slot_vehicles, SlotTable
from vbi_twin.core.traffic import vehicles_from_records
from vbi_twin.io.config_files import load_config
from vbi_twin.io.traffic import FeedStats, LiveCsvRecords, read_feed

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / 'config' / 'la_son_tuy_loan.yaml'
SAMPLE = ROOT / 'config' / 'traffic' / 'sample_wim.csv'


def test_slot_table_takes_releases_and_quarantines():
    t = SlotTable(2, 3)
    assert t.take('a', 10, [1.0, 2.0]) == 0
    assert t.take('b', 10, [1.0]) == 1
    assert t.take('c', 11, [1.0]) is None and t.overflow == 1
    assert t.release('a', 20) == 0
    assert t.take('c', 20 + QUARANTINE - 1, [1.0]) is None      # still in quarantine
    assert t.take('c', 20 + QUARANTINE, [1.0]) == 0
    assert t.axle_index(1, 2).tolist() == [3, 4]
    with pytest.raises(ConfigError):
        t.take('d', 99, [1.0] * 4)
    with pytest.raises(ConfigError):
        slot_vehicles(0)


def test_plan_slots_counts_the_overlap():
    cfg = load_config(str(CASE))
    vehicles = list(vehicles_from_records(read_feed(SAMPLE)))
    plan = plan_slots(vehicles, cfg.corridor_length, cfg.solver.dt, cfg.solver.free_vibration)
    assert plan.n_vehicles == len(vehicles)
    assert plan.max_axles == max(len(v.axles) for v in vehicles)
    last = max(v.entry_time for v in vehicles)
    assert last < plan.duration < last + 10.0
    # the same feed squeezed in time needs more slots
    fast = [v.__class__(**{**v.__dict__, 'entry_time': 0.2 * i}) for i, v in
            enumerate(vehicles)]
    dense = plan_slots(fast, cfg.corridor_length, cfg.solver.dt, cfg.solver.free_vibration)
    assert dense.n_slots > plan.n_slots >= 2
    # on blocks a vehicle holds its slot from the boundary before to the boundary after
    blocks = plan_slots(fast, cfg.corridor_length, cfg.solver.dt, cfg.solver.free_vibration,
                        block_steps=200)
    assert blocks.n_slots >= dense.n_slots and blocks.duration >= dense.duration


def test_live_records_parse_count_and_keep_order():
    stats = FeedStats()
    live = LiveCsvRecords(stats)
    assert live.parse('1.0,1,90,9,40;60,4.5').vehicle_class == 9
    assert live.parse('') is None
    assert live.parse('0.5,1,90,9,40;60,4.5') is None                   # before the last one
    assert live.parse('x,1,90,9,40;60,4.5') is None
    assert live.parse('lane,time_s,speed_kmh,class,axle_loads_kN,axle_spacings_m') is None
    rec = live.parse('2,3.0,80,5,30;50,4.0')                            # the new column order
    assert rec.lane == 2 and rec.time_s == 3.0 and rec.line == 6
    assert stats.accepted == 2 and stats.total_rejected == 2
    assert stats.rejected['time'] == 1 and stats.rejected['format'] == 1
    assert stats.last_rejection.startswith('line 4:')
