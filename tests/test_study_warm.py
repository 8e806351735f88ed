"""The studies' kernel warm-up: every loop a run may take, before the pool forks."""

import os

from vbi_twin.study import warm


def _recorder(log, name):
    def part():
        with open(log, 'a') as fh:
            fh.write(f'{name} {os.getpid()}\n')
    return part


def test_warm_up_runs_every_part_in_this_process(tmp_path, monkeypatch):
    log = tmp_path / 'log'
    monkeypatch.setattr(warm, '_parts', lambda distress: (
        _recorder(log, 'loops'), _recorder(log, 'distress' if distress else 'batched')))
    assert warm.warm_up(False) >= 0.0 and warm.warm_up(True) >= 0.0
    me = str(os.getpid())
    assert [line.split() for line in log.read_text().splitlines()] == [
        ['loops', me], ['batched', me], ['loops', me], ['distress', me]]


def test_the_parts_cover_the_batched_loop_and_the_distress_kernels_on_demand():
    assert warm._parts(False) == (warm._one_by_one, warm._batched)
    assert warm._parts(True) == (warm._one_by_one, warm._batched, warm._distress)
