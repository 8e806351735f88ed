"""The studies run their cases batched: the CSVs are byte-identical to one-by-one runs."""

import pytest

from vbi_twin.core import batch
from vbi_twin.core import parametric as study
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.parametric import run as study_run
from vbi_twin.study import runner

#: Short runs of the case study (as tests/test_study.py).
FAST_CFG = with_overrides(VbiConfig(), {'deck.n_elements': 10, 'solver.free_vibration': 0.2})


def _count_groups(monkeypatch):
    calls = []
    real = study_run.simulate_group

    def counting(models):
        calls.append(len(models))
        return real(models)

    monkeypatch.setattr(study_run, 'simulate_group', counting)
    return calls


def _csv_bytes(tmp_path, name, results):
    return runner.write_csv(tmp_path / name, [r.row for r in results]).read_bytes()


@pytest.mark.parametrize('name, kwargs', [
    ('soil-modulus', {'speeds_kmh': (60.0, 100.0), 'values': (1e5, 1e8), 'depths': (1.0,)}),
    ('roughness', {'speeds_kmh': (80.0, 120.0), 'seeds': 3, 'classes': ('B', 'C')}),
])
def test_batched_chunk_csv_is_byte_identical_to_one_by_one(tmp_path, monkeypatch, name, kwargs):
    plan = study.plan_study(name, FAST_CFG, **kwargs)
    cases = plan.cases
    one_by_one = [study.run_case(c) for c in cases]
    calls = _count_groups(monkeypatch)
    batched = study.run_chunk(cases, min_batch=2)
    assert max(calls) > 1                                 # cases did share a batch
    assert sum(calls) == len({study.run_key(c) for c in cases})   # none ran on its own
    assert [r.index for r in batched] == [c.index for c in cases]
    assert _csv_bytes(tmp_path, 'a.csv', batched) == _csv_bytes(tmp_path, 'b.csv', one_by_one)
    for got, want in zip(batched, one_by_one):
        if want.history is not None:
            for key, arr in want.history.items():
                assert (got.history[key] == arr).all(), key


def test_diagnostics_starts_and_iterated_fall_back_one_by_one(tmp_path, monkeypatch):
    plan = study.plan_study('diagnostics', FAST_CFG, (80.0,))
    cases = [c for c in plan.cases if not c.history][:12]
    iterated = with_overrides(FAST_CFG, {'solver.coupling': 'iterated'})
    cases.append(study.plan_study('speed', iterated, values=(80.0,)).cases[0])
    starts = {c.start for c in cases}
    assert 'dropped' in starts and len(starts) > 1
    one_by_one = [study.run_case(c) for c in cases]
    calls = _count_groups(monkeypatch)
    batched = study.run_chunk(cases, min_batch=2)
    alone = [c for c in cases
             if c.start == 'dropped' or batch.not_batched(study_run._model_of(c))]
    assert len(alone) >= 2 and 1 < max(calls) and sum(calls) <= len(cases) - len(alone)
    assert _csv_bytes(tmp_path, 'a.csv', batched) == _csv_bytes(tmp_path, 'b.csv', one_by_one)


def test_cases_that_need_the_same_run_take_it_once(tmp_path, monkeypatch):
    # the speed study's case study at 60 and 100 km/h is the soil-modulus study's given
    # configuration at its own E_s: the same runs, with other identification columns
    base_modulus = FAST_CFG.soil.modulus
    plans = [study.plan_study('soil-modulus', FAST_CFG, (60.0, 100.0), (1e5, base_modulus),
                              mappings=False),
             study.plan_study('speed', FAST_CFG, values=(60.0, 100.0))]
    cases = [c for p in plans for c in p.cases]
    keys = {study.run_key(c) for c in cases}
    assert len(keys) < len(cases)                         # the plans do repeat runs
    one_by_one = [study.run_case(c) for c in cases]
    calls = _count_groups(monkeypatch)
    alone = []
    real = study_run._simulate
    monkeypatch.setattr(study_run, '_simulate', lambda c, m: alone.append(c) or real(c, m))
    batched = study.run_chunk(cases, min_batch=2)
    assert sum(calls) + len(alone) == len(keys)           # each run taken once
    assert [r.index for r in batched] == [c.index for c in cases]
    assert _csv_bytes(tmp_path, 'a.csv', batched) == _csv_bytes(tmp_path, 'b.csv', one_by_one)
    for got, want in zip(batched, one_by_one):
        assert (got.history is None) == (want.history is None)
        for key, arr in (want.history or {}).items():
            assert (got.history[key] == arr).all(), key
    assert all(r.cpu_s >= 0.0 for r in batched) and sum(r.cpu_s for r in batched) > 0.0


def test_chunks_keep_the_cases_of_one_run_together():
    plans = [study.plan_study('soil-modulus', FAST_CFG, (60.0, 100.0),
                              (1e5, FAST_CFG.soil.modulus), mappings=False),
             study.plan_study('speed', FAST_CFG, values=(60.0, 80.0, 100.0))]
    cases = [c for p in plans for c in p.cases]
    chunks = study.plan_chunks(cases, 4)                  # small chunks: the groups split
    assert sorted(i for ch in chunks for i in ch) == list(range(len(cases)))
    where = {}
    for n, ch in enumerate(chunks):
        for i in ch:
            where.setdefault(study.run_key(cases[i]), set()).add(n)
    assert len(chunks) > 2 and all(len(v) == 1 for v in where.values())
    assert any(len([i for i in ch if study.run_key(cases[i]) == k]) > 1
               for ch in chunks for k in where)
