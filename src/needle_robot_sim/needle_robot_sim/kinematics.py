"""Forward kinematics of the RCM (remote centre of motion) double-parallelogram needle robot.

The double parallelogram (as in the 5-DOF brachytherapy robot of 001, Fig. 1) realises two
rotations about a fixed point, the RCM, which is placed at the needle's skin entry point. Its
forward kinematics is therefore that of a spherical wrist at the RCM followed by a prismatic
joint along the needle axis:

* ``rcm_yaw`` (rad) rotates about the world +z axis, ``rcm_pitch`` (rad) about the yawed +y axis.
* At ``rcm_yaw = rcm_pitch = 0`` the needle points straight down: axis ``u = (0, 0, -1)``.
  In general ``u = (-sin(pitch) cos(yaw), -sin(pitch) sin(yaw), -cos(pitch))``.
* ``needle_insertion`` q (m) is the tip's distance beyond the RCM along ``u`` (+s into tissue):
  ``tip = rcm + q u`` and ``base = tip - needle_length u``; the RCM always lies on the needle
  line (and on the needle itself while ``0 <= q <= needle_length``).
* ``needle_rotation`` (rad) spins the needle (and its bevel) about ``u``.
* ``stylet_insertion`` (m) moves the stylet inside the cannula; it does not change the pose.

The tip frame is ``R = Rz(yaw) Ry(pitch) Rx(pi) Rz(rotation)``: its z axis is ``u``, its x axis
is the bevel direction (world +x at zero angles).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

# the joint names and order, shared with the estimator's views (re-exported here)
from needle_common.robot_geometry import (  # noqa: F401
    INSERTION,
    JOINT_NAMES,
    PITCH,
    ROTATION,
    STYLET,
    YAW,
)


class NeedlePose(NamedTuple):
    """Needle pose from the joint positions (world frame with its origin at the RCM).

    Attributes:
        direction: unit needle axis ``u`` (+s, base to tip).
        tip: tip position [m].
        base: needle base (hub) position [m].
        quaternion: tip orientation as ``(x, y, z, w)`` (ROS order).
        rotation: 3x3 rotation matrix of the tip frame (columns: bevel x, y, axis z).

    """

    direction: np.ndarray
    tip: np.ndarray
    base: np.ndarray
    quaternion: np.ndarray
    rotation: np.ndarray


@njit(cache=True)
def rotation_matrix_into(yaw: float, pitch: float, roll: float, out: np.ndarray) -> None:
    """Write the tip frame ``Rz(yaw) Ry(pitch) Rx(pi) Rz(roll)`` into ``out`` (3x3)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    # Rz(yaw) Ry(pitch) Rx(pi): columns (cy cp, sy cp, -sp), (sy, -cy, 0), (-cy sp, -sy sp, -cp)
    ax0, ax1, ax2 = cy * cp, sy * cp, -sp
    ay0, ay1, ay2 = sy, -cy, 0.0
    az0, az1, az2 = -cy * sp, -sy * sp, -cp
    # times Rz(roll): x' = cr x + sr y, y' = -sr x + cr y
    out[0, 0] = cr * ax0 + sr * ay0
    out[1, 0] = cr * ax1 + sr * ay1
    out[2, 0] = cr * ax2 + sr * ay2
    out[0, 1] = -sr * ax0 + cr * ay0
    out[1, 1] = -sr * ax1 + cr * ay1
    out[2, 1] = -sr * ax2 + cr * ay2
    out[0, 2] = az0
    out[1, 2] = az1
    out[2, 2] = az2


@njit(cache=True)
def quaternion_from_matrix_into(r: np.ndarray, out: np.ndarray) -> None:
    """Write the unit quaternion ``(x, y, z, w)`` of rotation matrix ``r`` into ``out``."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        out[3] = 0.25 * s
        out[0] = (r[2, 1] - r[1, 2]) / s
        out[1] = (r[0, 2] - r[2, 0]) / s
        out[2] = (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        out[3] = (r[2, 1] - r[1, 2]) / s
        out[0] = 0.25 * s
        out[1] = (r[0, 1] + r[1, 0]) / s
        out[2] = (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        out[3] = (r[0, 2] - r[2, 0]) / s
        out[0] = (r[0, 1] + r[1, 0]) / s
        out[1] = 0.25 * s
        out[2] = (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        out[3] = (r[1, 0] - r[0, 1]) / s
        out[0] = (r[0, 2] + r[2, 0]) / s
        out[1] = (r[1, 2] + r[2, 1]) / s
        out[2] = 0.25 * s
    if out[3] < 0.0:  # canonical hemisphere, so equal poses give equal quaternions
        for i in range(4):
            out[i] = -out[i]


@njit(cache=True)
def tip_pose_into(
    q: np.ndarray, rcm: np.ndarray, work: np.ndarray, position: np.ndarray, quat: np.ndarray
) -> None:
    """Allocation-free tip pose for the simulator step.

    Args:
        q: joint positions (JOINT_NAMES order; rad, rad, m, rad, m).
        rcm: RCM position in the world frame [m] (3,).
        work: scratch 3x3 array.
        position: output tip position [m] (3,).
        quat: output quaternion (x, y, z, w) (4,).

    """
    rotation_matrix_into(q[0], q[1], q[3], work)
    for i in range(3):
        position[i] = rcm[i] + q[2] * work[i, 2]
    quaternion_from_matrix_into(work, quat)


def needle_direction(yaw: float, pitch: float) -> np.ndarray:
    """Return the unit needle axis (+s) for the two RCM angles [rad]; (0, 0, -1) at zero."""
    return np.array(
        [-math.sin(pitch) * math.cos(yaw), -math.sin(pitch) * math.sin(yaw), -math.cos(pitch)]
    )


def forward_kinematics(
    joint_positions: np.ndarray | list[float],
    *,
    needle_length: float = 0.2,
    rcm: np.ndarray | list[float] | None = None,
) -> NeedlePose:
    """Needle pose for joint positions in JOINT_NAMES order.

    Args:
        joint_positions: (rcm_yaw [rad], rcm_pitch [rad], needle_insertion [m],
            needle_rotation [rad], stylet_insertion [m]).
        needle_length: needle length from hub (base) to tip [m].
        rcm: RCM position in the world frame [m]; the origin by default.

    Returns:
        The needle pose (see :class:`NeedlePose`).

    """
    q = np.asarray(joint_positions, dtype=float)
    if q.shape != (5,):
        raise ValueError(f'joint_positions must have 5 entries, got shape {q.shape}')
    centre = np.zeros(3) if rcm is None else np.asarray(rcm, dtype=float)
    rot = np.empty((3, 3))
    rotation_matrix_into(float(q[0]), float(q[1]), float(q[3]), rot)
    quat = np.empty(4)
    quaternion_from_matrix_into(rot, quat)
    direction = rot[:, 2].copy()
    tip = centre + q[2] * direction
    base = tip - needle_length * direction
    return NeedlePose(direction, tip, base, quat, rot)
