"""Tests of the shared parameter helpers (no ROS needed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from needle_common.param_files import config_dir, load_parameter_file
from needle_common.params import (
    ConfigError,
    as_float,
    as_float_pair,
    check_choice,
    check_hurwitz,
    check_nonzero,
    check_range,
    check_unknown,
)


def test_config_error_is_value_error() -> None:
    assert issubclass(ConfigError, ValueError)


@pytest.mark.parametrize('value', [True, '1.0', None, [1.0], math.nan, math.inf, -math.inf])
def test_as_float_rejects(value: object) -> None:
    with pytest.raises(ConfigError, match=r'^x='):
        as_float('x', value)


def test_as_float_accepts_int_and_numpy() -> None:
    assert as_float('x', 3) == 3.0
    assert isinstance(as_float('x', np.float32(2.5)), float)


def test_check_range_messages() -> None:
    with pytest.raises(ConfigError, match=r'^epsilon=-1\.0: must be > 0\.0$'):
        check_range('epsilon', -1.0, greater_than=0.0)
    with pytest.raises(ConfigError, match=r'^mass=20\.0: must be <= 10\.0 \(too heavy\)$'):
        check_range('mass', 20.0, at_most=10.0, reason='too heavy')
    with pytest.raises(ConfigError, match=r'must be >= 0\.0'):
        check_range('sigma1', -0.1, at_least=0.0)
    with pytest.raises(ConfigError, match=r'must be < 1\.0'):
        check_range('ratio', 1.0, less_than=1.0)
    assert check_range('x', 0.0, at_least=0.0, at_most=0.0) == 0.0


def test_check_nonzero() -> None:
    with pytest.raises(ConfigError, match=r'^joint_scale=0\.0: must be != 0$'):
        check_nonzero('joint_scale', 0.0)
    assert check_nonzero('joint_scale', -2) == -2.0


def test_pairs_and_hurwitz() -> None:
    assert as_float_pair('g', [1, 2.5]) == (1.0, 2.5)
    assert as_float_pair('g', np.array([1.0, 2.0])) == (1.0, 2.0)
    for bad in ([1.0], [1.0, 2.0, 3.0], 'ab', 5.0, [1.0, math.nan], [1.0, 'x']):
        with pytest.raises(ConfigError, match=r'^g='):
            as_float_pair('g', bad)
    with pytest.raises(
        ConfigError,
        match=r'^slow_gains=\[9\.0, -1\.0\]: a2 must be > 0 '
        r'\(s\^2 \+ a1 s \+ a2 must be Hurwitz\)$',
    ):
        check_hurwitz('slow_gains', [9.0, -1.0])
    with pytest.raises(ConfigError, match=r'a1 must be > 0'):
        check_hurwitz('fast_gains', [0.0, 400.0])


def test_check_choice() -> None:
    assert check_choice('model', 'II', ('I', 'II')) == 'II'
    with pytest.raises(ConfigError, match=r"^model='IV': must be one of 'I', 'II'$"):
        check_choice('model', 'IV', ('I', 'II'))
    with pytest.raises(ConfigError, match=r'^model=2: must be one of'):
        check_choice('model', 2, ('I', 'II'))


def test_check_unknown() -> None:
    check_unknown({'a': 1, 'use_sim_time': True, 'qos_overrides./x.depth': 3}, ['a'])
    with pytest.raises(ConfigError, match=r'^sigma_0=1\.0: unknown parameter for friction'):
        check_unknown({'sigma_0': 1.0}, ['sigma0'], context='friction')


def test_load_parameter_file_merges_wildcard_first(tmp_path: Path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text(
        'friction_estimator:\n'
        '  ros__parameters:\n'
        '    model: II\n'
        '    nested:\n'
        '      value: 2.0\n'
        '/**:\n'
        '  ros__parameters:\n'
        '    model: I\n'
        '    use_sim_time: true\n'
        'other_node:\n'
        '  ros__parameters:\n'
        '    model: karnopp\n'
    )
    params = load_parameter_file(path, 'friction_estimator')
    assert params == {'model': 'II', 'use_sim_time': True, 'nested.value': 2.0}
    assert load_parameter_file(path, 'unlisted') == {'model': 'I', 'use_sim_time': True}


def test_load_parameter_file_slash_name(tmp_path: Path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text('/velocity_observer:\n  ros__parameters:\n    epsilon: 2.0\n')
    assert load_parameter_file(path, 'velocity_observer') == {'epsilon': 2.0}


def test_load_parameter_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='parameter file'):
        load_parameter_file(tmp_path / 'missing.yaml', 'n')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('n: [1, 2\n')
    with pytest.raises(ConfigError, match='parameter file'):
        load_parameter_file(bad, 'n')
    other = tmp_path / 'other.yaml'
    other.write_text('m:\n  ros__parameters:\n    a: 1\n')
    with pytest.raises(ConfigError, match=r"no entry for node 'n'"):
        load_parameter_file(other, 'n')
    flat = tmp_path / 'flat.yaml'
    flat.write_text('n:\n  a: 1\n')
    with pytest.raises(ConfigError, match='ros__parameters'):
        load_parameter_file(flat, 'n')


def test_config_dir_holds_presets() -> None:
    directory = config_dir()
    assert directory.is_dir()
    assert (directory / 'paper_case1.yaml').is_file()
    assert (directory / 'paper_observer_gelatin.yaml').is_file()


# --------------------------------------------------------------------------- the schema


def test_schema_is_the_one_source_of_ranges() -> None:
    """Validation, descriptor ranges and range text come from the same field metadata."""
    from needle_force_estimator.core.cutting_config import CuttingConfig
    from needle_force_estimator.core.friction_config import FrictionConfig
    from needle_force_estimator.core.observer_config import ObserverConfig

    cutting = CuttingConfig.schema()
    assert cutting['max_wait'].ros_range() == (0.0, 1.0)
    assert cutting['max_wait'].range_text() == '[0, 1]'
    with pytest.raises(ConfigError, match=r'^max_wait=2\.0: must be <= 1\.0$'):
        CuttingConfig(max_wait=2.0)
    assert cutting['puncture_smoothing'].range_text() == '[1, 10000]'
    with pytest.raises(ConfigError, match=r'^puncture_smoothing=10001: must be <= 10000$'):
        CuttingConfig(puncture_smoothing=10001)
    assert cutting['buffer_capacity'].range_text() == '[2, 10000000]'
    friction = FrictionConfig.schema()
    assert 'lambda' in friction and friction['lambda'].field == 'shape_exponent'
    assert friction['sigma0'].unit == 'N/m' and friction['sigma0'].range_text() == '> 0'
    with pytest.raises(ConfigError, match=r'^lambda=0\.0: must be > 0\.0$'):
        FrictionConfig.from_parameters({'lambda': 0.0})
    assert FrictionConfig.from_parameters({'lambda': 2.5}).shape_exponent == 2.5
    assert FrictionConfig().to_parameters()['lambda'] == 5.0
    observer = ObserverConfig.schema()
    assert observer['fast_gains'].range_text() == 'a1 > 0, a2 > 0'
    assert ObserverConfig().to_parameters()['fast_gains'] == [40.0, 400.0]
    for cls in (ObserverConfig, FrictionConfig, CuttingConfig):
        for name, spec in cls.schema().items():
            assert spec.description, (cls.__name__, name)
            assert spec.check(name, spec.default) is not None
            if cls is FrictionConfig and name == 'tissue_damping':
                # alone, the old form of the rigid tissue: refused with the line to write
                with pytest.raises(ConfigError, match="write 'tissue: rigid'"):
                    cls.from_parameters({name: spec.default})
                continue
            cls.from_parameters({name: spec.default})


def test_check_unknown_names_the_closest() -> None:
    from needle_common.params import closest_name, unknown_message

    assert closest_name('modle', ['model', 'mass']) == 'model'
    assert closest_name('xyz', ['model']) is None
    assert unknown_message('modle', ['model'], context='friction_estimator') == (
        "modle: unknown parameter of friction_estimator; did you mean 'model'?")
    with pytest.raises(ConfigError, match=r"did you mean 'sigma0'\?$"):
        check_unknown({'sigma_0': 1.0}, ['sigma0', 'sigma1'])


def test_stage_parameters_merge_in_order(tmp_path: Path) -> None:
    from needle_common.param_files import stage_parameters
    from needle_force_estimator.offline.whole_bag import load_configs

    first = tmp_path / 'a.yaml'
    first.write_text('/**/friction_estimator:\n  ros__parameters:\n    model: II\n'
                     '    sigma0: 2000.0\n/**/cutting_estimator:\n  ros__parameters:\n'
                     '    mass: 0.02\n    qos_overrides./needle/wrench.subscription.depth: 9\n')
    second = tmp_path / 'b.yaml'
    second.write_text('needle_pipeline:\n  ros__parameters:\n    friction:\n      sigma0: 3000.0\n'
                      '/**/cutting_estimator:\n  ros__parameters:\n    mass: 0.03\n')
    staged = stage_parameters([first, second])
    assert staged['friction'] == {'model': 'II', 'sigma0': 3000.0}
    assert staged['cutting'] == {'mass': 0.03}
    assert staged[''] == {'qos_overrides./needle/wrench.subscription.depth': 9}
    configs = load_configs([first, second])
    assert (configs.friction.model, configs.friction.sigma0, configs.cutting.mass) == (
        'II', 3000.0, 0.03)
    assert load_configs([second, first]).cutting.mass == 0.02


def test_stage_parameters_refuse_misspellings(tmp_path: Path) -> None:
    from needle_force_estimator.offline.whole_bag import load_configs

    section = tmp_path / 'section.yaml'
    section.write_text('/**/cuting_estimator:\n  ros__parameters:\n    mass: 0.02\n')
    with pytest.raises(ConfigError, match=r"section '/\*\*/cuting_estimator' names no node; "
                                          r"did you mean 'cutting_estimator'\?"):
        load_configs(section)
    key = tmp_path / 'key.yaml'
    key.write_text('/**/friction_estimator:\n  ros__parameters:\n    modle: II\n')
    with pytest.raises(ConfigError, match=r"modle: unknown parameter of friction_estimator; "
                                          r"did you mean 'model'\?"):
        load_configs(key)
    prefixed = tmp_path / 'prefixed.yaml'
    prefixed.write_text('needle_pipeline:\n  ros__parameters:\n    friction.sigma_0: 1.0\n')
    with pytest.raises(ConfigError, match=r"did you mean 'sigma0'\?"):
        load_configs(prefixed)
    other = tmp_path / 'other.yaml'  # another node's section is not a typo of ours
    other.write_text('/**/camera_driver:\n  ros__parameters:\n    fps: 30\n'
                     '/**/cutting_estimator:\n  ros__parameters:\n    mass: 0.02\n')
    assert load_configs(other).cutting.mass == 0.02
    with pytest.raises(ConfigError, match=r'no such file'):
        load_configs(tmp_path / 'missing.yaml')


def test_help_text_lists_every_parameter() -> None:
    pytest.importorskip('rclpy')
    from needle_force_estimator.ros import friction_node, pipeline_node

    text = friction_node.help_text()
    assert 'sigma0 [N/m] = 1203.0, > 0' in text and 'in   velocity' in text
    text = pipeline_node.help_text()
    for stage, cls in pipeline_node.STAGES:
        for name in cls.schema():
            assert f'  {stage}.{name}' in text


def test_a_malformed_parameter_file_is_named_with_its_line_and_column(tmp_path) -> None:
    from needle_common.param_files import read_parameter_document

    path = tmp_path / 'bad.yaml'
    path.write_text('/**/friction_estimator:\n  ros__parameters:\n'
                    '    fast_gains: [40.0, 400.0\n    model: II\n')
    with pytest.raises(ConfigError, match=rf'^parameter file {path}:4:10: expected'):
        read_parameter_document(path)


def test_a_shared_section_reaches_the_stages_that_declare_its_keys(tmp_path) -> None:
    from needle_common.param_files import stage_parameters

    known = {'observer': ('fast_gains', 'joint'), 'friction': ('model', 'sigma0'),
             'cutting': ('mass',)}
    path = tmp_path / 'shared.yaml'
    path.write_text('/**:\n  ros__parameters:\n    fast_gains: [40.0, 400.0]\n'
                    '    friction.model: II\n    preset: porcine_liver\n'
                    '/**/friction_estimator:\n  ros__parameters:\n    sigma0: 900.0\n')
    staged = stage_parameters([path], known=known)
    assert staged['observer'] == {'fast_gains': [40.0, 400.0]}
    assert staged['friction'] == {'model': 'II', 'sigma0': 900.0}  # preset: another node's
    path.write_text('/**:\n  ros__parameters:\n    sigam0: 5.0\n')
    with pytest.raises(ConfigError, match="sigam0: unknown parameter.*did you mean 'sigma0'"):
        stage_parameters([path], known=known)
