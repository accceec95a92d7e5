"""
Recovery benchmark (balance_ros.core.optimization.benchmark).

And the figure report (balance-report).
"""
from dataclasses import replace
from pathlib import Path

from balance_ros.core.model.push import Push, PushKind
from balance_ros.core.optimization.benchmark import (
    COARSE_STEPS, CONTROLLERS, CRITERIA, largest_recovered, recovers, run_benchmark, SUITE,
    UprightLqr,
)
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.rollout import RolloutFactory
from balance_ros.tools import report
import pytest
import yaml

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
FIGURES = (
    'fig2_constant_gains.png', 'fig3_impulse_trajectories.png',
    'fig4_constant_trajectories.png', 'fall_boundary.png',
)


@pytest.fixture(scope='module')
def config_path(repo_root: Path) -> Path:
    """Return the shipped sagittal optimisation config."""
    return repo_root / 'config' / 'optimize_sagittal.yaml'


def test_report_writes_the_four_figures(config_path: Path, tmp_path: Path,
                                        capsys: pytest.CaptureFixture) -> None:
    assert report.main(['--config',
                        str(config_path), '--output-dir',
                        str(tmp_path / 'figures')]) == 0
    printed = capsys.readouterr().out.split()
    for name in FIGURES:
        path = tmp_path / 'figures' / name
        assert str(path) in printed
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert 20_000 < len(data) < 5_000_000, f'{name}: {len(data)} bytes'


def test_report_names_a_missing_table(config_path: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture) -> None:
    doc = yaml.safe_load(config_path.read_text())
    doc['model']['urdf'] = str((config_path.parent / doc['model']['urdf']).resolve())
    # its tables resolve to tmp_path/gain_tables/, empty
    moved = tmp_path / 'config' / 'optimize.yaml'
    moved.parent.mkdir()
    moved.write_text(yaml.safe_dump(doc))
    assert report.main(['--config', str(moved), '--output-dir', str(tmp_path / 'figures')]) == 2
    assert 'sagittal_impulse.json' in capsys.readouterr().err


def test_report_names_a_missing_config(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    missing = tmp_path / 'nope.yaml'
    assert report.main(['--config', str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err


@pytest.mark.parametrize('criterion', CRITERIA)
def test_largest_recovered_closes_its_bracket(config_path: Path, criterion: str) -> None:
    config = load_optimize_config(config_path)
    model = config.load_model()
    factory = RolloutFactory(model, replace(config.rollout, horizon=2.5))
    controller = UprightLqr(factory)
    head, resolution = model.head_height(), 0.5
    value = largest_recovered(factory, controller, PushKind.IMPULSE, head, 0.0, criterion,
                              resolution, 30.0)
    assert 0 < value < 30.0
    assert recovers(factory, controller, Push(PushKind.IMPULSE, value, head), criterion)
    assert not recovers(factory, controller, Push(PushKind.IMPULSE, value + resolution, head),
                        criterion)
    coarse = [
        k * COARSE_STEPS * resolution for k in range(1,
                                                     int(value / (COARSE_STEPS * resolution)) + 1)
    ]
    assert all(
        recovers(factory, controller, Push(PushKind.IMPULSE, s, head), criterion) for s in coarse)


def test_benchmark_result_structure(config_path: Path) -> None:
    result = run_benchmark(config_path, cases=['impulse_forward'])
    assert set(result) == {'impulse_forward', 'table_build_seconds'}
    assert result['table_build_seconds'] > 0
    case = result['impulse_forward']
    assert set(case) == {*CONTROLLERS, SUITE}
    for limits in case.values():
        assert set(limits) == set(CRITERIA)
        assert all(isinstance(v, float) and 0 < v <= 30.0 for v in limits.values())
