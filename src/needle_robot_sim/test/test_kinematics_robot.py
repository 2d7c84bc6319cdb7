from __future__ import annotations

import math

import numpy as np
import pytest

from needle_robot_sim.kinematics import JOINT_NAMES, forward_kinematics, needle_direction
from needle_robot_sim.robot import EncoderConfig, quantize


def test_joint_names_order():
    assert JOINT_NAMES == ('rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation',
                           'stylet_insertion')


def test_zero_angles_point_down():
    pose = forward_kinematics([0, 0, 0.05, 0, 0], needle_length=0.2)
    np.testing.assert_allclose(pose.direction, [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(pose.tip, [0, 0, -0.05], atol=1e-15)
    np.testing.assert_allclose(pose.base, [0, 0, 0.15], atol=1e-15)


@pytest.mark.parametrize('q', [[0.3, -0.2, 0.07, 1.0, 0.0], [-0.5, 0.4, 0.0, -2.5, 0.01],
                               [1.2, 0.9, 0.12, 3.1, 0.0]])
def test_orthonormal_rcm_on_line_and_quaternion(q):
    pose = forward_kinematics(q, needle_length=0.2, rcm=[0.1, -0.2, 0.3])
    r = pose.rotation
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(pose.direction, needle_direction(q[0], q[1]), atol=1e-12)
    # RCM on the needle line, between base and tip while 0 <= q <= length
    rcm = np.array([0.1, -0.2, 0.3])
    d = rcm - pose.base
    along = d @ pose.direction
    np.testing.assert_allclose(d - along * pose.direction, 0.0, atol=1e-12)
    assert 0.0 <= along <= 0.2 + 1e-12
    assert np.linalg.norm(pose.tip - pose.base) == pytest.approx(0.2)
    x, y, z, w = pose.quaternion
    assert x * x + y * y + z * z + w * w == pytest.approx(1.0)
    rq = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(rq, r, atol=1e-12)


def test_rotation_spins_about_axis():
    a = forward_kinematics([0.2, 0.3, 0.05, 0.0, 0])
    b = forward_kinematics([0.2, 0.3, 0.05, math.pi, 0])
    np.testing.assert_allclose(a.direction, b.direction, atol=1e-12)
    np.testing.assert_allclose(a.rotation[:, 0], -b.rotation[:, 0], atol=1e-12)


def test_encoder_resolutions_and_quantization():
    res = EncoderConfig().resolution
    assert res[2] == pytest.approx(2e-3 / 8000) == pytest.approx(2.5e-7)
    assert res[0] == pytest.approx(2 * math.pi / 800000)
    rng = np.random.default_rng(1)
    for x in rng.uniform(-0.1, 0.1, 200):
        qv = quantize(x, 2.5e-7)
        assert abs(qv - x) <= 1.25e-7 + 1e-18
        assert abs(qv / 2.5e-7 - round(qv / 2.5e-7)) < 1e-6
