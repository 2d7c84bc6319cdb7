"""The cutting estimator's configuration, phases and per-sample output (no rclpy).

:class:`CuttingConfig` is ``cutting_estimator``'s parameter schema (each field's unit, range and
description: :func:`needle_common.params.param`); :class:`Phase` the motion phases it reports
(the ``needle_msgs/CuttingForce`` constants); :class:`CuttingOutput` one wrench sample's
estimate. The estimator is in :mod:`.cutting`, its batch path in :mod:`.cutting_batch`; the
model and the puncture detector are described in ``docs/models.md`` (Cutting force).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray
from needle_common.params import ParameterConfig, param

__all__ = ['ONSET_FRACTION', 'CuttingConfig', 'CuttingError', 'CuttingOutput', 'Phase',
           'drop_saturated', 'saturated']


#: The contact onset is where the smoothed force was still within this fraction of
#: ``puncture_min_force`` above its trough (20 mN at the default 0.2 N: above the smoothed noise).
ONSET_FRACTION = 0.1


class CuttingError(ValueError):
    """A cutting-core call was made in a state that does not allow it."""


class Phase(IntEnum):
    """Insertion phase; the values are ``needle_msgs/CuttingForce`` ``PHASE_*`` constants."""

    OUTSIDE = 0
    DEFORMING = 1
    CUTTING = 2
    SLIDING = 3
    RETRACTING = 4
    STOPPED = 5


@dataclass(frozen=True)
class CuttingConfig(ParameterConfig):
    """Parameters of the cutting estimator node (``cutting_estimator``); SI units.

    Each field's unit, range and description are its :func:`~.params.param` schema entry
    (``CuttingConfig.schema()``; tabulated in ``docs/parameters.md``).
    """

    mass: float = param(0.044058, 'kg', 'Mass m of the needle assembly beyond the F/T sensor '
                        '(needle + holder); 0.044058 (18 GA, needle A) and 0.013128 (22 GA, '
                        'needle B) in the presets (002).', low=0.0, high=10.0, low_open=True)
    tare_samples: int = param(50, 'samples', 'force.z samples averaged into the F/T bias, at '
                              'start and on every ~/tare request; 0 = no automatic tare at '
                              'start.', low=0)
    tare_max_velocity: float = param(1e-3, 'm/s', 'A sample counts for the tare only while '
                                     '|v_f| is at most this (and the tip is outside the tissue).',
                                     low=0.0, advanced=True)
    tare_max_force: float = param(0.05, 'N', 'Largest deviation of a tare sample from the mean '
                                  'so far; a larger one restarts the tare.', low=0.0,
                                  low_open=True, advanced=True)
    max_wait: float = param(0.02, 's', 'How long past its stamp a wrench sample may wait for '
                            'an estimate at or after that stamp.', low=0.0, high=1.0)
    max_estimate_age: float = param(0.05, 's', 'An estimate further than this from the wrench '
                                    'stamp is stale.', low=0.0, high=10.0, low_open=True,
                                    advanced=True)
    entry_position: float = param(0.0, 'm', 'Insertion position at which the tip reaches the '
                                  'tissue surface; tip_depth = position - entry_position.')
    stop_velocity: float = param(2e-4, 'm/s', '|v_f| at or below this is "stopped".',
                                 low=0.0, low_open=True)
    track_tolerance: float = param(5e-5, 'm', 'The tip counts as advancing into uncut tissue '
                                   'while tip_depth >= max_depth - track_tolerance.', low=0.0,
                                   advanced=True)
    puncture_min_force: float = param(0.2, 'N', 'Rise of the smoothed F_int above its trough '
                                      'needed before a drop can be a puncture.', low=0.0,
                                      low_open=True)
    puncture_drop: float = param(0.1, 'N', 'Drop below the recent maximum that makes a '
                                 'puncture.', low=0.0, low_open=True)
    puncture_window: float = param(0.05, 's', 'The drop must happen within this time of the '
                                   'maximum.', low=0.0, low_open=True)
    puncture_smoothing: int = param(5, 'samples', 'Length of the moving average on F_int used '
                                    'by the puncture detector.', low=1, high=10000, advanced=True)
    puncture_speed_ratio: float = param(0.7, '-', 'At the drop the needle must still advance at '
                                        'least this fraction of its speed at the maximum.',
                                        low=0.0, high=1.0, advanced=True)
    puncture_step: float = param(0.0, 'N', 'The first puncture (the surface) also where the '
                                 'unsmoothed force.z - m a departs from the line through its '
                                 'last two samples by at least this, up or down, after the '
                                 'rise the drop needs and at its speed (not on the sample '
                                 'after such a step); there, if the friction had no shaft '
                                 'contact yet, the tip force is held at most at the previous '
                                 "sample's; 0 = off (003: the drop only).", low=0.0)
    buffer_capacity: int = param(1000, 'rows', 'Rows of the estimate ring buffer (1000 = 1 s '
                                 'of 1 kHz estimates); read-only at run time.', low=2,
                                 high=10_000_000, advanced=True)
    stamp_tolerance: float = param(1e-6, 's', 'Two stamps closer than this are the same stamp.',
                                   low=0.0, high=1e-3, advanced=True)
    force_range: float = param(9.0, 'N', "The F/T sensor's calibrated force range (ATI SI-9: "
                               '9 N, the simulated sensor\'s): a force.z reading at or beyond '
                               'it is saturated (or garbage, e.g. 1e9 N) and is dropped, '
                               'counted, like a non-finite one.', low=0.0, low_open=True)

    def __post_init__(self) -> None:
        """Validate and normalise every field (raises ConfigError)."""
        self.validate_schema()


def saturated(force_z: float, force_range: float) -> bool:
    """True when a force.z reading [N] is at or beyond the sensor's range (not a measurement)."""
    return abs(force_z) >= force_range


def drop_saturated(force_z: npt.ArrayLike, force_range: float) -> FloatArray:
    """force.z [N] with saturated readings replaced by NaN: every path drops them as non-finite."""
    values = np.asarray(force_z, dtype=np.float64)
    return np.where(np.abs(values) >= force_range, np.nan, values)


class CuttingOutput(NamedTuple):
    """One cutting-force sample: the ``needle_msgs/CuttingForce`` fields except the header.

    Attributes:
        cutting_force: F_c = F_int - F_f [N] (~0 outside PHASE_CUTTING).
        interaction_force: F_int = (force.z - bias) - m*a [N].
        inertial_force: m*a [N].
        friction_force: F_f [N] used.
        phase: Insertion phase.
        tip_depth: position - entry_position [m]; negative outside.
        max_depth: Deepest tip depth so far [m] (>= 0; tissue beyond it is uncut).
        puncture_detected: True on the sample at which a puncture was detected.
        puncture_count: Punctures detected since start (or :meth:`CuttingEstimator.reset`).
        estimate_age: Age of the newest estimate used [s] (see :class:`Estimate`).
        estimate_stale: True when the estimate was stale.
        friction_force_std: 1-sigma of ``friction_force`` [N] (:mod:`.tissue_bank`; NaN until
            the bank has seen the sample).
        cutting_force_std: 1-sigma of ``cutting_force`` [N] (the same, with the noise).

    """

    cutting_force: float
    interaction_force: float
    inertial_force: float
    friction_force: float
    phase: Phase
    tip_depth: float
    max_depth: float
    puncture_detected: bool
    puncture_count: int
    estimate_age: float
    estimate_stale: bool
    friction_force_std: float = math.nan
    cutting_force_std: float = math.nan
