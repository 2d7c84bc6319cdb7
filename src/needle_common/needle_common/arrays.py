"""The array types the suite's numpy code is annotated with (numpy.typing), in one place."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ['BoolArray', 'FloatArray', 'IntArray']

#: float64 arrays (any shape; the docstrings say which, and the units).
FloatArray = npt.NDArray[np.float64]
#: Boolean masks.
BoolArray = npt.NDArray[np.bool_]
#: int64 arrays (indexes, nanosecond times).
IntArray = npt.NDArray[np.int64]
