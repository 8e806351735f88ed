"""
``vbi-twin traffic --fleet`` on a Dask cluster gives the serial run's tables, byte for byte.

The fleet of ``test_fleet_traffic.py`` (two bridges, two days each) runs serial and on a local
Dask cluster of two worker processes on 127.0.0.1 (``--scheduler dask-local``, started and
closed by the command, and a ``LocalCluster`` started here, given by its ``tcp://`` address).
Integration tier: the workers are separate interpreters that load the kernels.
"""

import pytest

from helpers import run_cli
from test_fleet_traffic import _write_fleet

pytestmark = pytest.mark.integration


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    pytest.importorskip('distributed', reason='dask.distributed is not installed')
    return _write_fleet(tmp_path_factory.mktemp('fleet'))


def _run(fleet, out, *scheduler):
    code, stdout, err = run_cli('traffic', '--fleet', fleet, '--out', out, *scheduler,
                                '--quiet')
    assert code == 0, err
    return stdout


@pytest.mark.timeout(300)
def test_dask_local_and_an_address_give_the_serial_tables(fleet, tmp_path):
    import distributed
    _run(fleet, tmp_path / 'serial.csv', '--scheduler', 'serial')
    text = _run(fleet, tmp_path / 'local.csv', '--scheduler', 'dask-local', '--jobs', '2')
    assert 'dask-local x 2' in text
    try:
        cluster = distributed.LocalCluster(host='127.0.0.1', n_workers=2, threads_per_worker=1,
                                           processes=True, dashboard_address=None,
                                           silence_logs=40)
    except Exception as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f'dask LocalCluster cannot start here: {exc!r}')
    try:
        text = _run(fleet, tmp_path / 'addr.csv', '--scheduler', cluster.scheduler_address)
    finally:
        cluster.close(timeout=30)
    assert 'dask x 2' in text
    for name in ('local', 'addr'):
        assert (tmp_path / f'{name}.csv').read_bytes() == \
            (tmp_path / 'serial.csv').read_bytes()
        assert (tmp_path / f'{name}_tasks.csv').read_bytes() == \
            (tmp_path / 'serial_tasks.csv').read_bytes()


def test_unreachable_scheduler_exits_1(fleet, tmp_path, monkeypatch):
    from vbi_twin.study import cluster
    monkeypatch.setattr(cluster, 'DASK_CONNECT_TIMEOUT_S', 1.0)
    code, _, err = run_cli('traffic', '--fleet', fleet, '--out', tmp_path / 'x.csv',
                           '--scheduler', 'tcp://127.0.0.1:9', '--quiet')
    assert code == 1
    assert 'cannot reach the Dask scheduler' in err
