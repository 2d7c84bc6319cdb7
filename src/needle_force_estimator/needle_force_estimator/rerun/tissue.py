"""The tissue slab of the 3D view: its geometry, and its surface found from the truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ['TissueSlab', 'estimate_surface_offset']


@dataclass(frozen=True)
class TissueSlab:
    """Tissue slab drawn in the 3D view (world frame, origin at the RCM, z up).

    Attributes:
        surface_offset: distance from the RCM down to the tissue surface [m].
        thickness: slab thickness [m].
        width: lateral extent of the drawn slab [m].

    """

    surface_offset: float
    thickness: float = 0.12
    width: float = 0.15


def estimate_surface_offset(
    insertion_stamps: np.ndarray,
    insertion: np.ndarray,
    depth_stamps: np.ndarray,
    tip_depth: np.ndarray,
) -> float | None:
    """Distance RCM -> tissue surface along the needle from insertion and tip-depth samples.

    ``tip_depth = insertion - surface_offset`` (ros-contract.md, InsertionTruth), so the offset
    is the median of ``insertion(t) - tip_depth(t)`` at the depth stamps.

    Args:
        insertion_stamps: stamps of the insertion samples [s], increasing.
        insertion: needle_insertion joint positions [m].
        depth_stamps: stamps of the tip-depth samples [s].
        tip_depth: tip depths [m].

    Returns:
        The offset [m], or None without overlapping samples.

    """
    if len(insertion_stamps) < 2 or len(depth_stamps) == 0:
        return None
    inside = (depth_stamps >= insertion_stamps[0]) & (depth_stamps <= insertion_stamps[-1])
    if not inside.any():
        return None
    q = np.interp(depth_stamps[inside], insertion_stamps, insertion)
    return float(np.median(q - tip_depth[inside]))
