"""The optimisation config loader: the shipped file, and every kind of defect naming the file."""
from collections.abc import Callable
import math
from pathlib import Path
from typing import Any

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.push import PushKind
from balance_ros.core.optimization.config import load_optimize_config
import pytest
import yaml


def test_shipped_config_loads(optimize_config_path: Path, repo_root: Path,
                              sagittal_urdf: Path) -> None:
    """
    config/optimize_sagittal.yaml loads with the values written.

    In it (read here with plain YAML).
    """
    raw = yaml.safe_load(optimize_config_path.read_text())
    config = load_optimize_config(optimize_config_path)
    assert config.path == optimize_config_path
    assert config.urdf == sagittal_urdf.resolve()
    assert config.push_frame == raw['model']['push_frame'] == 'head'
    assert config.workers == raw['workers']
    for section, settings in (('rollout', config.rollout), ('optimizer', config.optimizer)):
        for name, value in raw[section].items():
            loaded = getattr(settings, name)
            if isinstance(value, list):
                assert loaded == tuple(
                    tuple(float(x) for x in v) if isinstance(v, list) else float(v)
                    for v in value), name
            else:
                assert loaded == pytest.approx(float(value)), name
    assert isinstance(config.optimizer.max_iterations, int)
    rollout = config.rollout
    assert rollout.substeps == round(rollout.control_period / rollout.physics_dt)
    assert rollout.periods == round(rollout.horizon / rollout.control_period)
    for spec, raw_table in zip(config.tables, raw['tables']):
        assert spec.kind.value == raw_table['kind']
        assert spec.output == (optimize_config_path.parent / raw_table['output']).resolve()
        assert spec.sizes == tuple(float(v) for v in raw_table['sizes'])
        assert spec.heights == pytest.approx((0.5, 1.1, 1.4918))   # 'head' is the head height
        assert spec.directions == pytest.approx((0.0, math.pi))
    assert {spec.output for spec in config.tables} == {
        (repo_root / 'gain_tables' / 'sagittal_impulse.json').resolve(),
        (repo_root / 'gain_tables' / 'sagittal_constant.json').resolve()}
    assert config.load_model().joint_names == ('ankle', 'hip')


@pytest.fixture()
def base_doc(optimize_config_path: Path, sagittal_urdf: Path) -> dict[str, Any]:
    """
    Return the shipped config as a dict.

    With the URDF made absolute so copies can live anywhere.
    """
    doc = yaml.safe_load(optimize_config_path.read_text())
    doc['model']['urdf'] = str(sagittal_urdf.resolve())
    return doc


def _edit(path: tuple[Any, ...], value: Any = None,
          delete: bool = False) -> Callable[[dict], None]:
    """Return an edit that sets (or deletes) the value at a key path of the config document."""
    def apply(doc: dict) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        if delete:
            del target[path[-1]]
        else:
            target[path[-1]] = value
    return apply


