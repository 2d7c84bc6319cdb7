"""Tests of the shared parameter helpers (no ROS needed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from needle_force_estimator.params import (
    ConfigError,
    as_float,
    as_float_pair,
    check_choice,
    check_hurwitz,
    check_nonzero,
    check_range,
    check_unknown,
    config_dir,
    load_parameter_file,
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
    assert (directory / 'friction_case1.yaml').is_file()
    assert (directory / 'observer_gelatin.yaml').is_file()
