"""The figures of several studies drawn side by side are the serial ones, byte for byte."""

import functools
import os

from vbi_twin.core import parametric as study
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.study import runner
from vbi_twin.study.figures import draw_figures, draw_study

#: Short runs of the case study (as tests/test_study.py).
FAST_CFG = with_overrides(VbiConfig(), {'deck.n_elements': 10, 'solver.free_vibration': 0.2})


def test_pool_draws_the_same_pngs_as_serial(tmp_path):
    plans = [study.plan_study('slab-length', FAST_CFG, (80.0,), (3.0, 9.0)),
             study.plan_study('speed', FAST_CFG, values=(60.0, 100.0))]
    runs, _ = runner.execute(plans, jobs=1)
    serial = draw_figures(runs, tmp_path / 'serial', jobs=1)
    pooled = draw_figures(runs, tmp_path / 'pool', jobs=2)
    assert list(serial) == list(pooled) == ['slab-length', 'speed']
    names = [p.name for ps in serial.values() for p in ps]
    assert len(names) >= 4 and [p.name for ps in pooled.values() for p in ps] == names
    for ps in serial.values():
        for p in ps:
            assert p.read_bytes() == (tmp_path / 'pool' / p.name).read_bytes(), p.name


def _pid_of_finish(run):
    return os.getpid(), run.plan.spec.name, len(run.results)


def test_pool_draws_the_figures_of_each_study_beside_the_runs(tmp_path):
    plans = [study.plan_study('slab-length', FAST_CFG, (80.0,), (3.0, 9.0)),
             study.plan_study('speed', FAST_CFG, values=(60.0, 100.0))]
    runs, _ = runner.execute(plans, jobs=2, finish=_pid_of_finish)
    assert [r.finished[1:] for r in runs] == [('slab-length', len(plans[0].cases)),
                                              ('speed', len(plans[1].cases))]
    assert all(r.finished[0] != os.getpid() for r in runs)       # on the workers
    pooled, _ = runner.execute(plans, jobs=2,
                               finish=functools.partial(draw_study, out=tmp_path / 'pool'))
    serial = draw_figures(runs, tmp_path / 'serial', jobs=1)
    assert [r.plan.spec.name for r in pooled] == list(serial)
    for run in pooled:
        assert [p.name for p in run.finished] == [p.name for p in serial[run.plan.spec.name]]
        for p in run.finished:
            assert p.read_bytes() == (tmp_path / 'serial' / p.name).read_bytes(), p.name