EDITS: dict[str, tuple[Callable[[dict], None], str]] = {
    'unknown-rollout-field': (_edit(('rollout', 'horizn'), 4.0), 'unknown field'),
    'unknown-optimizer-field': (_edit(('optimizer', 'learning_rate'), 0.1), 'unknown field'),
    'horizon-not-a-number': (_edit(('rollout', 'horizon'), 'abc'), 'horizon'),
    'horizon-bool': (_edit(('rollout', 'horizon'), True), 'horizon'),
    'iterations-fractional': (_edit(('optimizer', 'max_iterations'), 12.5), 'max_iterations'),
    'weights-not-a-list': (_edit(('rollout', 'state_weight'), 1.0), 'state_weight'),
    'missing-rollout': (_edit(('rollout',), delete=True), "missing section 'rollout'"),
    'missing-optimizer': (_edit(('optimizer',), delete=True), "missing section 'optimizer'"),
    'missing-tables': (_edit(('tables',), delete=True), "missing section 'tables'"),
    'missing-model': (_edit(('model',), delete=True), "missing section 'model'"),
    'model-without-urdf': (_edit(('model', 'urdf'), delete=True), 'urdf'),
    'non-increasing-sizes': (_edit(('tables', 0, 'sizes'), [0, 2, 1, 3]), 'increasing'),
    'repeated-sizes': (_edit(('tables', 1, 'sizes'), [0, 5, 5]), 'increasing'),
    'non-increasing-heights': (_edit(('tables', 0, 'heights'), ['head', 0.5]), 'increasing'),
    'negative-sizes': (_edit(('tables', 0, 'sizes'), [-1, 0, 1]), 'sizes'),
    'sizes-not-numbers': (_edit(('tables', 0, 'sizes'), [0, 'big']), 'sizes'),
    'empty-sizes': (_edit(('tables', 0, 'sizes'), []), 'sizes'),
    'bad-range': (_edit(('tables', 0, 'sizes'), {'start': 0, 'stop': 5, 'step': 0}), 'sizes'),
    'unknown-kind': (_edit(('tables', 0, 'kind'), 'gentle'), 'kind'),
    'missing-output': (_edit(('tables', 0, 'output'), delete=True), 'output'),
    'short-state-weight': (_edit(('rollout', 'state_weight'), [1.0, 1.0, 1.0]), 'weights'),
    'long-torque-weight': (_edit(('rollout', 'torque_weight'), [0.02, 0.02, 0.02]), 'weights'),
    'no-tables': (_edit(('tables',), []), 'tables'),
    'zero-workers': (_edit(('workers',), 0), 'workers'),
    'unknown-solver': (_edit(('optimizer', 'solver'), 'ipopt'), 'optimizer: solver'),
    'solver-not-a-name': (_edit(('optimizer', 'solver'), ['snopt']), 'solver'),
    'negative-delay': (_edit(('rollout', 'actuation_delay'), -1), 'actuation_delay'),
    'fractional-delay': (_edit(('rollout', 'actuation_delay'), 0.5), 'actuation_delay'),
}


@pytest.mark.parametrize('edit', sorted(EDITS))
def test_invalid_config(tmp_path: Path, base_doc: dict[str, Any], edit: str) -> None:
    """Each defect is a ConfigError that names the file (and what is wrong)."""
    change, expected = EDITS[edit]
    change(base_doc)
    path = tmp_path / f'{edit}.yaml'
    path.write_text(yaml.safe_dump(base_doc))
    with pytest.raises(ConfigError) as info:
        load_optimize_config(path)
    message = str(info.value)
    assert str(path) in message
    assert expected in message


def test_unedited_copy_loads(tmp_path: Path, base_doc: dict[str, Any]) -> None:
    """
    The control case: the same copy without an edit loads.

    So the errors above are the edits'.
    """
    path = tmp_path / 'copy.yaml'
    path.write_text(yaml.safe_dump(base_doc))
    config = load_optimize_config(path)
    assert config.table(
        PushKind.IMPULSE).output == (tmp_path / '../gain_tables/sagittal_impulse.json').resolve()


def test_solver_choice(tmp_path: Path, base_doc: dict[str, Any]) -> None:
    """The inner solver defaults to SLSQP and SNOPT can be chosen."""
    path = tmp_path / 'snopt.yaml'
    path.write_text(yaml.safe_dump(base_doc))
    assert load_optimize_config(path).optimizer.solver == 'slsqp'
    base_doc['optimizer']['solver'] = 'snopt'
    path.write_text(yaml.safe_dump(base_doc))
    assert load_optimize_config(path).optimizer.solver == 'snopt'


def test_range_axis(tmp_path: Path, base_doc: dict[str, Any]) -> None:
    """A {start, stop, step} axis expands inclusively."""
    base_doc['tables'][1]['sizes'] = {'start': 0, 'stop': 20, 'step': 5}
    path = tmp_path / 'range.yaml'
    path.write_text(yaml.safe_dump(base_doc))
    assert load_optimize_config(path).table(PushKind.CONSTANT).sizes == (0.0, 5.0, 10.0, 15.0,
                                                                         20.0)


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    """Missing file, invalid YAML and a non-mapping document."""
    missing = tmp_path / 'absent.yaml'
    with pytest.raises(ConfigError, match='not found') as info:
        load_optimize_config(missing)
    assert str(missing) in str(info.value)
    for name, text in (('bad.yaml', 'rollout: [1, 2\n  horizon: :'), ('list.yaml', '- 1\n- 2\n')):
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(ConfigError) as info:
            load_optimize_config(path)
        assert str(path) in str(info.value)
