"""
The studies on a Dask distributed cluster give the same CSV as a serial run.

A ``LocalCluster`` with two worker processes on 127.0.0.1 (no dashboard) is started for the
test and closed after it; the test is skipped, with the reason, when dask cannot start here.
"""

from contextlib import redirect_stderr, redirect_stdout
import io

import pytest

from vbi_twin import cli
from vbi_twin.study import cluster

ARGS = ('study', 'slab-length', '--values', '3,6,9', '--speeds', '60,100',
        '--set', 'deck.n_elements=10', '--set', 'solver.free_vibration=0.2', '--quiet',
        '--no-plots')


def run_cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope='module')
def local_cluster():
    distributed = pytest.importorskip('distributed', reason='dask.distributed is not installed')
    try:
        cluster = distributed.LocalCluster(host='127.0.0.1', n_workers=2, threads_per_worker=1,
                                           processes=True, dashboard_address=None,
                                           silence_logs=40)
    except Exception as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f'dask LocalCluster cannot start here: {exc!r}')
    try:
        yield cluster
    finally:
        cluster.close(timeout=30)


@pytest.mark.timeout(180)
def test_dask_cluster_gives_the_serial_csv(local_cluster, tmp_path):
    addr = local_cluster.scheduler_address
    assert addr.startswith('tcp://127.0.0.1:')
    code1, _, err1 = run_cli(*ARGS, '--jobs', '1', '--out', tmp_path / 'serial')
    code2, _, err2 = run_cli(*ARGS, '--scheduler', addr, '--out', tmp_path / 'dask')
    assert code1 == 0 and code2 == 0, err1 + err2
    for name in ('slab-length.csv', 'slab-length_history.csv'):
        assert (tmp_path / 'serial' / name).read_bytes() == (tmp_path / 'dask' / name).read_bytes()
    info = (tmp_path / 'dask' / 'run_info.json').read_text()
    assert '"mode": "dask"' in info and '"workers": 2' in info


def test_unreachable_scheduler_is_an_error(tmp_path, monkeypatch):
    pytest.importorskip('distributed', reason='dask.distributed is not installed')
    monkeypatch.setattr(cluster, 'DASK_CONNECT_TIMEOUT_S', 1.0)
    code, _, err = run_cli(*ARGS, '--scheduler', 'tcp://127.0.0.1:9', '--out', tmp_path)
    assert code == 1
    assert 'cannot reach the Dask scheduler' in err
