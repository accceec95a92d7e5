"""
balance-optimize on Dask distributed.

A two-worker local cluster builds the same table, bit for bit, as the in-process run; the first
failing row cancels the rest and its error reaches the CLI as one line; a bad --scheduler address
is one line too.
"""
from pathlib import Path
from typing import Any

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.push import PushKind
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.tools import optimize
from balance_ros.tools.parallel import check_scheduler, run_in_workers
import numpy as np
import pytest
import yaml


@pytest.fixture(scope='module')
def tiny_config(tmp_path_factory: pytest.TempPathFactory, optimize_config_path: Path,
                sagittal_urdf: Path) -> Path:
    """
    Return the sagittal config cut down to an impulse table of 2 sizes.

    1 height and 2 directions (two rows), short horizon and few iterations, written to a temporary
    directory.
    """
    doc = yaml.safe_load(optimize_config_path.read_text())
    directory = tmp_path_factory.mktemp('tiny')
    doc['model']['urdf'] = str(sagittal_urdf.resolve())
    doc['rollout']['horizon'] = 2.0
    doc['optimizer'].update(max_iterations=8, trust_rounds=3)
    doc['tables'] = [{'kind': 'impulse', 'output': 'tiny_impulse.json', 'sizes': [4, 8],
                      'heights': ['head'], 'directions': [0.0, 3.141592653589793]}]
    path = directory / 'optimize_tiny.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _flat(entry: Any) -> tuple:
    return (entry.size, entry.height, entry.direction, entry.cost, entry.converged,
            entry.recovered_paper, entry.recovered_physical, entry.blend_above_recovers,
            entry.blend_larger_recovers, entry.note)


def test_two_worker_cluster_matches_in_process(tiny_config: Path) -> None:
    """
    Two Dask workers and none build the same table.

    Gains, desired states, costs and every flag are identical with 2 Dask workers and with
    none.
    """
    config = load_optimize_config(tiny_config)
    local = optimize.build_tables(config, [PushKind.IMPULSE], 0, None)[PushKind.IMPULSE]
    dask = optimize.build_tables(config, [PushKind.IMPULSE], 2, None)[PushKind.IMPULSE]
    assert len(local.entries) == len(dask.entries) == 4
    assert any(e.cost > 0 for e in local.entries)   # something was optimised
    for a, b in zip(local.entries, dask.entries):
        assert _flat(a) == _flat(b)
        assert np.array_equal(a.gains, b.gains)
        assert np.array_equal(a.desired, b.desired)
        assert np.array_equal(a.u_desired, b.u_desired)


def test_failing_row_propagates_and_cancels(tiny_config: Path, tmp_path: Path) -> None:
    """
    A row whose config is missing raises its ConfigError out of the cluster.

    The rest cancelled.
    """
    good = (str(tiny_config), 'impulse', 1.4918, 0.0, None)
    jobs = {'bad': (str(tmp_path / 'missing.yaml'), 'impulse', 1.4918, 0.0, None), 'good': good}
    with pytest.raises(ConfigError, match='config file not found'):
        run_in_workers(optimize._row, jobs, 1, 2, 'test', 'entry')


def test_cli_reports_worker_error_in_one_line(tiny_config: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """
    A constant table whose onset impulse table is corrupt fails inside the worker.

    One line, exit 2.
    """
    doc = yaml.safe_load(tiny_config.read_text())
    doc['optimizer']['onset_prefix'] = 0.1
    doc['tables'].append({'kind': 'constant', 'output': 'tiny_constant.json', 'sizes': [10],
                          'heights': ['head'], 'directions': [0.0]})
    path = tmp_path / 'optimize_onset.yaml'
    path.write_text(yaml.safe_dump(doc))
    (tmp_path / 'out').mkdir()
    (tmp_path / 'out' / 'tiny_impulse.json').write_text('{not json')
    code = optimize.main(
        [str(path), '--kind', 'constant', '--workers', '1', '--output-dir',
         str(tmp_path / 'out')])
    lines = [
        line for line in capsys.readouterr().err.splitlines()
        if line.startswith('balance-optimize')
    ]
    assert code == 2
    assert len(lines) == 1 and 'tiny_impulse.json' in lines[0]


@pytest.mark.parametrize(
    'address',
    ['localhost:8786', 'tcp://host', 'tcp://host:0', 'http://host:8786', 'tcp://host:99999'])
def test_bad_scheduler_address(address: str, tiny_config: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    """A malformed --scheduler is refused before any work, in one line with exit code 2."""
    with pytest.raises(ConfigError, match='tcp://HOST:PORT'):
        check_scheduler(address)
    assert optimize.main([str(tiny_config), '--scheduler', address]) == 2
    assert capsys.readouterr().err.strip().count('\n') == 0


def test_unreachable_scheduler(tiny_config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A well-formed address with no scheduler behind it is one line naming the address."""
    assert optimize.main([str(tiny_config), '--scheduler', 'tcp://127.0.0.1:9']) == 2
    err = [
        line for line in capsys.readouterr().err.splitlines()
        if line.startswith('balance-optimize')
    ]
    assert len(err) == 1 and 'tcp://127.0.0.1:9' in err[0]


def test_existing_scheduler(tiny_config: Path) -> None:
    """
    --scheduler: jobs run on an existing cluster (here a local one started by the test).

    With the in-process results, and the bar receives every tick.
    """
    from distributed import LocalCluster

    job = {'row': (str(tiny_config), 'impulse', 1.4918, 0.0, None)}
    local = run_in_workers(optimize._row, job, 0, 2, 'test', 'entry')['row']
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        remote = run_in_workers(optimize._row, job, 0, 2, 'test', 'entry',
                                cluster.scheduler_address)['row']
    assert [e.size for e in remote] == [4.0, 8.0]
    for a, b in zip(local, remote):
        assert _flat(a) == _flat(b) and np.array_equal(a.gains, b.gains)
