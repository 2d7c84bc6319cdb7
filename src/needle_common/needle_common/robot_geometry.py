"""The needle robot's geometry as data: joint names and order, the needle pose at the RCM.

Read by the simulator (``needle_robot_sim.kinematics``, whose compiled step kernel computes the
same pose allocation-free) and by the estimator's Rerun view (the 3D robot), so neither package
imports the other. The robot is the RCM (remote centre of motion) double parallelogram of 001
Fig. 1: a spherical wrist at the RCM, placed at the skin entry point, then a prismatic joint along
the needle axis:

* ``rcm_yaw`` (rad) about the world +z axis, ``rcm_pitch`` (rad) about the yawed +y axis; at zero
  the needle points straight down, ``u = (0, 0, -1)``; in general
  ``u = (-sin(pitch) cos(yaw), -sin(pitch) sin(yaw), -cos(pitch))``.
* ``needle_insertion`` q (m): the tip's distance beyond the RCM along ``u``:
  ``tip = rcm + q u``, ``base = tip - needle_length u``.
* ``needle_rotation`` (rad) spins the needle about ``u``; ``stylet_insertion`` (m) moves the
  stylet inside the cannula. Neither changes the axis, the tip or the hub.

World frame: origin at the RCM, z up; lengths in metres.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from .arrays import FloatArray

__all__ = ['INSERTION', 'JOINT_NAMES', 'NEEDLE_LENGTH', 'PITCH', 'ROTATION', 'STYLET', 'YAW',
           'NeedleAxis', 'needle_axis']


#: Joint names in the order of every joint array (docs/contract.md, Joint states).
JOINT_NAMES: tuple[str, ...] = (
    'rcm_yaw',
    'rcm_pitch',
    'needle_insertion',
    'needle_rotation',
    'stylet_insertion',
)

#: Index of each joint in the joint arrays.
YAW, PITCH, INSERTION, ROTATION, STYLET = range(5)

#: Needle length from hub (base) to tip [m], the simulator's default.
NEEDLE_LENGTH = 0.2


class NeedleAxis(NamedTuple):
    """The needle's axis, tip and hub for joint positions (world frame, origin at the RCM).

    Attributes:
        direction: unit needle axis ``u`` (+s, base to tip).
        tip: tip position [m].
        base: needle base (hub) position [m].

    """

    direction: FloatArray
    tip: FloatArray
    base: FloatArray


def needle_axis(joint_positions: npt.ArrayLike, *, needle_length: float = NEEDLE_LENGTH,
                rcm: npt.ArrayLike | None = None) -> NeedleAxis:
    """Needle axis, tip and hub for joint positions in :data:`JOINT_NAMES` order.

    Args:
        joint_positions: (rcm_yaw [rad], rcm_pitch [rad], needle_insertion [m],
            needle_rotation [rad], stylet_insertion [m]).
        needle_length: needle length from hub to tip [m].
        rcm: RCM position in the world frame [m]; the origin by default.

    Raises:
        ValueError: Not five joint positions.

    """
    q = np.asarray(joint_positions, dtype=float)
    if q.shape != (5,):
        raise ValueError(f'joint_positions must have 5 entries, got shape {q.shape}')
    centre = np.zeros(3) if rcm is None else np.asarray(rcm, dtype=float)
    yaw, pitch = float(q[YAW]), float(q[PITCH])
    sin_pitch = np.sin(pitch)
    direction = np.array([-np.cos(yaw) * sin_pitch, -np.sin(yaw) * sin_pitch, -np.cos(pitch)])
    tip = centre + q[INSERTION] * direction
    return NeedleAxis(direction, tip, tip - needle_length * direction)
