"""The shaft's contact length tracked from the insertion (the friction stage's ``tracked`` mode).

No rclpy; configured by :class:`~.friction_config.FrictionConfig`.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray
from needle_common.params import check_range

from .friction_config import FrictionConfig

__all__ = ['ContactTracker']


class ContactTracker:
    """Shaft length in contact with the tissue, from the insertion position.

    - ``'fixed'``: always ``contact_length`` (the identification set-up: the needle passes
      through a phantom of known thickness).
    - ``'tracked'``: ``L = clip(position - entry_position, 0, tissue_thickness)``, the cap only
      when ``tissue_thickness > 0`` (the tip has left through the far face; L stays at the
      thickness until it re-enters on retraction).
    - ``'detected'``: as ``'tracked'`` with the entry position set at run time by
      :meth:`set_entry` (e.g. when the cutting estimator detects the puncture); 0 until then.

    Args:
        config: Friction parameters (the contact fields are used).

    """

    def __init__(self, config: FrictionConfig | None = None) -> None:
        """Create a tracker; in ``'detected'`` mode no entry is known yet."""
        self._config = config if config is not None else FrictionConfig()
        self._mode = self._config.contact_mode
        self._thickness = self._config.tissue_thickness
        self._entry: float | None = (
            None if self._mode == 'detected' else self._config.entry_position
        )

    @property
    def entry_position(self) -> float | None:
        """Insertion position [m] of the tissue surface, ``None`` while undetected."""
        return self._entry

    def set_entry(self, position: float) -> None:
        """Set the insertion position [m] at which the tip entered the tissue.

        Raises:
            ConfigError: If the position is not finite.

        """
        self._entry = check_range('entry_position', position)

    def clear_entry(self) -> None:
        """Forget a detected entry (``'detected'`` mode: contact is 0 again until set)."""
        if self._mode == 'detected':
            self._entry = None

    def contact_length(self, position: float) -> float:
        """Return the contact length L [m] at an insertion position [m] (NaN if not finite)."""
        if self._mode == 'fixed':
            return self._config.contact_length
        if not math.isfinite(position):
            return math.nan
        if self._entry is None:
            return 0.0
        length = position - self._entry
        if length < 0.0:
            return 0.0
        if self._thickness > 0.0 and length > self._thickness:
            return self._thickness
        return length

    def contact_lengths(self, positions: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`contact_length` (with the current entry) over positions [m]."""
        position_array = np.asarray(positions, dtype=np.float64)
        if self._mode == 'fixed':
            return np.full(position_array.shape, self._config.contact_length)
        if self._entry is None:
            return np.where(np.isfinite(position_array), 0.0, np.nan)
        upper = self._thickness if self._thickness > 0.0 else np.inf
        return np.clip(position_array - self._entry, 0.0, upper)
