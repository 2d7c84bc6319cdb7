"""needle_common on its own: the robot geometry, the array types, the presets' location."""

from __future__ import annotations

import math

import numpy as np
import pytest

from needle_common.arrays import FloatArray
from needle_common.param_files import config_dir
from needle_common.robot_geometry import (
    INSERTION,
    JOINT_NAMES,
    NEEDLE_LENGTH,
    PITCH,
    YAW,
    needle_axis,
)


def test_joint_order_is_the_contract_order() -> None:
    assert JOINT_NAMES == ('rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation',
                           'stylet_insertion')
    assert (JOINT_NAMES[YAW], JOINT_NAMES[PITCH], JOINT_NAMES[INSERTION]) == (
        'rcm_yaw', 'rcm_pitch', 'needle_insertion')


def test_the_needle_points_down_at_zero_angles_and_the_rcm_stays_on_its_axis() -> None:
    pose = needle_axis([0.0, 0.0, 0.03, 1.0, 0.01], rcm=[0.1, 0.2, 0.3])
    np.testing.assert_allclose(pose.direction, [0.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(pose.tip, [0.1, 0.2, 0.27], atol=1e-15)
    np.testing.assert_allclose(pose.base, [0.1, 0.2, 0.27 + NEEDLE_LENGTH], atol=1e-15)
    tilted = needle_axis([0.3, math.radians(30.0), 0.05, 0.0, 0.0])
    assert np.linalg.norm(tilted.direction) == pytest.approx(1.0)
    np.testing.assert_allclose(np.cross(tilted.tip, tilted.direction), 0.0, atol=1e-15)
    axis: FloatArray = tilted.base - tilted.tip
    assert np.linalg.norm(axis) == pytest.approx(NEEDLE_LENGTH)


def test_five_joint_positions_are_needed() -> None:
    with pytest.raises(ValueError, match='5 entries'):
        needle_axis([0.0, 0.0, 0.0])


def test_the_estimators_presets_are_found() -> None:
    assert (config_dir() / 'porcine_tissue.yaml').is_file()


def test_progress_off_a_terminal_is_one_line_per_stage(capsys) -> None:
    from needle_common.progress import StageLine, progress_bar

    bar = progress_bar(3, 'bags', unit='bag')  # pytest's stderr is no terminal
    assert isinstance(bar, StageLine)
    with bar:
        for _ in range(3):
            bar.update()
    assert capsys.readouterr().err == 'bags: done (3 bag)\n'
    with progress_bar(2, 'quiet', quiet=True) as bar:
        bar.update(2)
    assert capsys.readouterr().err == ''
