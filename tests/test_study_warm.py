"""The studies' kernel warm-up: on a cold cache a forked helper compiles beside this process."""

import os

from vbi_twin.study import warm


def _recorder(log, name):
    def part():
        with open(log, 'a') as fh:
            fh.write(f'{name} {os.getpid()}\n')
    return part


def _calls(log):
    return [line.split() for line in log.read_text().splitlines()]


def test_cold_cache_splits_the_warm_up_with_a_forked_helper(tmp_path, monkeypatch):
    log = tmp_path / 'log'
    monkeypatch.setattr(warm, '_parts', lambda distress: (
        (_recorder(log, 'mine'),), (_recorder(log, 'other'),)))
    monkeypatch.setattr(warm, 'cache_is_cold', lambda: True)
    assert warm.warm_up(True) >= 0.0
    calls = _calls(log)
    me = str(os.getpid())
    assert ['mine', me] in calls and ['other', me] in calls      # the parent has them all
    helpers = [pid for name, pid in calls if name == 'other' and pid != me]
    assert len(helpers) == 1 and len(calls) == 3                 # one helper, beside it


def test_warm_cache_or_no_helper_warms_up_here_only(tmp_path, monkeypatch):
    log = tmp_path / 'log'
    monkeypatch.setattr(warm, '_parts', lambda distress: (
        (_recorder(log, 'mine'),), (_recorder(log, 'other'),)))
    monkeypatch.setattr(warm, 'cache_is_cold', lambda: False)
    warm.warm_up(False)
    monkeypatch.setattr(warm, 'cache_is_cold', lambda: True)
    warm.warm_up(False, helper=False)
    me = str(os.getpid())
    assert _calls(log) == [['mine', me], ['other', me]] * 2


def test_the_parts_cover_the_batched_loop_and_the_distress_kernels_on_demand():
    mine, others = warm._parts(False)
    assert warm._one_by_one in mine and others == (warm._batched,)
    assert warm._distress in warm._parts(True)[1]
