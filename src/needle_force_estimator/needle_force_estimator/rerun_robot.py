"""The 5-DOF needle robot drawn in the Rerun 3D view, posed by the simulator's kinematics.

The pose (needle axis, tip, hub) comes from `needle_robot_sim.kinematics.forward_kinematics`,
imported on first use (`load_forward_kinematics`): the estimator package does not require the
simulator, and without it the 3D view is left out (one warning). The links around it are a
schematic of the double-parallelogram RCM mechanism (001 Fig. 1), not measured dimensions:

* a fixed base on the yaw axis (world z through the RCM) and the yaw link;
* two parallelograms in the yawed plane whose cranks stay parallel to the needle: the first
  between the pivots ``P0 = rcm + 2 b v`` and ``P1 = rcm + b v`` (``v`` the fixed base link
  direction), the second between ``P1`` and the RCM, so its output link lies on the needle
  axis through the RCM for every pitch -- the remote centre of motion;
* the output link carries the insertion rail; the carriage sits on it at the needle hub.

World frame: origin at the RCM, z up; lengths in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

__all__ = ['RobotDrawing', 'load_forward_kinematics', 'robot_drawing']

#: Parallelogram base link length b [m] (pivot spacing on the fixed base link).
BASE_LINK = 0.09
#: Angle of the base link from the yaw axis [rad].
BASE_TILT = math.radians(35.0)
#: Crank length of the first parallelogram [m], and the output link beyond it [m].
CRANK = 0.24
OUTPUT = 0.10
#: The rail reaches this far from the RCM towards the tissue [m] (along the needle).
RAIL_END = 0.06
#: Half width of the drawn carriage [m].
CARRIAGE = 0.018


class RobotDrawing(NamedTuple):
    """Line strips and joint points of one robot pose (world frame [m]).

    Attributes:
        links: the base, yaw link and parallelogram links, one polyline each.
        rail: the insertion rail on the output link (start, end).
        carriage: the carriage across the rail at the needle hub (start, end).
        joints: pivot points (yaw joint, parallelogram pivots).

    """

    links: list[np.ndarray]
    rail: np.ndarray
    carriage: np.ndarray
    joints: np.ndarray


def load_forward_kinematics() -> Callable[..., Any] | None:
    """``needle_robot_sim.kinematics.forward_kinematics``, or None without the simulator."""
    try:
        from needle_robot_sim.kinematics import forward_kinematics
    except ImportError:
        return None
    return forward_kinematics  # type: ignore[no-any-return]


def robot_drawing(yaw: float, direction: np.ndarray, base: np.ndarray,
                  rcm: np.ndarray) -> RobotDrawing:
    """Schematic links for a needle pose.

    Args:
        yaw: ``rcm_yaw`` [rad] (the yawed plane holds the needle and the parallelograms).
        direction: unit needle axis ``u`` (base to tip), from the forward kinematics.
        base: needle hub position [m], from the forward kinematics.
        rcm: RCM position [m].

    Returns:
        The drawing.

    """
    u = np.asarray(direction, dtype=float)
    k = -u  # from the tissue towards the hub
    z = np.array([0.0, 0.0, 1.0])
    e = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    v = math.cos(BASE_TILT) * z - math.sin(BASE_TILT) * e
    p0 = rcm + 2 * BASE_LINK * v
    p1 = rcm + BASE_LINK * v
    yaw_joint = rcm + (p0[2] - rcm[2] + 0.06) * z
    ground = yaw_joint + 0.06 * z
    c0, c1 = p0 + CRANK * k, p1 + CRANK * k
    o0, o1 = rcm + CRANK * k, rcm + (CRANK + OUTPUT) * k
    links = [
        np.array([ground, yaw_joint, p0]),  # fixed base and yaw link
        np.array([p0, p1]),  # base link of the first parallelogram
        np.array([p0, c0, c1, p1]),  # first parallelogram: cranks parallel to the needle
        np.array([c1, p1 + (CRANK + OUTPUT) * k]),  # second parallelogram's crank
        np.array([c1, o0]),  # its couplers, parallel to the base link
        np.array([p1 + (CRANK + OUTPUT) * k, o1]),
    ]
    side = np.cross(k, np.array([-math.sin(yaw), math.cos(yaw), 0.0]))
    side /= max(float(np.linalg.norm(side)), 1e-12)
    hub = np.asarray(base, dtype=float)
    rail = np.array([o1, rcm + RAIL_END * k])
    carriage = np.array([hub - CARRIAGE * side, hub + CARRIAGE * side])
    joints = np.array([yaw_joint, p0, p1, c0, c1, o0, o1])
    return RobotDrawing(links, rail, carriage, joints)
